"""Small hand-made DOM documents and random walks on them, for the evaluation tests."""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

from real2sim.evaluate.task import DomView


def dom_document(
    nodes: int,
    edges: Sequence[tuple[int, int]],
    episodes: Sequence[dict[str, list[int]]],
    scenario: str = "random",
    first_seed: int = 0,
) -> dict[str, Any]:
    """A DOM document on nodes "0".."n-1" with unit edges: one path (node numbers) per object
    per episode, episode ``i`` seeded ``first_seed + i``."""
    steps = len(next(iter(episodes[0].values()))) if episodes[0] else 1
    return {
        "format": "real2sim/dom",
        "version": 1,
        "params": {"scenario": scenario},
        "graph": {
            "directed": False,
            "multigraph": False,
            "graph": {},
            "nodes": [{"id": str(v)} for v in range(nodes)],
            "edges": [{"source": str(a), "target": str(b), "distance": 1.0} for a, b in edges],
        },
        "steps": steps,
        "objects": [{"name": name} for name in episodes[0]],
        "episodes": [
            {
                "episode": i + 1,
                "seed": first_seed + i,
                "paths": {k: [str(v) for v in p] for k, p in ep.items()},
            }
            for i, ep in enumerate(episodes)
        ],
    }


def connected_random_edges(rng: random.Random, nodes: int, density: float) -> list[tuple[int, int]]:
    """Random edges plus a line through every node (so that no_stay always has a move)."""
    edges = [(a, b) for a in range(nodes) for b in range(a + 1, nodes) if rng.random() < density]
    return edges + [(v - 1, v) for v in range(1, nodes)]


def random_walk(dom: DomView, start: str, rng: random.Random, no_stay: bool) -> list[str]:
    """A walk of T nodes from ``start``, each move drawn uniformly."""
    walk = [start]
    for _ in range(dom.steps - 1):
        moves = dom.moves(walk[-1], no_stay)
        walk.append(moves[rng.randrange(len(moves))])
    return walk
