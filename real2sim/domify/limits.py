"""The limits on a DOM's size, checked before any work so that a typo cannot hang a run."""

from __future__ import annotations

import math
from collections.abc import Iterable

from real2sim.errors import InputError
from real2sim.strict_json import cut

MAX_STEPS = 100_000
"""Largest T (--steps); the paper uses 30."""
MAX_EPISODES = 100_000
"""Largest E (--episodes); the paper uses 20 to 1000."""
MAX_OBJECT_STEPS = 20_000_000
"""Largest T x E x objects: positions the DOM records (the paper's biggest, 30 x 1000 x 21,
is 630,000). At the limit, on a 215-node scan: about 5 s and 220 MB to make, 15 s to write."""
MAX_DOM_BYTES = 1_000_000_000
"""Largest estimated DOM file: 1 GB."""

# Bytes a path entry takes besides its node id: the quotes and the ", " after it.
_ENTRY_OVERHEAD = 4


def check_counts(steps: int, episodes: int) -> None:
    """Refuse T or E out of range, or T x E over the limit for even one object."""
    if steps < 1:
        raise InputError(f"--steps must be at least 1, got {_count(steps, 'd')}.")
    if episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {_count(episodes, 'd')}.")
    if steps > MAX_STEPS:
        raise InputError(
            f"--steps {_count(steps)} is more than the limit of {MAX_STEPS:,} timesteps; "
            "give fewer."
        )
    if episodes > MAX_EPISODES:
        raise InputError(
            f"--episodes {_count(episodes)} is more than the limit of {MAX_EPISODES:,}; give fewer."
        )
    _check_object_steps(steps, episodes, 1, _ENTRY_OVERHEAD + 1, "even 1 object")


def entry_bytes(node_ids: Iterable[str]) -> float:
    """The mean bytes of one path entry in a DOM file: a node id, its quotes and ", "."""
    lengths = [len(node.encode("utf-8")) for node in node_ids]
    return _ENTRY_OVERHEAD + (sum(lengths) / len(lengths) if lengths else 0)


def check_dom_size(steps: int, episodes: int, objects: int, node_ids: Iterable[str]) -> None:
    """Refuse a DOM of more than MAX_OBJECT_STEPS positions or MAX_DOM_BYTES (estimated from
    the graph's node ids)."""
    what = f"{objects} object" + ("" if objects == 1 else "s")
    _check_object_steps(steps, episodes, objects, entry_bytes(node_ids), what)


def _check_object_steps(
    steps: int, episodes: int, objects: int, bytes_per_entry: float, what: str
) -> None:
    positions = steps * episodes * objects
    size = positions * bytes_per_entry
    if positions <= MAX_OBJECT_STEPS and size <= MAX_DOM_BYTES:
        return
    raise InputError(
        f"--steps {_count(steps)} x --episodes {_count(episodes)} x {what} = "
        f"{_count(positions)} positions, a DOM "
        f"of about {_size_text(size)}: over the limit of {MAX_OBJECT_STEPS:,} positions and "
        f"{_size_text(MAX_DOM_BYTES)}. Give fewer --episodes or --steps, or fewer --objects."
    )


def _count(number: int, spec: str = ",") -> str:
    """A count the user gave, for a message: with thousands separators, cut if absurdly long
    (and never converted in full: Python refuses to print integers of 4300+ digits)."""
    if abs(number) >= 10**30:
        return f"about {'-' if number < 0 else ''}10^{int(math.log10(abs(number)))}"
    return cut(format(number, spec), 40)


def _size_text(size: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.1f} {unit}"
    return f"{size:.0f} bytes"
