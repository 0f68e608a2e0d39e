"""The protocol's rules: the paper's, or the DOMs as given ("free").

``--protocol paper`` applies what the paper states or implies:

* **No staying**, for the agents and for the optimum: "the mask allowing only for selecting
  neighboring nodes" (supplement, TAP-PPO; the Random agent is given the same moves);
* **One object set per scan**: every scenario holds the objects that have a room (or node) in
  the scan, the same set in all four ("The O and Lambda cases in our experiments are based on
  a pre-defined mapping between rooms and possible, portable objects"); a random-transit DOM's
  objects without a room are left out, so RCS compares like with like;
* **Static placements**: ``--static-seed fixed`` (the default) places the static objects once
  (the seed of episode 1) for every episode, as the routine scenario fixes its paths with
  ``s = 1``; ``per-episode`` draws them anew with seed ``S + e``. The paper does not say;
* **Learned agents train on other episodes than those tested**: ``--train-episodes N`` (the
  default N is E) episodes of the same scenario, objects and places made with the seeds that
  follow the DOM's own (``S + E' + 1 ..``, E' the DOM's episodes); 0 trains on the tested
  episodes. A scenario whose every episode has one seed (routine; static with ``fixed``) has no
  other episode to train on: it trains on that seed, as the paper's routine agent must.

``--protocol free`` keeps the DOMs as given: staying allowed, objects as given, static
placements per episode, learned agents trained on the tested episodes (what evaluate did
before the paper protocol). ``auto`` (the default) is ``paper`` when every graph is a
Matterport3D scan (``import-mp3d``) and ``free`` otherwise: a user's own capture has its own
objects (a random-transit object there may have no room on purpose) and may have dead ends
where staying is the only move. Each rule can still be set on its own (``--stay``/``--no-stay``,
``--static-seed``, ``--train-episodes``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

from real2sim.errors import InputError
from real2sim.evaluate.groups import counterpart
from real2sim.strict_json import shown

Protocol = Literal["auto", "paper", "free"]
PROTOCOLS: tuple[str, ...] = get_args(Protocol)
StaticSeed = Literal["fixed", "per-episode"]
STATIC_SEEDS: tuple[str, ...] = get_args(StaticSeed)
MATTERPORT = "matterport3d"


@dataclass(frozen=True)
class Rules:
    """The rules one run applies (every choice resolved)."""

    protocol: str
    """paper or free."""
    no_stay: bool
    same_objects: bool
    static_seed: str
    train_episodes: int
    """Episodes learned agents train on, other than the tested ones; 0: the tested ones."""


def is_matterport(document: Mapping[str, Any]) -> bool:
    """A DOM (or scene graph) of a Matterport3D scan, as ``import-mp3d`` writes it."""
    return document["graph"].get("graph", {}).get("source") == MATTERPORT


def resolve(
    protocol: str,
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
    episodes: int,
    *,
    no_stay: bool | None = None,
    static_seed: str | None = None,
    train_episodes: int | None = None,
) -> Rules:
    """The rules of ``protocol`` (auto: paper for Matterport3D scans), each overridden where
    the caller gave a value."""
    check_options(protocol, static_seed, train_episodes)
    if protocol == "auto":
        every = [dom for group in groups for dom in group.values()]
        protocol = "paper" if every and all(is_matterport(dom) for dom in every) else "free"
    paper = protocol == "paper"
    return Rules(
        protocol=protocol,
        no_stay=paper if no_stay is None else no_stay,
        same_objects=paper,
        static_seed=static_seed or ("fixed" if paper else "per-episode"),
        train_episodes=(episodes if paper else 0) if train_episodes is None else train_episodes,
    )


def check_options(protocol: str, static_seed: str | None, train_episodes: int | None) -> None:
    """The protocol options that are wrong whatever the DOMs are."""
    if protocol not in PROTOCOLS:
        raise InputError(f"--protocol {shown(protocol)}: use one of {', '.join(PROTOCOLS)}.")
    if static_seed is not None and static_seed not in STATIC_SEEDS:
        raise InputError(
            f"--static-seed {shown(static_seed)}: use one of {', '.join(STATIC_SEEDS)}."
        )
    if train_episodes is not None and train_episodes < 0:
        raise InputError(
            "--train-episodes must be 0 (the tested episodes) or more, got "
            f"{shown(train_episodes)}."
        )


# ---------------------------------------------------------------------- the object set


def placed_objects(document: Mapping[str, Any]) -> list[str]:
    """The DOM's objects that have a room or node in its graph, in the DOM's order."""
    graph = document["graph"]
    rooms = {node.get("room") for node in graph["nodes"]} - {None}
    nodes = {str(node["id"]) for node in graph["nodes"]}
    return [
        entry["name"]
        for entry in document["objects"]
        if set(entry.get("rooms", [])) & rooms or set(entry.get("nodes", [])) & nodes
    ]


def restrict_objects(document: Mapping[str, Any], names: Sequence[str]) -> dict[str, Any]:
    """The DOM with only the objects ``names`` (their paths do not depend on the others')."""
    keep = set(names)
    restricted = dict(document)
    restricted["objects"] = [entry for entry in document["objects"] if entry["name"] in keep]
    restricted["episodes"] = [
        {**episode, "paths": {k: p for k, p in episode["paths"].items() if k in keep}}
        for episode in document["episodes"]
    ]
    return restricted


def common_objects(
    group: Mapping[str, Mapping[str, Any]], label: str, warnings: list[str]
) -> dict[str, Mapping[str, Any]]:
    """Every DOM of ``group`` restricted to the objects all of them place in the graph."""
    placed = {scenario: placed_objects(dom) for scenario, dom in group.items()}
    first = next(iter(placed.values()))
    common = [name for name in first if all(name in names for names in placed.values())]
    if not common:
        raise InputError(
            f"{label}: no object has a room in the graph in every scenario, so the paper's "
            "object set is empty; give DOMs of room-bound objects or use --protocol free."
        )
    result: dict[str, Mapping[str, Any]] = {}
    for scenario, dom in group.items():
        left_out = [entry["name"] for entry in dom["objects"] if entry["name"] not in common]
        if left_out:
            warnings.append(
                f"{label}: the {scenario} DOM without {len(left_out)} of its objects "
                f"({', '.join(left_out[:8])}{', ...' if len(left_out) > 8 else ''}): the paper "
                f"protocol scores the same {len(common)} objects, those with a room in the "
                "graph, in every scenario."
            )
            dom = restrict_objects(dom, common)
        result[scenario] = dom
    return result


# ---------------------------------------------------------------------- static placements


def fix_static(document: Mapping[str, Any]) -> dict[str, Any]:
    """The static DOM with episode 1's placement (and seed) in every episode."""
    first = document["episodes"][0]
    fixed = dict(document)
    fixed["episodes"] = [
        {**episode, "seed": first["seed"], "paths": first["paths"]}
        for episode in document["episodes"]
    ]
    return fixed


# ---------------------------------------------------------------------- training episodes


def episode_seeds(document: Mapping[str, Any], count: int | None = None) -> list[int]:
    """The seeds of the DOM's first ``count`` episodes (all of them by default)."""
    episodes = document["episodes"] if count is None else document["episodes"][:count]
    return [int(episode.get("seed", 0)) for episode in episodes]


def training_dom(
    document: Mapping[str, Any], scenario: str, rules: Rules
) -> Mapping[str, Any] | None:
    """The DOM learned agents train on for the tested ``document`` (module docstring); None
    when they train on the tested episodes themselves."""
    if rules.train_episodes == 0:
        return None
    one_seed = scenario == "routine" or (scenario == "static" and rules.static_seed == "fixed")
    # Routine seeds are S+1 whatever the episode; otherwise episode e of seed S' is S'+e, so
    # S' = S + (the DOM's episodes) continues after the last seed the DOM holds.
    seed = int(document.get("seed", 0))
    base = seed if one_seed else seed + len(document["episodes"])
    derived, _ = counterpart(document, scenario, rules.train_episodes, seed=base)
    if scenario == "static" and rules.static_seed == "fixed":
        derived = fix_static(derived)
    return derived


def describe(rules: Rules) -> str:
    """One line for captions: the rules in force."""
    parts = [
        f"protocol {rules.protocol}",
        "no staying" if rules.no_stay else "staying allowed",
        "one object set per graph" if rules.same_objects else "objects as given",
        f"static placements {rules.static_seed}",
    ]
    return ", ".join(parts)
