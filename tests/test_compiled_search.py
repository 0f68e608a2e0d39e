"""The compiled programs (issue 17, item 2) are replicas of the Python ones: on random DOMs
and on real Matterport3D scans under random transit (skipped without ../shared), the optimum,
its trajectory, lower bound and state count, the suffix sets, and TA with its aligned
trajectory and state count are the same whichever runs; episodes of more than 64 objects, and
machines where the compiled code does not load, run in Python."""

from __future__ import annotations

import random
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers_doms import connected_random_edges, dom_document, random_walk
from hypothesis import given, settings
from hypothesis import strategies as st

from real2sim import domify, mp3d
from real2sim.evaluate import optimum, protocol, rules
from real2sim.evaluate.task import DomView

SHARED = Path(__file__).resolve().parents[2] / "shared"


def _both(dom: DomView, episode: int, no_stay: bool, starts: list[str], seed: int) -> int:
    """Compare the two programs on ``starts``; the number of exact TA passes that ran."""
    fast = optimum.EpisodeSearch(dom.episode(episode), no_stay)
    slow = optimum.EpisodeSearch(dom.episode(episode), no_stay, compiled=False)
    assert fast._compiled and not slow._compiled
    rng = random.Random(seed)
    proofs = 0
    for start in starts:
        best, reference = fast.optimum(start), slow.optimum(start)
        assert best == reference
        r = dom.node_index(start)
        sets, expected_sets = fast.suffix_sets(r, best.value), slow.suffix_sets(r, best.value)
        assert sets.pairs == expected_sets.pairs  # the same sets at each (t, v), in order
        assert [list(layer) for layer in sets.layers] == [list(la) for la in expected_sets.layers]
        walks = [random_walk(dom, start, rng, no_stay) for _ in range(2)]
        walks.append(list(best.trajectory[:1]) + random_walk(dom, start, rng, no_stay)[1:])
        for walk in walks:
            aligned, expected = fast.alignment(best, walk), slow.alignment(reference, walk)
            assert aligned == expected, (start, walk)
            proofs += aligned.states > 0
    return proofs


def _random_document(rng: random.Random, nodes: int, steps: int, objects: int) -> dict[str, Any]:
    paths = {
        f"o{k}": [rng.randrange(nodes)] * steps
        if rng.random() < 0.3
        else [rng.randrange(nodes) for _ in range(steps)]
        for k in range(objects)
    }
    return dom_document(nodes, connected_random_edges(rng, nodes, 0.35), [paths], first_seed=1)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 10**6),
    nodes=st.integers(2, 12),
    steps=st.integers(1, 14),
    objects=st.integers(0, 64),
)
def test_the_compiled_programs_replicate_the_python_ones_on_random_doms(
    seed: int, nodes: int, steps: int, objects: int
) -> None:
    rng = random.Random(seed)
    dom = DomView(_random_document(rng, nodes, steps, objects))
    for no_stay in (False, True):
        _both(dom, 0, no_stay, dom.node_ids[:4], seed)


def test_where_the_compiled_programs_do_not_load_the_search_runs_in_python(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = random.Random(5)
    dom = DomView(_random_document(rng, 6, 6, 8))
    expected = optimum.EpisodeSearch(dom.episode(0)).optimum("0")
    monkeypatch.setitem(sys.modules, "real2sim.evaluate.compiled", None)  # import fails
    monkeypatch.setattr(optimum, "_LOADED", [])
    search = optimum.EpisodeSearch(dom.episode(0))
    assert not search._compiled
    assert search.optimum("0") == expected
    optimum.EpisodeSearch(dom.episode(0))
    warning = capsys.readouterr().err
    assert warning.count("the compiled exact search did not load") == 1  # said once
    assert "NUMBA_CACHE_DIR" in warning


def test_more_than_64_objects_run_in_python() -> None:
    rng = random.Random(3)
    dom = DomView(_random_document(rng, 6, 6, 70))
    search = optimum.EpisodeSearch(dom.episode(0))
    assert not search._compiled
    best = search.optimum("0")
    assert best.value == optimum.brute_force(dom.episode(0), "0")[0]


@pytest.mark.skipif(not (SHARED / "data" / "mp3d").is_dir(), reason="needs ../shared/data/mp3d")
@pytest.mark.parametrize("scan", ["8194nk5LbLH", "EU6Fwq7SyZv", "x8F5xyUWy9e"])
def test_the_compiled_programs_replicate_the_python_ones_on_matterport_scans(scan: str) -> None:
    """The paper's setting: random transit, the paper's object set, no staying, T = 30;
    EU6Fwq7SyZv and x8F5xyUWy9e are the scans where exact TA was slowest."""
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(SHARED / "data" / "mp3d",)))
    document = next(s.document for s in scans if s.scan == scan)
    group = {
        scenario: domify.run(
            domify.DomifyConfig(scenario=scenario, steps=30, episodes=2, seed=0), document
        ).document
        for scenario in ("static", "random", "semi-routine", "routine")
    }
    dom = DomView(rules.common_objects(group, scan, [])["random"])
    proofs = 0
    for episode in range(2):
        starts = protocol.choose_starts(dom, 3, episode, no_stay=True)
        proofs += _both(dom, episode, True, starts, episode)
    assert proofs > 0  # the exact TA pass ran, not only the beam
