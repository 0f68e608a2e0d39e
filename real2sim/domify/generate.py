"""A scene graph -> a DOM document: every object's path in every episode, and reading it back."""

from __future__ import annotations

import random
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.domify.config import DomifyConfig, PortableObject, episode_seed
from real2sim.domify.limits import check_counts, check_dom_size
from real2sim.domify.objects import RoomFallback, placeable_objects, resolve_objects
from real2sim.domify.paths import STAY_CHOICES, ShortestPaths, object_path

if TYPE_CHECKING:
    import networkx as nx


@dataclass(frozen=True)
class DomResult:
    document: dict[str, Any]
    objects: tuple[PortableObject, ...]
    skipped: tuple[dict[str, str], ...]
    warnings: tuple[str, ...]


def run(
    config: DomifyConfig,
    graph_document: Mapping[str, Any],
    inputs: Iterable[Mapping[str, Any]] = (),
) -> DomResult:
    """Turn a scene graph (or the graph of a DOM) into a DOM document.

    The limits (:mod:`real2sim.domify.limits`) are checked before any path is made.
    """
    check_counts(config.steps, config.episodes)
    graph_data = graph_document["graph"]
    graph = documents.graph_from_data(graph_data)
    objects = resolve_objects(config, graph)
    warnings: list[str] = []
    component_of = _components(graph, warnings)
    placeable, skipped, fallback = placeable_objects(config, objects, graph)
    if fallback is not None:
        warnings.append(_fallback_warning(fallback, graph))
    if skipped:
        warnings.append(
            f"skipped {len(skipped)} of the default objects whose rooms the graph lacks: "
            + ", ".join(entry["name"] for entry in skipped)
        )
    check_dom_size(config.steps, config.episodes, len(placeable), graph.nodes)
    episodes = _episodes(config, graph, placeable, component_of)
    scenarios = sorted({obj.scenario for obj, _ in placeable})
    document = documents.new_document(
        "dom",
        params={
            "scenario": scenarios[0] if len(scenarios) == 1 else "mixed",
            "default_scenario": config.scenario,
            "object_scenarios": dict(config.object_scenarios),
            "objects": list(config.objects) if config.objects is not None else None,
            "habits": bool(config.habits),
            "steps": config.steps,
            "episodes": config.episodes,
            "seed": config.seed,
            "stay_choices": list(STAY_CHOICES),
            # Only when used, so DOMs that need no fallback keep their bytes.
            **({"room_fallback": fallback.as_params()} if fallback is not None else {}),
        },
        inputs=inputs,
        graph=graph_data,
        graph_sha256=documents.sha256_json(graph_data),
        steps=config.steps,
        num_episodes=config.episodes,
        seed=config.seed,
        timesteps="paths[object][t-1] is the object's node at timestep t, t = 1..steps",
        objects=[
            {
                "name": obj.name,
                "label": obj.label,
                "scenario": obj.scenario,
                "rooms": list(obj.rooms),
                "nodes": list(obj.nodes),
                "destinations": len(candidates),
            }
            for obj, candidates in placeable
        ],
        skipped_objects=skipped,
        warnings=warnings,
        episodes=episodes,
    )
    return DomResult(
        document=document,
        objects=tuple(obj for obj, _ in placeable),
        skipped=tuple(skipped),
        warnings=tuple(warnings),
    )


def _fallback_warning(fallback: RoomFallback, graph: nx.Graph) -> str:
    shown_objects = ", ".join(fallback.objects[:10]) + (
        " ..." if len(fallback.objects) > 10 else ""
    )
    if fallback.nodes == "any":
        where = f"any of the {graph.number_of_nodes()} nodes (no node has a room their rooms name)"
    else:
        unknown = [str(node) for node, room in graph.nodes(data="room") if not room]
        more = " ..." if len(unknown) > 8 else ""
        where = f"the nodes whose room is unknown ({', '.join(unknown[:8])}{more})"
    return (
        f"the graph has none of the rooms of {len(fallback.objects)} object(s) ({shown_objects}), "
        f"so they may go to {where}. Give the nodes their rooms ('real2sim rooms set NODE ROOM', a "
        "capture manifest, or tagging) for the paper's placement; --require-rooms makes this an "
        "error."
    )


def _components(graph: nx.Graph, warnings: list[str]) -> dict[str, int] | None:
    """Each node's connected component (numbered by smallest node id), or None when the
    graph is connected; a disconnected graph adds a warning."""
    import networkx as nx

    components = list(nx.connected_components(graph))
    if len(components) <= 1:
        return None
    warnings.append(
        f"the graph is disconnected ({len(components)} components): each object stays in "
        "the component it starts in. Add the missing edges to let objects cross."
    )
    return {
        node: index
        for index, nodes in enumerate(sorted(components, key=lambda c: min(c)))
        for node in nodes
    }


def _episodes(
    config: DomifyConfig,
    graph: nx.Graph,
    placeable: list[tuple[PortableObject, list[str]]],
    component_of: Mapping[str, int] | None,
) -> list[dict[str, Any]]:
    """Every episode's seed and paths; a routine object's path is made once and reused."""
    scenarios = sorted({obj.scenario for obj, _ in placeable})
    shortest_path = ShortestPaths(graph)
    episodes: list[dict[str, Any]] = []
    routine_paths: dict[str, list[str]] = {}
    for episode in range(1, config.episodes + 1):
        paths: dict[str, list[str]] = {}
        for obj, candidates in placeable:
            if obj.scenario == "routine" and obj.name in routine_paths:
                paths[obj.name] = routine_paths[obj.name]
                continue
            rng = random.Random(f"{episode_seed(config.seed, episode, obj.scenario)}:{obj.name}")
            paths[obj.name] = object_path(
                rng,
                candidates,
                config.steps,
                shortest_path,
                static=obj.scenario == "static",
                component_of=component_of,
            )
            if obj.scenario == "routine":
                routine_paths[obj.name] = paths[obj.name]
        # An all-routine DOM uses S+1 in every episode; otherwise the episode's seed is S+e
        # (routine objects of a mixed DOM still use S+1, as the objects list says).
        seed = config.seed + 1 if scenarios == ["routine"] else config.seed + episode
        episodes.append({"episode": episode, "seed": seed, "paths": paths})
    return episodes


def timeline(document: Mapping[str, Any], episode_index: int) -> dict[str, dict[str, list[str]]]:
    """The paper's nested form of one episode: {t: {node_id: [objects at node at t]}}, t from 1.

    Every node is a key at every timestep (an empty list where no object is), so an agent can
    look up any node it reaches.
    """
    episode = document["episodes"][episode_index]
    node_ids = [node["id"] for node in document["graph"]["nodes"]]
    result: dict[str, dict[str, list[str]]] = {}
    for t in range(document["steps"]):
        at_t: dict[str, list[str]] = {node: [] for node in node_ids}
        for name, path in episode["paths"].items():
            at_t[path[t]].append(name)
        result[str(t + 1)] = at_t
    return result
