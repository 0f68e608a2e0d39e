"""Which nodes an object is pasted into: those its DOM (or its rooms) can put it at."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from real2sim.composite.config import CompositeConfig
from real2sim.errors import InputError
from real2sim.rooms import DEFAULT_OBJECT_ROOMS, object_id


def target_nodes(
    config: CompositeConfig, name: str, graph: Mapping[str, Any], dom: Mapping[str, Any] | None
) -> tuple[tuple[str, ...] | None, dict[str, Any]]:
    """The nodes to paste ``name`` into (None: every node) and, for the record, where that
    choice came from: ``--nodes``; else the nodes the DOM puts the object at in any episode;
    else, for an object of the paper's room table, the nodes of its rooms; else (an object the
    table does not know, e.g. a bottle) every node, where a support decides.

    Raises InputError when the object's rooms are none of the graph's."""
    if config.nodes is not None:
        return tuple(config.nodes), {"from": "--nodes"}
    order = [str(node["id"]) for node in graph["nodes"]]
    at = _dom_nodes(dom, name)
    if at:
        return tuple(n for n in order if n in at), {"from": "dom"}
    rooms = DEFAULT_OBJECT_ROOMS.get(name)
    if not rooms:
        return None, {"from": "every node"}
    room_of = {str(node["id"]): node.get("room") for node in graph["nodes"]}
    if not any(room_of.values()):
        return None, {"from": "every node", "rooms": list(rooms), "why": "no node has a room"}
    chosen = tuple(n for n in order if room_of.get(n) in rooms)
    if not chosen:
        here = sorted({str(room) for room in room_of.values() if room})
        raise InputError(
            f"the {name} lives in {', '.join(rooms)} (the paper's room table) and no node of "
            f"this graph is in one of them (its rooms: {', '.join(here)}). Name the nodes to "
            "paste it into with --nodes, or give nodes those rooms."
        )
    return chosen, {"from": "rooms", "rooms": list(rooms)}


def _dom_nodes(dom: Mapping[str, Any] | None, name: str) -> set[str]:
    """The nodes a DOM puts the object ``name`` at, in any episode and timestep."""
    if not dom:
        return set()
    names = [
        str(entry.get("name"))
        for entry in dom.get("objects") or ()
        if object_id(str(entry.get("name", ""))) == name
    ]
    return {
        str(node)
        for episode in dom.get("episodes") or ()
        for key in names
        for node in (episode.get("paths") or {}).get(key) or ()
    }
