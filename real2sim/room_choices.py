"""The user's room decisions (``real2sim rooms set`` / ``rooms accept``): kept once in the
workspace (``rooms.json``, a ``real2sim/room-choices`` document) and applied to every scene
graph made after, so a rebuild, a re-tag and a new DOM all keep them.

A choice is final: ``room_source`` becomes ``"confirmed"``, which tagging never overrides
(its guess is still recorded beside it, so a disagreement stays visible). A choice of no room
(``rooms set hall none``) is a decision too: the node stays room-less.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import InputError
from real2sim.pipeline import Inputs, Output, Progress
from real2sim.rooms import ROOMS, canonical_room, room_from_name

if TYPE_CHECKING:
    from real2sim.workspace import Workspace

CHOICES_NAME = "rooms.json"
"""The workspace file that holds the user's room decisions."""
CONFIRMED = "confirmed"
"""The ``room_source`` of a node whose room the user decided."""
NO_ROOM_WORDS = ("none", "no-room", "null", "-")


def choices_path(workspace: Workspace) -> Path:
    return workspace.root / CHOICES_NAME


def read_choices(workspace: Workspace) -> dict[str, str | None]:
    """node id -> room (None: no room) as the user decided; {} before any decision."""
    path = choices_path(workspace)
    if not path.exists():
        return {}
    document = documents.read_document(path, expected="room-choices")
    return dict(document["choices"])


def write_choices(workspace: Workspace, choices: Mapping[str, str | None]) -> Path:
    """Store the decisions (sorted by node, so the same decisions give the same bytes)."""
    document = documents.new_document(
        "room-choices",
        params={},
        inputs=[],
        choices={node: choices[node] for node in sorted(choices)},
    )
    return documents.write_document(document, choices_path(workspace))


def parse_room(text: str) -> str | None:
    """A room as the user typed it ("kitchen", "Living room") -> its canonical name; "none"
    -> None. Anything else is refused with the rooms there are."""
    if text.strip().lower() in NO_ROOM_WORDS:
        return None
    try:
        room = canonical_room(text) or room_from_name(text)
    except KeyError:
        room = room_from_name(text)  # "living room", "bath": the words folder names may use
    if room is None:
        raise InputError(
            f"ROOM: {text[:60]!r} is not a room; use one of {', '.join(ROOMS)}, or 'none' for a "
            "node that is in no room (a hallway, stairs)."
        )
    return room


def apply_choices(graph: dict[str, Any], choices: Mapping[str, str | None]) -> list[str]:
    """Give the nodes of ``graph`` (node-link data, changed in place) the rooms the user
    decided; the warnings name decisions about nodes this graph does not have."""
    nodes = {str(node["id"]): node for node in graph["nodes"]}
    for node_id, room in choices.items():
        if node_id in nodes:
            nodes[node_id]["room"] = room
            nodes[node_id]["room_source"] = CONFIRMED
    missing = sorted(set(choices) - set(nodes))
    if not missing:
        return []
    return [
        f"{CHOICES_NAME}: room choices for {len(missing)} node(s) this graph does not have "
        f"({', '.join(missing[:8])}); kept for later, not applied. Remove them with 'real2sim "
        "rooms unset NODE'."
    ]


@dataclass(frozen=True)
class RoomsStage:
    """A graph revision with the user's room decisions applied (pipeline.Stage).

    Inputs: "graph" (the revision the decisions are applied to) and "choices" (rooms.json).
    """

    name: str = "rooms"
    folder: str = "revisions"

    def params(self, config: None, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        return {}

    def run(self, config: None, inputs: Inputs, out_dir: Path, progress: Progress | None) -> Output:
        parent = inputs["graph"].read()
        choices = inputs["choices"].read()["choices"]
        graph = json.loads(json.dumps(parent["graph"]))  # a deep copy of plain JSON data
        warnings = apply_choices(graph, choices)
        document = documents.new_document(
            "scene-graph",
            params={"source": "room choices"},
            inputs=[inputs["graph"].entry(), inputs["choices"].entry()],
            graph=graph,
        )
        figures = {"nodes": len(graph["nodes"]), "confirmed": len(choices)}
        return Output({"scene-graph": document}, figures=figures, warnings=warnings)


ROOMS_STAGE = RoomsStage()


def node_rooms(graph: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per node for ``real2sim rooms``: its room, where it came from, and tagging's
    guess with its confidence and evidence (below the threshold too)."""
    rows = []
    for node in graph["nodes"]:
        guess = node.get("room_inferred") or {}
        evidence = sorted(
            guess.get("evidence", []), key=lambda item: (-item.get("score", 0), item["class"])
        )
        rows.append(
            {
                "node": str(node["id"]),
                "room": node.get("room"),
                "source": node.get("room_source"),
                "guess": guess.get("room"),
                "confidence": guess.get("confidence"),
                "low_confidence": bool(guess.get("low_confidence")),
                "evidence": [
                    {
                        "class": item["class"],
                        "views": item.get("views"),
                        "mean_confidence": item.get("mean_confidence"),
                        "weak": bool(item.get("weak")),
                    }
                    for item in evidence
                ],
            }
        )
    return rows
