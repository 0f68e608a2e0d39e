"""Which objects a DOM holds, their places, and the nodes each may go to."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from real2sim.domify.config import DomifyConfig, PortableObject
from real2sim.errors import GraphError, InputError
from real2sim.rooms import (
    DEFAULT_OBJECT_ROOMS,
    DEFAULT_OBJECTS,
    ROOM_PORTABLE_OBJECTS,
    ROOMS,
    canonical_room,
    object_id,
)
from real2sim.strict_json import shown

if TYPE_CHECKING:
    import networkx as nx


def _object_names(config: DomifyConfig) -> list[str]:
    """The names to place, in order: --objects, else the habits', else the scenario's, else
    the paper's 21; then any object a per-object scenario names."""
    if config.objects is not None:
        names = [object_id(name) for name in config.objects]
    elif config.habits:
        names = list(config.habits)
    elif config.object_scenarios and not config.scenario:
        names = list(config.object_scenarios)
    else:
        names = list(DEFAULT_OBJECTS)
    for name in config.object_scenarios:
        if name not in names:
            names.append(name)
    if not names:
        raise InputError(
            "--objects: the object list is empty; name objects separated by commas "
            "(e.g. 'mug,phone'), or leave --objects out for the paper's 21 objects."
        )
    return names


def resolve_objects(config: DomifyConfig, graph: nx.Graph) -> list[PortableObject]:
    """The objects to place, each with its scenario, rooms and nodes."""
    habits = dict(config.habits or {})
    labels = {object_id(n): n for objects in ROOM_PORTABLE_OBJECTS.values() for n in objects}
    resolved: list[PortableObject] = []
    for name in dict.fromkeys(_object_names(config)):
        habit = habits.get(name)
        if habit is None and name not in DEFAULT_OBJECT_ROOMS:
            known = ", ".join(DEFAULT_OBJECTS)
            raise InputError(
                f"object {shown(name)} is not in the paper's table ({known}); "
                "describe where it lives in a habits file (--habits)."
            )
        scenario = config.object_scenarios.get(name) or (habit or {}).get("scenario")
        scenario = scenario or config.scenario or "semi-routine"
        rooms: tuple[str, ...]
        nodes: tuple[str, ...]
        if habit is None:
            rooms, nodes = tuple(DEFAULT_OBJECT_ROOMS[name]), ()
            label = labels.get(name, name)
        else:
            rooms, nodes = _habit_places(name, habit, graph)
            label = habit["label"]
        resolved.append(
            PortableObject(name=name, scenario=scenario, rooms=rooms, nodes=nodes, label=label)
        )
    return resolved


def _habit_places(
    name: str, habit: Mapping[str, Any], graph: nx.Graph
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """A habit's rooms and nodes, its 'places' sorted into either (a node id wins)."""
    rooms_list, nodes_list = list(habit["rooms"]), list(habit["nodes"])
    for place in habit["places"]:
        if place in graph:
            nodes_list.append(place)
        else:
            try:
                rooms_list.append(str(canonical_room(place)))
            except KeyError:
                raise InputError(
                    f"habits: object {shown(name)}: {shown(place)} is neither a node of the "
                    f"graph nor a room ({', '.join(ROOMS)})."
                ) from None
    for node in nodes_list:
        if node not in graph:
            raise GraphError(
                f"habits: object {shown(name)}: node {shown(node)} is not in the graph."
            )
    return tuple(dict.fromkeys(rooms_list)), tuple(dict.fromkeys(nodes_list))


def destinations(obj: PortableObject, graph: nx.Graph) -> list[str]:
    """The nodes ``obj`` may go to, in graph order (so draws are reproducible)."""
    if obj.scenario == "random":
        return list(graph.nodes)
    rooms, nodes = set(obj.rooms), set(obj.nodes)
    return [node for node, room in graph.nodes(data="room") if room in rooms or node in nodes]


@dataclass(frozen=True)
class RoomFallback:
    """Objects placed without their rooms, because the graph lacks them: where they went."""

    objects: tuple[str, ...]
    nodes: str
    """"unknown-room" (the nodes whose room is not known) or "any" (no node has a room)."""

    def as_params(self) -> dict[str, Any]:
        return {"objects": list(self.objects), "nodes": self.nodes}


def placeable_objects(
    config: DomifyConfig, objects: list[PortableObject], graph: nx.Graph
) -> tuple[list[tuple[PortableObject, list[str]]], list[dict[str, str]], RoomFallback | None]:
    """The objects that can be placed, each with its destinations, the default objects
    skipped (the paper's table has rooms many graphs lack), and the room fallback if one was
    needed.

    A DOM is made every time: an object the user named whose rooms the graph lacks, or every
    object when none can be placed, goes to the nodes whose room is unknown (or to any node
    when no node has a room), recorded as the fallback. Only ``require_rooms`` makes that a
    GraphError."""
    user_named = set(config.object_scenarios) | set(config.habits or {})
    if config.objects is not None:
        user_named |= {object_id(name) for name in config.objects}
    placeable: list[tuple[PortableObject, list[str]]] = []
    skipped: list[dict[str, str]] = []
    unplaced: list[PortableObject] = []
    graph_rooms = sorted({room for _, room in graph.nodes(data="room") if room})
    for obj in objects:
        candidates = destinations(obj, graph)
        if candidates:
            placeable.append((obj, candidates))
            continue
        places = ", ".join([*obj.rooms, *obj.nodes]) or "nowhere"
        reason = (
            f"none of its rooms ({places}) is in the graph "
            f"(graph rooms: {', '.join(graph_rooms) or 'none'})"
        )
        if obj.name in user_named:
            if config.require_rooms:
                raise GraphError(
                    f"object {shown(obj.name)} cannot be placed: {reason}. Give nodes rooms "
                    "('real2sim rooms set', a capture manifest, tagging), name other rooms or "
                    "nodes in a habits file, or use --scenario random."
                )
            unplaced.append(obj)
            continue
        skipped.append({"name": obj.name, "reason": reason})
    if not placeable and not unplaced:
        if config.require_rooms:
            raise GraphError(
                "no object can be placed: the graph has no node in any object's rooms "
                f"(graph rooms: {', '.join(graph_rooms) or 'none'}). Give nodes rooms ('real2sim "
                "rooms set', a capture manifest, tagging), or use --scenario random."
            )
        unplaced = [obj for obj in objects]
        skipped = []
    if not unplaced:
        return placeable, skipped, None
    fallback_nodes = [node for node, room in graph.nodes(data="room") if not room]
    where = "unknown-room" if fallback_nodes and graph_rooms else "any"
    if where == "any":
        fallback_nodes = list(graph.nodes)
    if not fallback_nodes:  # every node has a room, none of these objects' rooms
        fallback_nodes, where = list(graph.nodes), "any"
    placeable.extend((obj, fallback_nodes) for obj in unplaced)
    return placeable, skipped, RoomFallback(tuple(obj.name for obj in unplaced), where)
