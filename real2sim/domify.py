"""DOMification: any scene graph -> a Dynamic Object Map, as the paper's supplement defines it.

The algorithm ("Implementing Object Placement"), for each portable object and episode:

1. choose a destination: any node (random scenario) or a node whose room is one of the
   object's rooms (static, semi-routine, routine; a habits file may also name nodes);
2. if it differs from the current node, walk the shortest path (by edge ``distance``) to it,
   one node per timestep;
3. stay at the destination for 2 or 3 timesteps (the arrival timestep counts as the first),
   drawn from the object's random stream;
4. repeat until T timesteps are filled. Static objects take one destination and never move.

Seeds: episode e (1-based) has seed S+e in the random, semi-routine and static scenarios and
S+1 in every episode of the routine scenario, so routine paths are identical across episodes
(with S=0 this is the paper's s=e and s=1). Object o's stream is ``random.Random(f"{seed}:{o}")``,
so an object's path depends only on its seed, its name, its places and the graph: adding an
object does not change the others, and per-object scenarios mix freely.
"""

from __future__ import annotations

import dataclasses
import random
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

from real2sim import documents
from real2sim.errors import GraphError, InputError
from real2sim.pipeline import Inputs, Output, Progress
from real2sim.rooms import (
    DEFAULT_OBJECT_ROOMS,
    DEFAULT_OBJECTS,
    ROOM_PORTABLE_OBJECTS,
    ROOMS,
    canonical_room,
    object_id,
)

if TYPE_CHECKING:
    import networkx as nx

Scenario = Literal["static", "random", "semi-routine", "routine"]
SCENARIOS: tuple[str, ...] = get_args(Scenario)
_SCENARIO_ALIASES = {
    "fully-routine": "routine",
    "semi": "semi-routine",
    "semiroutine": "semi-routine",
}

# Timesteps an object stays at a destination (the supplement: "either 2 or 3 timesteps").
STAY_CHOICES: tuple[int, ...] = (2, 3)

# Characters a default DOM file name keeps from the graph's name. Not imaging.slug: its ASCII-only
# class would rename graphs with non-ASCII names ("Küche") and so change existing DOMs' names.
_UNSAFE_IN_FILE_NAMES = re.compile(r"[^\w.-]+")


@dataclass(frozen=True)
class PortableObject:
    """A portable object and where it may go."""

    name: str
    """Identifier, lower case with '-' ("water-bottle")."""
    scenario: str
    """Its transit scenario: static, random, semi-routine or routine."""
    rooms: tuple[str, ...] = ()
    """Rooms it lives in (destinations are nodes of these rooms)."""
    nodes: tuple[str, ...] = ()
    """Node ids it lives at, besides its rooms (from a habits file)."""
    label: str = ""
    """Display name ("Water Bottle")."""


@dataclass(frozen=True)
class DomifyConfig:
    """What ``real2sim domify`` was asked to do."""

    scenario: str | None = "semi-routine"
    """Scenario of every object that ``object_scenarios`` does not name. None with
    ``object_scenarios`` given: the DOM holds just the objects named there."""
    object_scenarios: Mapping[str, str] = field(default_factory=dict)
    """Per-object scenarios ("mug" -> "routine"): the paper's mixed future work."""
    objects: tuple[str, ...] | None = None
    """Objects to place; None means the habits file's objects, else the paper's 21."""
    habits: Mapping[str, Mapping[str, Any]] | None = None
    """Parsed habits: object -> {rooms, nodes, scenario, label} (see :func:`read_habits`)."""
    steps: int = 30
    """T, timesteps per episode."""
    episodes: int = 20
    """E, episodes."""
    seed: int = 0
    """S: episode e uses seed S+e (routine: S+1 for every episode)."""


def normalise_scenario(name: str) -> str:
    key = name.strip().lower().replace("_", "-").replace(" ", "-")
    key = _SCENARIO_ALIASES.get(key, key)
    if key not in SCENARIOS:
        raise InputError(
            f"--scenario: {name!r} is not a scenario; use one of {', '.join(SCENARIOS)} "
            "(or OBJECT=SCENARIO pairs, e.g. 'mug=routine,phone=random')."
        )
    return key


def parse_scenario_spec(text: str) -> tuple[str | None, dict[str, str]]:
    """``"semi-routine"`` -> ("semi-routine", {}); ``"random,mug=routine"`` -> ("random", {...})."""
    default: str | None = None
    per_object: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, scenario = item.partition("=")
        if sep:
            if not object_id(name):
                raise InputError(f"--scenario: {item!r} has no object name before '='.")
            per_object[object_id(name)] = normalise_scenario(scenario)
        elif default is not None:
            raise InputError(f"--scenario: two default scenarios given ({default!r} and {item!r}).")
        else:
            default = normalise_scenario(item)
    if default is None and not per_object:
        raise InputError("--scenario: empty; use one of " + ", ".join(SCENARIOS) + ".")
    return default, per_object


def read_habits(path: Path) -> dict[str, dict[str, Any]]:
    """Read a habits file (YAML or JSON): which objects a user has and where each one lives.

    Accepted shapes (top level may also be ``{"objects": {...}}``)::

        black-remote: [sofa, desk]          # entries are node ids or room names
        mug: {rooms: [Office, Kitchen], nodes: [coffee_corner], scenario: routine, label: White mug}
    """
    import yaml

    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read the habits file ({error}).") from None
    try:
        # BaseLoader keeps every scalar a string, so node ids like 01 or 010 stay what they
        # are (safe_load would make them 1 and 8); YAML is a superset of JSON, so JSON reads too.
        data = yaml.load(text, Loader=yaml.BaseLoader)
    except yaml.YAMLError as error:
        raise InputError(f"{path}: not valid YAML or JSON ({error}).") from None
    if isinstance(data, dict) and set(data) == {"objects"}:
        data = data["objects"]
    if not isinstance(data, dict) or not data:
        raise InputError(
            f"{path}: expected a mapping of objects to where they live, e.g. 'mug: [Office]'."
        )
    habits: dict[str, dict[str, Any]] = {}
    for raw_name, entry in data.items():
        name = object_id(str(raw_name))
        where = f"{path}: object {raw_name!r}"
        if not name:
            raise InputError(f"{where}: the name has no letters or digits.")
        if isinstance(entry, (list, str)):
            entry = {"places": [entry] if isinstance(entry, str) else entry}
        if not isinstance(entry, dict):
            raise InputError(
                f"{where}: expected a list of places or a mapping with 'rooms'/'nodes'."
            )
        unknown = set(entry) - {"places", "rooms", "nodes", "scenario", "label"}
        if unknown:
            raise InputError(
                f"{where}: unknown keys {sorted(unknown)} (use rooms, nodes, scenario, label)."
            )
        habit: dict[str, Any] = {"label": str(entry.get("label", raw_name))}
        for key in ("places", "rooms", "nodes"):
            values = entry.get(key, [])
            if isinstance(values, str):
                values = [values]
            if not isinstance(values, list) or not all(isinstance(v, (str, int)) for v in values):
                raise InputError(f"{where}: '{key}' must be a list of names.")
            habit[key] = [str(v) for v in values]
        for room in habit["rooms"]:
            try:
                canonical_room(room)
            except KeyError:
                raise InputError(
                    f"{where}: {room!r} is not a room; rooms are {', '.join(ROOMS)} "
                    "(use 'nodes' for node ids)."
                ) from None
        habit["rooms"] = [canonical_room(room) for room in habit["rooms"]]
        if "scenario" in entry:
            try:
                habit["scenario"] = normalise_scenario(str(entry["scenario"]))
            except InputError:
                raise InputError(
                    f"{where}: 'scenario': {entry['scenario']!r} is not a scenario; use one "
                    f"of {', '.join(SCENARIOS)}."
                ) from None
        if not (habit["places"] or habit["rooms"] or habit["nodes"]):
            raise InputError(f"{where}: says nowhere it lives; give rooms or node ids.")
        habits[name] = habit
    return habits


def resolve_objects(config: DomifyConfig, graph: nx.Graph) -> list[PortableObject]:
    """The objects to place, each with its scenario, rooms and nodes."""
    habits = dict(config.habits or {})
    if config.objects is not None:
        names = [object_id(name) for name in config.objects]
    elif habits:
        names = list(habits)
    elif config.object_scenarios and not config.scenario:
        names = list(config.object_scenarios)
    else:
        names = list(DEFAULT_OBJECTS)
    for name in config.object_scenarios:
        if name not in names:
            names.append(name)
    labels = {object_id(n): n for objects in ROOM_PORTABLE_OBJECTS.values() for n in objects}
    resolved: list[PortableObject] = []
    seen: set[str] = set()
    for name in names:
        if name in seen:
            continue
        seen.add(name)
        habit = habits.get(name)
        if habit is None and name not in DEFAULT_OBJECT_ROOMS:
            known = ", ".join(DEFAULT_OBJECTS)
            raise InputError(
                f"object {name!r} is not in the paper's table ({known}); "
                "describe where it lives in a habits file (--habits)."
            )
        scenario = config.object_scenarios.get(name) or (habit or {}).get("scenario")
        scenario = scenario or config.scenario or "semi-routine"
        if habit is None:
            rooms, nodes = tuple(DEFAULT_OBJECT_ROOMS[name]), ()
            label = labels.get(name, name)
        else:
            rooms_list, nodes_list = list(habit["rooms"]), list(habit["nodes"])
            for place in habit["places"]:
                if place in graph:
                    nodes_list.append(place)
                else:
                    try:
                        rooms_list.append(str(canonical_room(place)))
                    except KeyError:
                        raise InputError(
                            f"habits: object {name!r}: {place!r} is neither a node of the graph "
                            f"nor a room ({', '.join(ROOMS)})."
                        ) from None
            for node in nodes_list:
                if node not in graph:
                    raise GraphError(f"habits: object {name!r}: node {node!r} is not in the graph.")
            rooms, nodes = tuple(dict.fromkeys(rooms_list)), tuple(dict.fromkeys(nodes_list))
            label = habit["label"]
        resolved.append(
            PortableObject(name=name, scenario=scenario, rooms=rooms, nodes=nodes, label=label)
        )
    return resolved


def destinations(obj: PortableObject, graph: nx.Graph) -> list[str]:
    """The nodes ``obj`` may go to, in graph order (so draws are reproducible)."""
    if obj.scenario == "random":
        return list(graph.nodes)
    rooms, nodes = set(obj.rooms), set(obj.nodes)
    return [node for node, room in graph.nodes(data="room") if room in rooms or node in nodes]


class ShortestPaths:
    """Shortest paths by ``distance``, computed once per source node and cached."""

    def __init__(self, graph: nx.Graph) -> None:
        self._graph = graph
        self._paths: dict[str, dict[str, list[str]]] = {}

    def __call__(self, source: str, target: str) -> list[str]:
        import networkx as nx

        paths = self._paths.get(source)
        if paths is None:
            paths = nx.single_source_dijkstra_path(self._graph, source, weight="distance")
            self._paths[source] = paths
        return paths[target]


def object_path(
    rng: random.Random,
    candidates: Sequence[str],
    steps: int,
    shortest_path: ShortestPaths,
    static: bool = False,
    component_of: Mapping[str, int] | None = None,
) -> list[str]:
    """One object's node sequence of length ``steps`` (the supplement's algorithm)."""
    first = candidates[rng.randrange(len(candidates))]
    if static:
        return [first] * steps
    if component_of is not None:
        # A disconnected graph: the object keeps to the component it starts in.
        home = component_of[first]
        candidates = [node for node in candidates if component_of[node] == home]
    path: list[str] = [first] * STAY_CHOICES[rng.randrange(len(STAY_CHOICES))]
    current = first
    while len(path) < steps:
        target = candidates[rng.randrange(len(candidates))]
        if target != current:
            path.extend(shortest_path(current, target)[1:-1])
        path.extend([target] * STAY_CHOICES[rng.randrange(len(STAY_CHOICES))])
        current = target
    del path[steps:]
    return path


def episode_seed(seed: int, episode: int, scenario: str) -> int:
    """The seed of ``episode`` (1-based): S+e, or S+1 for routine so its paths never change."""
    return seed + 1 if scenario == "routine" else seed + episode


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
    """Turn a scene graph (or the graph of a DOM) into a DOM document."""
    import networkx as nx

    if config.steps < 1:
        raise InputError(f"--steps must be at least 1, got {config.steps}.")
    if config.episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {config.episodes}.")
    graph_data = graph_document["graph"]
    graph = documents.graph_from_data(graph_data)
    objects = resolve_objects(config, graph)
    # Objects the user named must be placeable; default objects the graph has no room for
    # are skipped with a warning (the paper's table has rooms many graphs lack).
    user_named = set(config.object_scenarios) | set(config.habits or {})
    if config.objects is not None:
        user_named |= {object_id(name) for name in config.objects}

    warnings: list[str] = []
    components = list(nx.connected_components(graph))
    component_of: dict[str, int] | None = None
    if len(components) > 1:
        component_of = {
            node: index
            for index, nodes in enumerate(sorted(components, key=lambda c: min(c)))
            for node in nodes
        }
        warnings.append(
            f"the graph is disconnected ({len(components)} components): each object stays in "
            "the component it starts in. Add the missing edges to let objects cross."
        )

    placeable: list[tuple[PortableObject, list[str]]] = []
    skipped: list[dict[str, str]] = []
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
            raise GraphError(
                f"object {obj.name!r} cannot be placed: {reason}. Give nodes rooms, name other "
                "rooms or nodes in a habits file, or use --scenario random."
            )
        skipped.append({"name": obj.name, "reason": reason})
    if skipped:
        warnings.append(
            f"skipped {len(skipped)} of the default objects whose rooms the graph lacks: "
            + ", ".join(entry["name"] for entry in skipped)
        )
    if not placeable:
        raise GraphError(
            "no object can be placed: the graph has no node in any object's rooms "
            f"(graph rooms: {', '.join(graph_rooms) or 'none'}). Give nodes rooms "
            "(import with --regions, a capture manifest, or tagging), or use --scenario random."
        )

    scenarios = sorted({obj.scenario for obj, _ in placeable})
    shortest_path = ShortestPaths(graph)
    episodes: list[dict[str, Any]] = []
    routine_paths: dict[str, list[str]] = {}
    for episode in range(1, config.episodes + 1):
        paths: dict[str, list[str]] = {}
        for obj, candidates in placeable:
            seed = episode_seed(config.seed, episode, obj.scenario)
            if obj.scenario == "routine" and obj.name in routine_paths:
                paths[obj.name] = routine_paths[obj.name]
                continue
            rng = random.Random(f"{seed}:{obj.name}")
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


def file_argument(argument: str | None) -> Path | None:
    """The document file a GRAPH (or FILE) argument names, or None when it names a workspace
    revision ("head", "r0002"): an existing path, or any name ending in .json, so that a
    mistyped file is reported as a missing file rather than as an unknown revision."""
    if argument is not None and (Path(argument).exists() or argument.endswith(".json")):
        return Path(argument)
    return None


def default_output(source: Mapping[str, Any], path: Path, scenario: str) -> Path:
    """``./<graph name>.<scenario>.dom.json``: where a DOM made from the file ``path`` goes when
    no output is given (the graph's name, else the file's first dotted part)."""
    name = str(source["graph"]["graph"].get("name") or path.name.split(".")[0])
    safe_name = _UNSAFE_IN_FILE_NAMES.sub("_", name).strip("._") or "graph"
    return Path(f"{safe_name}.{scenario}.dom.json")


def run_file(
    config: DomifyConfig,
    path: Path,
    output: Path | None = None,
    extra_inputs: Iterable[Mapping[str, Any]] = (),
) -> tuple[Path, DomResult]:
    """Domify the scene graph (or DOM) in the file ``path`` and write the DOM to ``output``
    (default :func:`default_output`); returns the file written and the result."""
    source = documents.read_document(path, expected=("scene-graph", "dom"))
    inputs = [documents.file_input(path, documents.kind_of(source)), *extra_inputs]
    result = run(config, source, inputs)
    target = output or default_output(source, path, result.document["params"]["scenario"])
    documents.write_document(result.document, target)
    return target, result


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


# --------------------------------------------------------------------------- the stage interface


@dataclass(frozen=True)
class DomifyStage:
    """A scene graph (and a habits file) -> the DOM in ``doms/`` (pipeline.Stage).

    Inputs: "graph" (a revision or a scene-graph/DOM file) and "habits" when given. Only
    documents: the runner writes the DOM and records it.
    """

    name: str = "domify"
    folder: str = "doms"
    up_to_date: str = "the DOM is up to date"

    def params(self, config: DomifyConfig, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        return dataclasses.asdict(config)

    def run(
        self, config: DomifyConfig, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output:
        source = inputs["graph"]
        entries = [source.entry(), *(i.entry() for role, i in inputs.items() if role != "graph")]
        result = run(config, source.read(("scene-graph", "dom")), entries)
        figures = {
            "objects": len(result.objects),
            "skipped_objects": len(result.skipped),
            "steps": config.steps,
            "episodes": config.episodes,
        }
        return Output({"dom": result.document}, figures=figures, warnings=list(result.warnings))


DOMIFY = DomifyStage()
