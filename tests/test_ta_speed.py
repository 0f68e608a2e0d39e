"""The faster exact TA by node sets (issue 17, item 2): the dominance loop makes the very
decisions of the former one (the same value, aligned trajectory and expansions), and the search
handing over to the integer program past its small budget gives the value of the search alone,
on random DOMs and on real Matterport3D scans under random transit (skipped without
../shared)."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from helpers_doms import connected_random_edges, dom_document, random_walk
from hypothesis import given, settings
from hypothesis import strategies as st

from real2sim import domify, mp3d
from real2sim.evaluate import optimum, protocol, rules
from real2sim.evaluate.set_alignment import BUDGET, set_alignment
from real2sim.evaluate.task import DomView

SHARED = Path(__file__).resolve().parents[2] / "shared"


def _same_as_reference(
    search: optimum.EpisodeSearch, start: str, walk: list[str], program_too: bool = True
) -> None:
    best = search.optimum(start)
    by_time = search.alignment(best, walk)
    fast = set_alignment(search, best, walk, [by_time.trajectory])
    former = set_alignment(search, best, walk, [by_time.trajectory], reference=True)
    assert fast == former
    if not program_too:
        return
    alone = set_alignment(search, best, walk, [by_time.trajectory], budget=BUDGET, proof_seconds=0)
    program = set_alignment(search, best, walk, [by_time.trajectory], budget=0, proof_seconds=120)
    assert fast.exact and program.exact and alone.exact
    assert fast.ta == program.ta == alone.ta


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10**6), nodes=st.integers(2, 8), steps=st.integers(2, 8))
def test_the_set_search_decides_as_the_former_one_on_random_doms(
    seed: int, nodes: int, steps: int
) -> None:
    rng = random.Random(seed)
    edges = connected_random_edges(rng, nodes, 0.4)
    paths = {f"o{k}": [rng.randrange(nodes) for _ in range(steps)] for k in range(6)}
    document = dom_document(nodes, edges, [paths], first_seed=1)
    dom = DomView(document)
    for no_stay in (False, True):
        search = optimum.EpisodeSearch(dom.episode(0), no_stay)
        for start in dom.node_ids[:3]:
            _same_as_reference(search, start, random_walk(dom, start, rng, no_stay))


@pytest.mark.skipif(not (SHARED / "data" / "mp3d").is_dir(), reason="needs ../shared/data/mp3d")
def test_the_set_search_decides_as_the_former_one_on_a_matterport_scan() -> None:
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(SHARED / "data" / "mp3d",)))
    document = next(scan.document for scan in scans if scan.scan == "8194nk5LbLH")
    config = domify.DomifyConfig(scenario="random", steps=30, episodes=2, seed=0)
    dom = DomView(domify.run(config, document).document)
    rng = random.Random(0)
    for e in range(dom.num_episodes):
        search = optimum.EpisodeSearch(dom.episode(e), no_stay=True)
        for k, start in enumerate(protocol.choose_starts(dom, 4, 0, no_stay=True)):
            # The program alone on one of them: it is slower than the search on this scan
            # (8 to 28 s on the others of the first episode).
            program_too = e == 0 and k == 2
            _same_as_reference(
                search, start, random_walk(dom, start, rng, no_stay=True), program_too
            )


@pytest.mark.skipif(not (SHARED / "data" / "mp3d").is_dir(), reason="needs ../shared/data/mp3d")
def test_the_integer_program_proves_what_the_search_takes_long_to_on_a_large_scan() -> None:
    """x8F5xyUWy9e under random transit, the paper's object set: the search alone needs about
    10^5 expansions on the second start; the program, handed the search's incumbent, agrees."""
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(SHARED / "data" / "mp3d",)))
    document = next(scan.document for scan in scans if scan.scan == "x8F5xyUWy9e")
    group = {
        scenario: domify.run(
            domify.DomifyConfig(scenario=scenario, steps=30, episodes=1, seed=0), document
        ).document
        for scenario in ("static", "random", "semi-routine", "routine")
    }
    dom = DomView(rules.common_objects(group, "x8F5xyUWy9e", [])["random"])
    rng = random.Random(0)
    search = optimum.EpisodeSearch(dom.episode(0), no_stay=True)
    handed_over = 0
    for start in protocol.choose_starts(dom, 3, 0, no_stay=True):
        if handed_over:
            break
        walk = random_walk(dom, start, rng, no_stay=True)
        best = search.optimum(start)
        by_time = search.alignment(best, walk)
        now = set_alignment(search, best, walk, [by_time.trajectory])
        alone = set_alignment(
            search, best, walk, [by_time.trajectory], budget=20_000, proof_seconds=0
        )
        assert now.exact
        handed_over += now.solves > 0
        if alone.exact:
            assert now.ta == alone.ta
        else:
            assert now.ta >= alone.ta
    assert handed_over  # the case this is for was met
