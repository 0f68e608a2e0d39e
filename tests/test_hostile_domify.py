"""Hostile inputs to domify: huge graphs, huge T and E, alias bombs and keys given twice in a
habits file, an empty object list. Each is a one-line refusal or a result in bounded time and
memory, through the real command line where a user would meet it; the paths stay exactly the
ones networkx's Dijkstra gives, so existing DOMs stay byte-identical."""

from __future__ import annotations

import json
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import networkx as nx
import pytest
import yaml
from helpers_graphs import (
    build_graph,
    connected_graphs,
    lab_graph,
    scene_graph_document,
    write_scene_graph,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from real2sim import documents, domify, mp3d
from real2sim.errors import InputError, Real2SimError
from real2sim.rooms import ROOMS

FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


def real2sim(*args: Any, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """``python -m real2sim ARGS`` in ``cwd``; a run that outlives ``timeout`` fails the test."""
    command = [sys.executable, "-m", "real2sim", *map(str, args)]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def assert_refused(result: subprocess.CompletedProcess[str], *fragments: str) -> str:
    """Exit status 1, no traceback, one 'error: ...' line holding every fragment."""
    assert result.returncode == 1, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    for fragment in fragments:
        assert fragment in errors[0], (fragment, errors[0])
    return errors[0]


def grid_graph(side: int) -> nx.Graph:
    """A side x side grid, one metre between neighbours (ties everywhere), rooms in blocks of
    10 x 10 nodes (so every default object has places all over the grid)."""
    graph = nx.Graph(name=f"grid{side}", distance_unit="m")
    for row in range(side):
        for column in range(side):
            room = ROOMS[((row // 10) * 7 + column // 10) % len(ROOMS)]
            graph.add_node(f"{row}-{column}", room=room)
    for row in range(side):
        for column in range(side):
            if column + 1 < side:
                graph.add_edge(f"{row}-{column}", f"{row}-{column + 1}", distance=1.0)
            if row + 1 < side:
                graph.add_edge(f"{row}-{column}", f"{row + 1}-{column}", distance=1.0)
    return graph


# --------------------------------------------------------------------------- the same paths


def assert_networkx_paths(graph: nx.Graph, sources: list[str]) -> None:
    paths = domify.ShortestPaths(graph, budget=3 * graph.number_of_nodes())
    for source in sources:
        expected = nx.single_source_dijkstra_path(graph, source, weight="distance")
        for target in graph:  # in graph order: the searches are resumed, then reused
            if target in expected:
                assert paths(source, target) == expected[target], (source, target)


def test_shortest_paths_are_networkxs_on_the_mp3d_scans(mp3d_dir: Path) -> None:
    for scan in mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,))):
        graph = documents.graph_of(scan.document)
        assert_networkx_paths(graph, list(graph)[::7])


def test_shortest_paths_are_networkxs_where_every_path_ties() -> None:
    assert_networkx_paths(grid_graph(14), ["0-0", "7-7", "13-2", "5-13"])


def test_searches_dropped_and_resumed_keep_the_paths() -> None:
    # Room for two searches: interleaved sources are dropped, started again and resumed.
    graph = grid_graph(20)
    paths = domify.ShortestPaths(graph, budget=2 * graph.number_of_nodes())
    rng = random.Random(3)
    nodes = list(graph)
    sources = rng.sample(nodes, 5)
    expected = {s: nx.single_source_dijkstra_path(graph, s, weight="distance") for s in sources}
    for _ in range(400):
        source, target = rng.choice(sources), rng.choice(nodes)
        assert paths(source, target) == expected[source][target], (source, target)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(graph=connected_graphs(max_nodes=14))
def test_shortest_paths_are_networkxs_on_random_graphs(graph: nx.Graph) -> None:
    assert_networkx_paths(graph, list(graph))


# sha256 of the episodes of DOMs made before paths were computed on demand (T=30, E=20, S=0).
PINNED_EPISODES = {
    ("2azQ1b91cZZ", "static"): "46943a45543a7d27",
    ("2azQ1b91cZZ", "random"): "7ad2a03e5ed01ae5",
    ("2azQ1b91cZZ", "semi-routine"): "7a891f758d0b899b",
    ("2azQ1b91cZZ", "routine"): "c51f27cfdcfea875",
    ("8194nk5LbLH", "random"): "3af079e5fca5906e",
    ("8194nk5LbLH", "semi-routine"): "664f1a03d199a2e7",
    ("QUCTc6BB5sX", "semi-routine"): "66a34e2164e37ca4",
    ("zsNo4HB9uLZ", "random"): "26ae4382442c0d99",
    ("zsNo4HB9uLZ", "routine"): "41b7911b4ec2c729",
}


def episodes_sha(graph_document: dict[str, Any], **options: Any) -> str:
    document = domify.run(domify.DomifyConfig(**options), graph_document).document
    return documents.sha256_json(document["episodes"])[:16]


def test_doms_stay_byte_identical(mp3d_dir: Path) -> None:
    scans = {scan.scan: scan.document for scan in mp3d.run(mp3d.ImportConfig((mp3d_dir,)))}
    for (scan, scenario), expected in PINNED_EPISODES.items():
        assert episodes_sha(scans[scan], scenario=scenario) == expected, (scan, scenario)
    assert episodes_sha(scene_graph_document(lab_graph())) == "97812954e3c82186"
    rooms = {
        f"{r}-{c}": "Kitchen" if (r + c) % 3 == 0 else "Lounge"
        for r in range(12)
        for c in range(12)
    }
    edges = [(f"{r}-{c}", f"{r}-{c + 1}", 1.0) for r in range(12) for c in range(11)]
    edges += [(f"{r}-{c}", f"{r + 1}-{c}", 1.0) for r in range(11) for c in range(12)]
    grid = scene_graph_document(build_graph(rooms, edges, name="grid"))
    assert episodes_sha(grid, scenario="random", steps=40) == "37c81cd4856049e3"


# --------------------------------------------------------------------------- bounded memory

MEASURED_RUN = """\
import resource, runpy, sys
limit = 1536 * 2**20  # address space: a run that needs gigabytes fails fast instead of swapping
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
sys.argv = ["real2sim", *sys.argv[1:]]
try:
    runpy.run_module("real2sim", run_name="__main__")
finally:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu, peak = usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024
    # ru_maxrss survives exec: a child forked from a big pytest process starts with its
    # parent's peak. Linux's VmHWM belongs to this program's own memory, so prefer it.
    try:
        with open("/proc/self/status") as status:
            hwm = [line for line in status if line.startswith("VmHWM:")]
        peak = int(hwm[0].split()[1]) / 1024 if hwm else peak
    except OSError:
        pass
    print(f"measured {cpu:.2f} s {peak:.0f} MB", file=sys.stderr)
"""


def test_a_10k_node_grid_is_domified_in_bounded_time_and_memory(tmp_path: Path) -> None:
    # Before: a full path dict cached per source, 43 s and 2.9 GB for this very grid.
    graph_file = write_scene_graph(grid_graph(100), tmp_path / "grid.json")
    script = tmp_path / "measured.py"
    script.write_text(MEASURED_RUN, encoding="utf-8")
    command = [sys.executable, str(script), "domify", graph_file, "-T", "30", "-E", "20"]
    command += ["-o", tmp_path / "grid.dom.json"]
    result = subprocess.run(
        list(map(str, command)), cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    seconds, megabytes = (float(x) for x in result.stderr.split("measured ")[1].split()[::2])
    assert megabytes < 300, result.stderr
    assert seconds < 20, result.stderr  # CPU seconds of the whole command: about 6
    dom = documents.read_document(tmp_path / "grid.dom.json", expected="dom")
    assert len(dom["objects"]) == 21 and len(dom["episodes"]) == 20


# --------------------------------------------------------------------------- limits


def test_huge_steps_are_refused_at_once(tmp_path: Path) -> None:
    lab = write_scene_graph(lab_graph(), tmp_path / "lab.json")
    start = time.perf_counter()
    result = real2sim("domify", lab, "-T", "100000000", cwd=tmp_path, timeout=30)
    assert_refused(result, "--steps 100,000,000 is more than the limit of 100,000")
    assert time.perf_counter() - start < 20
    assert not list(tmp_path.glob("*.dom.json"))


def test_huge_episodes_are_refused_at_once(tmp_path: Path) -> None:
    lab = write_scene_graph(lab_graph(), tmp_path / "lab.json")
    result = real2sim("domify", lab, "-E", "2000000", cwd=tmp_path, timeout=30)
    assert_refused(result, "--episodes 2,000,000 is more than the limit of 100,000")


def test_steps_times_episodes_over_the_limit_is_refused_with_the_estimate(tmp_path: Path) -> None:
    lab = write_scene_graph(lab_graph(), tmp_path / "lab.json")
    result = real2sim("domify", lab, "-T", "50000", "-E", "50000", cwd=tmp_path, timeout=30)
    assert_refused(
        result,
        "--steps 50,000 x --episodes 50,000 x even 1 object = 2,500,000,000 positions",
        "over the limit of 20,000,000 positions and 1.0 GB",
    )


def test_steps_episodes_and_objects_over_the_limit_is_refused_before_generation() -> None:
    # 21 objects x 1000 x 1000 = 21 million positions: generated in full before.
    with pytest.raises(InputError) as caught:
        domify.run(
            domify.DomifyConfig(scenario="random", steps=1000, episodes=1000),
            scene_graph_document(lab_graph()),
        )
    message = str(caught.value)
    assert "--steps 1,000 x --episodes 1,000 x 21 objects = 21,000,000 positions" in message
    assert "a DOM of about" in message and "limit of 20,000,000 positions" in message
    assert "\n" not in message


def test_a_dom_too_big_for_its_long_node_ids_is_refused() -> None:
    # 100,000 positions are few, but each names a node id of 20,000 characters: 2 GB.
    long_ids = build_graph({"a" * 20_000: "Kitchen", "b" * 20_000: "Kitchen"}, [])
    long_ids.add_edge("a" * 20_000, "b" * 20_000, distance=1.0)
    with pytest.raises(InputError, match=r"a DOM of about 2\.0 GB: over the limit"):
        domify.run(
            domify.DomifyConfig(objects=("mug",), steps=1000, episodes=100),
            scene_graph_document(long_ids),
        )


def test_an_empty_object_list_says_so(tmp_path: Path) -> None:
    # Before: "no object can be placed: the graph has no node in any object's rooms".
    with pytest.raises(InputError, match=r"^--objects: the object list is empty"):
        domify.run(domify.DomifyConfig(objects=()), scene_graph_document(lab_graph()))
    lab = write_scene_graph(lab_graph(), tmp_path / "lab.json")
    line = assert_refused(real2sim("domify", lab, "--objects", ",", cwd=tmp_path), "--objects")
    assert "rooms" not in line


# --------------------------------------------------------------------------- habits files

# 400 bytes: eight levels of nine aliases as one object's label, 43 million strings in all.
ALIAS_BOMB_LABEL = """\
# where the mug lives, and what it is called on screen: label
mug:
  rooms: [Kitchen]
  label: [&a [White mug,lol,lol,lol,lol,lol,lol,lol,lol],
    &b [*a,*a,*a,*a,*a,*a,*a,*a,*a],
    &c [*b,*b,*b,*b,*b,*b,*b,*b,*b],
    &d [*c,*c,*c,*c,*c,*c,*c,*c,*c],
    &e [*d,*d,*d,*d,*d,*d,*d,*d,*d],
    &f [*e,*e,*e,*e,*e,*e,*e,*e,*e],
    &g [*f,*f,*f,*f,*f,*f,*f,*f,*f],
    [*g,*g,*g,*g,*g,*g,*g,*g,*g]]
"""


def test_an_alias_bomb_in_a_habits_file_is_refused_in_milliseconds(tmp_path: Path) -> None:
    # Before: a 312 MB DOM, its label the bomb's expansion.
    assert len(ALIAS_BOMB_LABEL.encode()) == 400
    lab = write_scene_graph(lab_graph(), tmp_path / "lab.json")
    habits = tmp_path / "habits.yaml"
    habits.write_text(ALIAS_BOMB_LABEL, encoding="utf-8")
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"field 'mug\.label\[0\]': .*anchors and aliases"):
        domify.read_habits(habits)
    assert time.perf_counter() - start < 0.5
    result = real2sim("domify", lab, "--habits", habits, "-o", "out.json", cwd=tmp_path)
    assert_refused(result, "habits.yaml: field 'mug.label[0]'", "are not accepted")
    assert not (tmp_path / "out.json").exists()


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("mug: [Office]\nphone: [Kitchen]\nmug: [Kitchen]\n", "field 'mug': the key 'mug'"),
        ("mug: {rooms: [Office], rooms: [Kitchen]}\n", "field 'mug.rooms': the key 'rooms'"),
        ('{"mug": ["Office"], "mug": ["Kitchen"]}', "field 'mug': the key 'mug'"),
    ],
    ids=["object", "rooms", "json"],
)
def test_a_key_given_twice_in_a_habits_file_is_refused(
    tmp_path: Path, text: str, field: str
) -> None:
    # Before: the first definition was dropped without a word.
    habits = tmp_path / "habits.yaml"
    habits.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        domify.read_habits(habits)
    assert str(caught.value).startswith(f"{habits}: {field} is given twice")


def test_a_habits_message_never_holds_a_huge_value_in_full(tmp_path: Path) -> None:
    habits = tmp_path / "habits.yaml"
    habits.write_text(f"mug: {{rooms: [{'Attic' * 20_000}]}}\n", encoding="utf-8")
    with pytest.raises(InputError, match="is not a room") as caught:
        domify.read_habits(habits)
    assert len(str(caught.value)) < 600 and "..." in str(caught.value)


def test_deep_nesting_in_a_habits_file_is_refused(tmp_path: Path) -> None:
    habits = tmp_path / "habits.json"
    habits.write_text('{"mug": ' + "[" * 100_000 + "]" * 100_000 + "}", encoding="utf-8")
    with pytest.raises(InputError, match="nested more than 32 levels deep"):
        domify.read_habits(habits)


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats()
    | st.sampled_from(["Office", "kitchen", "desk_1", "routine", "01", "", "&a", "*a", "<<"])
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4)
        | st.dictionaries(
            st.sampled_from(["mug", "objects", "rooms", "nodes", "places", "label", "scenario"])
            | st.text(max_size=5),
            children,
            max_size=4,
        )
    ),
    max_leaves=20,
)


def assert_valid_habits(habits: dict[str, dict[str, Any]]) -> None:
    assert habits and all(isinstance(name, str) and name for name in habits)
    for habit in habits.values():
        assert isinstance(habit["label"], str)
        assert all(room in ROOMS for room in habit["rooms"])
        for key in ("places", "nodes"):
            assert all(isinstance(item, str) for item in habit[key])


@FUZZ
@given(value=json_values, as_yaml=st.booleans())
def test_fuzzed_habits_files_give_habits_or_a_real2sim_error(
    tmp_path: Path, value: Any, as_yaml: bool
) -> None:
    habits = tmp_path / "habits.yaml"
    text = yaml.safe_dump(value) if as_yaml else json.dumps(value)
    habits.write_text(text, encoding="utf-8")
    try:
        assert_valid_habits(domify.read_habits(habits))
    except Real2SimError as error:
        assert "\n" not in str(error) and str(error).startswith(str(habits))


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list("ab:-[]{},&*!|>'\"#\n 0.9e")), max_size=60))
def test_fuzzed_habits_text_gives_habits_or_a_real2sim_error(tmp_path: Path, text: str) -> None:
    habits = tmp_path / "habits.yaml"
    habits.write_text(text, encoding="utf-8")
    try:
        assert_valid_habits(domify.read_habits(habits))
    except Real2SimError as error:
        assert "\n" not in str(error)
