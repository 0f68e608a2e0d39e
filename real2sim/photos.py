"""The photos a scene graph's node lists, read alike by every stage that looks at them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def image_entries(node: Mapping[str, Any]) -> list[dict[str, Any]]:
    """A node's ``images`` as entries (copies, safe to change): an entry as the graph gives it,
    or, for a bare path, one whose path and working copy are that path. Anything else is
    skipped."""
    entries: list[dict[str, Any]] = []
    for entry in node.get("images") or ():
        if isinstance(entry, str):
            entries.append({"path": entry, "working_copy": entry})
        elif isinstance(entry, Mapping):
            entries.append(dict(entry))
    return entries
