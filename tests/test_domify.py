"""DOMification: the paper's object-placement algorithm, its seeds and scenarios, per-object
scenarios and habits files, checked as properties on random graphs and on small known ones."""

from __future__ import annotations

import dataclasses
import itertools
import json
import random
from pathlib import Path
from typing import Any

import networkx as nx
import pytest
from helpers_graphs import (
    allowed_nodes,
    assert_shortest,
    build_graph,
    connected_graphs,
    disconnected_graphs,
    lab_graph,
    line_graph,
    runs_of,
    scene_graph_document,
    transit_walks,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from real2sim import documents, domify
from real2sim.errors import GraphError, InputError
from real2sim.rooms import DEFAULT_OBJECT_ROOMS, DEFAULT_OBJECTS, ROOM_PORTABLE_OBJECTS, ROOMS

# Deterministic example generation keeps CI reproducible; examples sized to keep the file fast.
PROPERTY = settings(max_examples=80, deadline=None, derandomize=True)

SCENARIOS = ("static", "random", "semi-routine", "routine")


def make_dom(graph: nx.Graph, **options: Any) -> dict[str, Any]:
    return domify.run(domify.DomifyConfig(**options), scene_graph_document(graph)).document


def entries(document: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {entry["name"]: entry for entry in document["objects"]}


# --------------------------------------------------------------------------- the paper's table


def test_the_paper_table_has_21_objects_in_10_rooms() -> None:
    assert len(ROOMS) == 10
    assert set(ROOM_PORTABLE_OBJECTS) == set(ROOMS)
    assert len(DEFAULT_OBJECTS) == 21
    assert len(DEFAULT_OBJECT_ROOMS["phone"]) == 9
    assert len(DEFAULT_OBJECT_ROOMS["headphones"]) == 9
    assert "Recreation" not in DEFAULT_OBJECT_ROOMS["phone"]
    assert "Bathroom" not in DEFAULT_OBJECT_ROOMS["headphones"]
    assert DEFAULT_OBJECT_ROOMS["dumbbells"] == ("Gym",)
    assert {"salt-and-pepper-shakers", "first-aid-kit", "water-bottle"} <= set(DEFAULT_OBJECTS)


def test_the_table_is_the_papers_verbatim(shared_dir: Path) -> None:
    # Read the supplement's table out of the paper itself: "Room & Object, Object, ... \\"
    text = (shared_dir / "reference" / "paper.tex").read_text(encoding="utf-8")
    start = text.index(r"\textbf{Room} & \textbf{Portable Objects}")
    body = text[start : text.index(r"\end{tabular}", start)]
    rows = [line.rstrip("\\ ").split("&") for line in body.splitlines()[1:] if "&" in line]
    table = {room.strip(): tuple(n.strip() for n in names.split(",")) for room, names in rows}
    assert table == ROOM_PORTABLE_OBJECTS


# --------------------------------------------------------------------------- properties

scenarios = st.sampled_from(SCENARIOS)
steps = st.integers(1, 25)
seeds = st.integers(0, 10_000)


@PROPERTY
@given(graph=connected_graphs(), scenario=scenarios, T=steps, E=st.integers(1, 3), seed=seeds)
def test_each_object_is_at_exactly_one_node_per_timestep(
    graph: nx.Graph, scenario: str, T: int, E: int, seed: int
) -> None:
    document = make_dom(graph, scenario=scenario, steps=T, episodes=E, seed=seed)
    names = [entry["name"] for entry in document["objects"]]
    assert names and len(document["episodes"]) == E
    for number, episode in enumerate(document["episodes"], start=1):
        assert episode["episode"] == number
        assert list(episode["paths"]) == names
        for path in episode["paths"].values():
            assert len(path) == T
            assert all(isinstance(node, str) and node in graph for node in path)
    documents.validate_document(document)
    timeline = domify.timeline(document, E - 1)
    assert list(timeline) == [str(t) for t in range(1, T + 1)]
    for t, at_t in timeline.items():
        assert set(at_t) == set(graph)
        placed = sorted(name for objects in at_t.values() for name in objects)
        assert placed == sorted(names)
        for node, objects in at_t.items():
            for name in objects:
                assert document["episodes"][E - 1]["paths"][name][int(t) - 1] == node


@PROPERTY
@given(graph=connected_graphs(), scenario=scenarios, T=steps, seed=seeds)
def test_objects_move_only_along_edges(graph: nx.Graph, scenario: str, T: int, seed: int) -> None:
    document = make_dom(graph, scenario=scenario, steps=T, episodes=2, seed=seed)
    for episode in document["episodes"]:
        for path in episode["paths"].values():
            for a, b in itertools.pairwise(path):
                assert a == b or graph.has_edge(a, b), (a, b, path)


@PROPERTY
@given(
    graph=connected_graphs(),
    scenario=st.sampled_from(("static", "semi-routine", "routine")),
    T=steps,
    seed=seeds,
)
def test_objects_stay_only_in_their_rooms(
    graph: nx.Graph, scenario: str, T: int, seed: int
) -> None:
    document = make_dom(graph, scenario=scenario, steps=T, episodes=2, seed=seed)
    graph_rooms = {room for _, room in graph.nodes(data="room")}
    for name, entry in entries(document).items():
        assert entry["scenario"] == scenario
        assert entry["rooms"] == list(DEFAULT_OBJECT_ROOMS[name])
        allowed = allowed_nodes(graph, entry)
        assert allowed and entry["destinations"] == len(allowed)
        for episode in document["episodes"]:
            path = episode["paths"][name]
            # where a path starts and every node it stays at for 2+ timesteps is a destination
            assert path[0] in allowed
            for node, length in runs_of(path):
                if length >= 2:
                    assert node in allowed, (name, node, path)
    for skipped in document["skipped_objects"]:
        assert not set(DEFAULT_OBJECT_ROOMS[skipped["name"]]) & graph_rooms


@PROPERTY
@given(graph=connected_graphs(3, 10), seed=seeds, nodes=st.data())
def test_objects_stay_only_at_their_habit_places(graph: nx.Graph, seed: int, nodes: Any) -> None:
    places = nodes.draw(st.lists(st.sampled_from(sorted(graph)), min_size=1, max_size=3))
    room = nodes.draw(st.sampled_from(ROOMS))
    habits = {"keys": {"places": [], "rooms": [room], "nodes": places, "label": "keys"}}
    document = make_dom(graph, habits=habits, steps=20, episodes=2, seed=seed)
    allowed = set(places) | {node for node, r in graph.nodes(data="room") if r == room}
    assert entries(document)["keys"]["nodes"] == list(dict.fromkeys(places))
    for episode in document["episodes"]:
        path = episode["paths"]["keys"]
        assert path[0] in allowed
        assert all(node in allowed for node, length in runs_of(path) if length >= 2), path


@st.composite
def trees_and_leaves(draw: Any) -> tuple[nx.Graph, list[str]]:
    graph = draw(connected_graphs(3, 12))
    tree = nx.minimum_spanning_tree(graph, weight="distance")
    leaves = [node for node in tree if tree.degree(node) == 1]
    return tree, leaves


@PROPERTY
@given(tree_leaves=trees_and_leaves(), T=st.integers(2, 40), seed=seeds)
def test_dwell_runs_last_two_or_more_timesteps(
    tree_leaves: tuple[nx.Graph, list[str]], T: int, seed: int
) -> None:
    # Leaves of a tree are never on a path between two other nodes: every run at a leaf is a
    # stay, every run elsewhere is a passage. Stays last 2+ timesteps (the arrival counts, a
    # repeated draw of the same node lengthens it), except the run cut off at T.
    tree, leaves = tree_leaves
    habits = {"pen": {"places": [], "rooms": [], "nodes": leaves, "label": "pen"}}
    document = make_dom(tree, habits=habits, steps=T, episodes=2, seed=seed)
    for episode in document["episodes"]:
        runs = runs_of(episode["paths"]["pen"])
        assert runs[0][1] >= 2
        for index, (node, length) in enumerate(runs):
            if node in leaves:
                assert length >= 2 or index == len(runs) - 1, runs
            else:
                assert length == 1, runs


@PROPERTY
@given(graph=connected_graphs(), scenario=st.sampled_from(("random", "semi-routine")), seed=seeds)
def test_transit_follows_shortest_paths_by_distance(
    graph: nx.Graph, scenario: str, seed: int
) -> None:
    document = make_dom(graph, scenario=scenario, steps=30, episodes=2, seed=seed)
    for episode in document["episodes"]:
        for path in episode["paths"].values():
            assert runs_of(path)[0][1] >= 2  # the first destination is stayed at
            for walk in transit_walks(path):
                assert_shortest(graph, walk)


@PROPERTY
@given(graph=connected_graphs(), T=steps, seed=seeds)
def test_static_paths_are_constant(graph: nx.Graph, T: int, seed: int) -> None:
    document = make_dom(graph, scenario="static", steps=T, episodes=3, seed=seed)
    for name, entry in entries(document).items():
        allowed = allowed_nodes(graph, entry)
        for episode in document["episodes"]:
            path = episode["paths"][name]
            assert path == [path[0]] * T and path[0] in allowed


@PROPERTY
@given(graph=connected_graphs(), T=steps, E=st.integers(2, 4), seed=seeds)
def test_routine_episodes_are_identical(graph: nx.Graph, T: int, E: int, seed: int) -> None:
    document = make_dom(graph, scenario="routine", steps=T, episodes=E, seed=seed)
    first = document["episodes"][0]
    for episode in document["episodes"]:
        assert episode["paths"] == first["paths"]
        assert episode["seed"] == seed + 1


@PROPERTY
@given(graph=connected_graphs(5, 12), T=st.integers(10, 30), seed=seeds)
def test_random_episodes_differ(graph: nx.Graph, T: int, seed: int) -> None:
    # With n >= 5 nodes and T >= 10 each object draws at least three destinations; two
    # episodes give one object the same path with probability below (1/5 * 1/2 * 1/5) = 1/50,
    # all 21 objects with probability below 50**-21: a failure here is a bug, not bad luck.
    document = make_dom(graph, scenario="random", steps=T, episodes=2, seed=seed)
    assert len(document["objects"]) == 21 and not document["skipped_objects"]
    first, second = document["episodes"]
    assert first["paths"] != second["paths"]
    assert (first["seed"], second["seed"]) == (seed + 1, seed + 2)
    other = make_dom(graph, scenario="random", steps=T, episodes=2, seed=seed + 7)
    assert other["episodes"][0]["paths"] != first["paths"]


@PROPERTY
@given(graph=disconnected_graphs(), scenario=scenarios, seed=seeds)
def test_disconnected_graph_keeps_objects_in_their_component(
    graph: nx.Graph, scenario: str, seed: int
) -> None:
    result = domify.run(
        domify.DomifyConfig(scenario=scenario, steps=20, episodes=2, seed=seed),
        scene_graph_document(graph),
    )
    components = list(nx.connected_components(graph))
    assert any("the graph is disconnected" in w for w in result.warnings), result.warnings
    assert result.document["warnings"] == list(result.warnings)
    for episode in result.document["episodes"]:
        for path in episode["paths"].values():
            home = next(c for c in components if path[0] in c)
            assert set(path) <= home, path
            for walk in transit_walks(path):
                assert_shortest(graph, walk)


@PROPERTY
@given(graph=connected_graphs(), scenario=scenarios, seed=seeds)
def test_same_seed_gives_the_same_text(graph: nx.Graph, scenario: str, seed: int) -> None:
    first = make_dom(graph, scenario=scenario, steps=10, episodes=2, seed=seed)
    second = make_dom(graph.copy(), scenario=scenario, steps=10, episodes=2, seed=seed)
    assert documents.dumps(first) == documents.dumps(second)


# --------------------------------------------------------------------------- stays and seeds


def test_stays_are_two_or_three_timesteps_counting_the_arrival() -> None:
    # Ends of a line are the only destinations: p0 and p4 alternate or repeat. A stay is 2
    # or 3 timesteps including the arrival, so the shortest stay seen is 2 and 3 occurs;
    # repeated draws of the node the object is at make longer runs of 4, 5, 6, ...
    graph = line_graph(5, ["Gym", None, None, None, "Gym"])
    document = make_dom(graph, objects=("dumbbells",), steps=400, episodes=1, seed=3)
    path = document["episodes"][0]["paths"]["dumbbells"]
    runs = runs_of(path)
    stays = [length for node, length in runs[:-1] if node in ("p0", "p4")]
    passages = [length for node, length in runs if node not in ("p0", "p4")]
    assert min(stays) == 2 and 3 in stays
    assert set(passages) == {1}
    # a passage is the whole line, once: p1 p2 p3 or p3 p2 p1
    text = " ".join(node for node, _ in runs)
    assert "p1 p2 p3" in text and "p3 p2 p1" in text
    assert all(node in ("p0", "p4") for node, _ in runs[:1])


def test_each_episode_uses_seed_plus_episode() -> None:
    graph = lab_graph()
    three = make_dom(graph, scenario="semi-routine", steps=12, episodes=3, seed=10)
    assert [episode["seed"] for episode in three["episodes"]] == [11, 12, 13]
    for offset in range(3):
        alone = make_dom(graph, scenario="semi-routine", steps=12, episodes=1, seed=10 + offset)
        assert alone["episodes"][0]["paths"] == three["episodes"][offset]["paths"]


def test_routine_uses_seed_plus_one_in_every_episode() -> None:
    # The paper: s = 1 for every routine episode, s = e otherwise (S = 0). Routine and
    # semi-routine objects draw from the same rooms, so routine = semi-routine's episode 1.
    graph = lab_graph()
    routine = make_dom(graph, scenario="routine", steps=15, episodes=4, seed=0)
    semi = make_dom(graph, scenario="semi-routine", steps=15, episodes=2, seed=0)
    assert [episode["seed"] for episode in routine["episodes"]] == [1, 1, 1, 1]
    assert routine["episodes"][3]["paths"] == semi["episodes"][0]["paths"]
    assert semi["episodes"][1]["paths"] != semi["episodes"][0]["paths"]


def test_object_stream_is_seeded_by_seed_and_name() -> None:
    graph = lab_graph()
    document = make_dom(
        graph, objects=("mug",), scenario="semi-routine", steps=20, episodes=2, seed=4
    )
    candidates = [n for n, room in graph.nodes(data="room") if room in DEFAULT_OBJECT_ROOMS["mug"]]
    for number, episode in enumerate(document["episodes"], start=1):
        expected = domify.object_path(
            random.Random(f"{4 + number}:mug"), candidates, 20, domify.ShortestPaths(graph)
        )
        assert episode["paths"]["mug"] == expected


def test_adding_objects_does_not_change_the_others() -> None:
    graph = lab_graph()
    alone = make_dom(graph, objects=("mug",), steps=20, episodes=3, seed=2)
    many = make_dom(graph, objects=("phone", "mug", "hat"), steps=20, episodes=3, seed=2)
    for one, other in zip(alone["episodes"], many["episodes"], strict=True):
        assert one["paths"]["mug"] == other["paths"]["mug"]


def test_domify_reads_the_graph_of_a_dom_too() -> None:
    graph = lab_graph()
    first = make_dom(graph, steps=10, episodes=2, seed=1)
    again = domify.run(domify.DomifyConfig(steps=10, episodes=2, seed=1), first).document
    assert again["episodes"] == first["episodes"]
    assert again["graph_sha256"] == first["graph_sha256"]


def test_document_records_its_parameters() -> None:
    document = make_dom(lab_graph(), scenario="routine", steps=7, episodes=2, seed=9)
    assert document["format"] == "real2sim/dom"
    assert (document["steps"], document["num_episodes"], document["seed"]) == (7, 2, 9)
    assert document["params"]["scenario"] == "routine"
    assert document["params"]["stay_choices"] == [2, 3]
    assert document["graph_sha256"] == documents.sha256_json(document["graph"])


# --------------------------------------------------------------------------- scenario specs


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("semi-routine", ("semi-routine", {})),
        ("Fully-Routine", ("routine", {})),
        ("semi_routine", ("semi-routine", {})),
        ("mug=routine,phone=random", (None, {"mug": "routine", "phone": "random"})),
        ("random, mug=routine", ("random", {"mug": "routine"})),
        ("Water Bottle=static,static", ("static", {"water-bottle": "static"})),
    ],
)
def test_parse_scenario_spec(text: str, expected: tuple[Any, dict[str, str]]) -> None:
    assert domify.parse_scenario_spec(text) == expected


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sometimes", "--scenario: 'sometimes' is not a scenario; use one of static, random"),
        ("mug=often", "--scenario: 'often' is not a scenario"),
        ("random,routine", "--scenario: two default scenarios given ('random' and 'routine')"),
        ("=routine", "--scenario: '=routine' has no object name before '='"),
        (" , ", "--scenario: empty"),
    ],
)
def test_bad_scenario_spec(text: str, message: str) -> None:
    with pytest.raises(InputError) as caught:
        domify.parse_scenario_spec(text)
    assert message in str(caught.value)


def test_only_the_named_objects_with_per_object_scenarios() -> None:
    graph = lab_graph()
    default, per_object = domify.parse_scenario_spec("mug=routine,phone=random")
    document = make_dom(
        graph, scenario=default, object_scenarios=per_object, steps=15, episodes=3, seed=0
    )
    assert {name: e["scenario"] for name, e in entries(document).items()} == {
        "mug": "routine",
        "phone": "random",
    }
    assert document["params"]["scenario"] == "mixed"
    mug_paths = [episode["paths"]["mug"] for episode in document["episodes"]]
    assert mug_paths[0] == mug_paths[1] == mug_paths[2]
    phone_paths = [episode["paths"]["phone"] for episode in document["episodes"]]
    assert len({tuple(path) for path in phone_paths}) > 1
    assert [episode["seed"] for episode in document["episodes"]] == [1, 2, 3]
    routine_alone = make_dom(graph, scenario="routine", objects=("mug",), steps=15, episodes=1)
    assert routine_alone["episodes"][0]["paths"]["mug"] == mug_paths[0]


def test_default_scenario_with_one_object_overridden() -> None:
    graph = lab_graph()
    default, per_object = domify.parse_scenario_spec("random,mug=routine")
    document = make_dom(
        graph, scenario=default, object_scenarios=per_object, steps=15, episodes=2, seed=0
    )
    scenarios_by_name = {name: e["scenario"] for name, e in entries(document).items()}
    assert len(scenarios_by_name) == 21
    assert scenarios_by_name.pop("mug") == "routine"
    assert set(scenarios_by_name.values()) == {"random"}
    first, second = document["episodes"]
    assert first["paths"]["mug"] == second["paths"]["mug"]
    assert first["paths"] != second["paths"]


def test_per_object_scenario_keeps_skipping_default_objects_without_rooms() -> None:
    # Only 'mug' is named; the rest are the default set, whose objects without rooms in this
    # graph (Bedroom, Garage, ... are missing) must be skipped with a warning, as they are
    # without the 'mug=routine' part, not turned into errors.
    graph = lab_graph()
    plain = domify.run(
        domify.DomifyConfig(scenario="semi-routine", steps=10, episodes=1),
        scene_graph_document(graph),
    )
    assert plain.skipped  # screwdriver, dumbbells, ...
    default, per_object = domify.parse_scenario_spec("semi-routine,mug=routine")
    result = domify.run(
        domify.DomifyConfig(scenario=default, object_scenarios=per_object, steps=10, episodes=1),
        scene_graph_document(graph),
    )
    assert [entry["name"] for entry in result.skipped] == [e["name"] for e in plain.skipped]
    assert entries(result.document)["mug"]["scenario"] == "routine"


# --------------------------------------------------------------------------- missing rooms


def test_default_objects_without_rooms_are_skipped_with_a_warning() -> None:
    graph = build_graph({"a": "Gym", "b": None, "c": "Gym"}, [("a", "b", 1.0), ("b", "c", 1.0)])
    result = domify.run(domify.DomifyConfig(steps=5, episodes=1), scene_graph_document(graph))
    placed = {obj.name for obj in result.objects}
    expected = {name for name, rooms in DEFAULT_OBJECT_ROOMS.items() if "Gym" in rooms}
    assert (
        placed == expected == {"dumbbells", "jumprope", "smartwatch", "phone", "headphones", "hat"}
    )
    assert {entry["name"] for entry in result.skipped} == set(DEFAULT_OBJECTS) - expected
    assert any(w.startswith("skipped 15 of the default objects") for w in result.warnings)
    toothbrush = next(e for e in result.document["skipped_objects"] if e["name"] == "toothbrush")
    assert (
        "none of its rooms (Bedroom, Bathroom) is in the graph (graph rooms: Gym)"
        in (toothbrush["reason"])
    )


@pytest.mark.parametrize(
    "config",
    [
        domify.DomifyConfig(objects=("dumbbells",)),
        domify.DomifyConfig(scenario=None, object_scenarios={"dumbbells": "routine"}),
        domify.DomifyConfig(
            habits={
                "dumbbells": {"places": [], "rooms": ["Gym"], "nodes": [], "label": "Dumbbells"}
            }
        ),
    ],
    ids=["objects", "scenario", "habits"],
)
def test_named_object_without_rooms_is_an_error(config: domify.DomifyConfig) -> None:
    graph = lab_graph()  # no Gym
    with pytest.raises(GraphError) as caught:
        domify.run(dataclasses.replace(config, require_rooms=True), scene_graph_document(graph))
    assert str(caught.value).startswith(
        "object 'dumbbells' cannot be placed: none of its rooms (Gym) is in the graph "
        "(graph rooms: Bathroom, Kitchen, Lounge, Office)"
    )


def test_named_object_without_rooms_falls_back_to_the_room_less_nodes() -> None:
    graph = lab_graph()  # no Gym; its corridor has no room
    unknown = [node for node, room in graph.nodes(data="room") if not room]
    result = domify.run(
        domify.DomifyConfig(objects=("dumbbells", "mug"), steps=5, episodes=2),
        scene_graph_document(graph),
    )
    params = result.document["params"]
    assert params["room_fallback"] == {"objects": ["dumbbells"], "nodes": "unknown-room"}
    for episode in result.document["episodes"]:
        assert set(episode["paths"]["dumbbells"]) <= set(unknown)
    assert any("dumbbells" in line and "rooms set" in line for line in result.warnings)
    documents.check_dom(result.document)


def test_graph_without_rooms_still_gets_a_dom_unless_rooms_are_required() -> None:
    graph = line_graph(4, [None] * 4)
    config = domify.DomifyConfig(steps=5, episodes=1)
    with pytest.raises(GraphError, match="no object can be placed: the graph has no node in any"):
        domify.run(dataclasses.replace(config, require_rooms=True), scene_graph_document(graph))
    result = domify.run(config, scene_graph_document(graph))
    assert len(result.document["objects"]) == 21  # every object, on any node
    assert result.document["params"]["room_fallback"]["nodes"] == "any"
    assert result.document["skipped_objects"] == []
    document = make_dom(graph, scenario="random", steps=5, episodes=1)
    assert len(document["objects"]) == 21
    assert "room_fallback" not in document["params"]  # random needs no rooms


def test_unknown_object_without_habits_is_an_error() -> None:
    with pytest.raises(
        InputError,
        match=r"object 'unicorn' is not in the paper's table .* "
        r"describe where it lives in a habits file \(--habits\)",
    ):
        make_dom(lab_graph(), objects=("Unicorn",))


@pytest.mark.parametrize(
    ("steps", "episodes", "message"),
    [
        (0, 1, "--steps must be at least 1, got 0."),
        (5, 0, "--episodes must be at least 1, got 0."),
    ],
)
def test_steps_and_episodes_must_be_positive(steps: int, episodes: int, message: str) -> None:
    with pytest.raises(InputError) as caught:
        make_dom(lab_graph(), steps=steps, episodes=episodes)
    assert str(caught.value) == message


# --------------------------------------------------------------------------- habits files

LAB_HABITS_YAML = """\
# where our things live
black remote: [sofa, desk_1]
White Mug:
  rooms: [kitchen]
  nodes: [meeting_table]
  scenario: routine
  label: White mug
toothbrush: bathroom
"""

LAB_HABITS_JSON = {
    "objects": {
        "black remote": ["sofa", "desk_1"],
        "White Mug": {
            "rooms": ["kitchen"],
            "nodes": ["meeting_table"],
            "scenario": "routine",
            "label": "White mug",
        },
        "toothbrush": "bathroom",
    }
}


def test_habits_yaml_and_json_read_the_same(tmp_path: Path) -> None:
    yaml_file = tmp_path / "habits.yaml"
    yaml_file.write_text(LAB_HABITS_YAML, encoding="utf-8")
    json_file = tmp_path / "habits.json"
    json_file.write_text(json.dumps(LAB_HABITS_JSON), encoding="utf-8")
    habits = domify.read_habits(yaml_file)
    assert habits == domify.read_habits(json_file)
    assert habits == {
        "black-remote": {
            "label": "black remote",
            "places": ["sofa", "desk_1"],
            "rooms": [],
            "nodes": [],
        },
        "white-mug": {
            "label": "White mug",
            "places": [],
            "rooms": ["Kitchen"],
            "nodes": ["meeting_table"],
            "scenario": "routine",
        },
        "toothbrush": {"label": "toothbrush", "places": ["bathroom"], "rooms": [], "nodes": []},
    }


def test_habits_place_objects_at_nodes_and_rooms(tmp_path: Path) -> None:
    path = tmp_path / "habits.yaml"
    path.write_text(LAB_HABITS_YAML, encoding="utf-8")
    graph = lab_graph()
    document = make_dom(
        graph,
        habits=domify.read_habits(path),
        scenario="semi-routine",
        steps=30,
        episodes=3,
        seed=0,
    )
    by_name = entries(document)
    assert list(by_name) == ["black-remote", "white-mug", "toothbrush"]  # only the habits'
    # "the black remote lives at the sofa node and the desk node"
    assert by_name["black-remote"]["nodes"] == ["sofa", "desk_1"]
    assert by_name["black-remote"]["destinations"] == 2
    assert by_name["white-mug"] == {
        "name": "white-mug",
        "label": "White mug",
        "scenario": "routine",
        "rooms": ["Kitchen"],
        "nodes": ["meeting_table"],
        "destinations": 2,
    }
    # "bathroom" is a node id here, so the node wins over the room of the same name
    assert by_name["toothbrush"]["nodes"] == ["bathroom"]
    homes = {
        "black-remote": {"sofa", "desk_1"},
        "white-mug": {"kitchenette", "meeting_table"},
        "toothbrush": {"bathroom"},
    }
    for episode in document["episodes"]:
        for name, path_ in episode["paths"].items():
            stays = {node for node, length in runs_of(path_) if length >= 2}
            assert stays <= homes[name], (name, path_)
        assert set(episode["paths"]["toothbrush"]) == {"bathroom"}
    remote_stays = {
        node
        for e in document["episodes"]
        for node, length in runs_of(e["paths"]["black-remote"])
        if length >= 2
    }
    assert remote_stays == {"sofa", "desk_1"}
    mugs = [episode["paths"]["white-mug"] for episode in document["episodes"]]
    assert mugs[0] == mugs[1] == mugs[2]  # the habits file said routine


def test_objects_option_picks_from_the_habits(tmp_path: Path) -> None:
    path = tmp_path / "habits.yaml"
    path.write_text(LAB_HABITS_YAML, encoding="utf-8")
    document = make_dom(
        lab_graph(),
        habits=domify.read_habits(path),
        objects=("Black Remote", "phone"),
        steps=10,
        episodes=1,
    )
    assert [entry["name"] for entry in document["objects"]] == ["black-remote", "phone"]
    assert entries(document)["phone"]["rooms"] == list(DEFAULT_OBJECT_ROOMS["phone"])


def test_habits_keep_node_ids_that_look_like_numbers(tmp_path: Path) -> None:
    # Photo folders are often named 01, 02, ...: a habits file naming them must find them.
    graph = build_graph(
        {"01": "Office", "02": None, "10": "Lounge"}, [("01", "02", 1.0), ("02", "10", 1.0)]
    )
    path = tmp_path / "habits.yaml"
    path.write_text("remote: [01, 10]\n", encoding="utf-8")
    document = make_dom(graph, habits=domify.read_habits(path), steps=10, episodes=1)
    assert entries(document)["remote"]["nodes"] == ["01", "10"]


BAD_HABITS = {
    "not-yaml": ("mug: [Office\n", "not valid YAML or JSON"),
    "empty": ("", "expected a mapping of objects to where they live"),
    "a-list": ("- mug\n- phone\n", "expected a mapping of objects to where they live"),
    "unknown-key": ("mug: {rooms: [Office], colour: white}\n", "unknown keys ['colour']"),
    "not-a-room": ("mug: {rooms: [Attic]}\n", "object 'mug': 'Attic' is not a room; rooms are"),
    "nowhere": ("mug: {rooms: []}\n", "object 'mug': says nowhere it lives"),
    "bad-scenario": ("mug: {rooms: [Office], scenario: daily}\n", "'daily' is not a scenario"),
    "nested-list": ("mug: {nodes: [[a, b]]}\n", "object 'mug': 'nodes' must be a list of names"),
    "number-entry": ("mug: {rooms: {a: 1}}\n", "object 'mug': 'rooms' must be a list of names"),
    "no-name": ("'--': [Office]\n", "object '--': the name has no letters or digits"),
}


@pytest.mark.parametrize("problem", sorted(BAD_HABITS))
def test_bad_habits_file_is_refused_naming_it(tmp_path: Path, problem: str) -> None:
    text, message = BAD_HABITS[problem]
    path = tmp_path / "habits.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        domify.read_habits(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


def test_missing_habits_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nothere\.yaml: cannot read the habits file"):
        domify.read_habits(tmp_path / "nothere.yaml")


def test_habit_places_must_exist_in_the_graph(tmp_path: Path) -> None:
    graph = lab_graph()
    path = tmp_path / "habits.yaml"
    path.write_text("mug: [attic]\n", encoding="utf-8")
    with pytest.raises(
        InputError,
        match=r"habits: object 'mug': 'attic' is neither a node of the "
        r"graph nor a room",
    ):
        make_dom(graph, habits=domify.read_habits(path))
    path.write_text("mug: {nodes: [attic]}\n", encoding="utf-8")
    with pytest.raises(GraphError, match=r"habits: object 'mug': node 'attic' is not in the graph"):
        make_dom(graph, habits=domify.read_habits(path))
