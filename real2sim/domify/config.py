"""What domify is asked to do: scenarios, the portable objects and the run's configuration."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from real2sim.errors import InputError
from real2sim.rooms import object_id
from real2sim.strict_json import shown

Scenario = Literal["static", "random", "semi-routine", "routine"]
SCENARIOS: tuple[str, ...] = get_args(Scenario)
_SCENARIO_ALIASES = {
    "fully-routine": "routine",
    "semi": "semi-routine",
    "semiroutine": "semi-routine",
}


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
    require_rooms: bool = False
    """Refuse (GraphError) instead of the room fallback: an object the user named whose rooms
    the graph lacks, or no placeable object at all."""


def normalise_scenario(name: str) -> str:
    key = name.strip().lower().replace("_", "-").replace(" ", "-")
    key = _SCENARIO_ALIASES.get(key, key)
    if key not in SCENARIOS:
        raise InputError(
            f"--scenario: {shown(name)} is not a scenario; use one of {', '.join(SCENARIOS)} "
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
                raise InputError(f"--scenario: {shown(item)} has no object name before '='.")
            per_object[object_id(name)] = normalise_scenario(scenario)
        elif default is not None:
            raise InputError(
                f"--scenario: two default scenarios given ({shown(default)} and {shown(item)})."
            )
        else:
            default = normalise_scenario(item)
    if default is None and not per_object:
        raise InputError("--scenario: empty; use one of " + ", ".join(SCENARIOS) + ".")
    return default, per_object


def episode_seed(seed: int, episode: int, scenario: str) -> int:
    """The seed of ``episode`` (1-based): S+e, or S+1 for routine so its paths never change."""
    return seed + 1 if scenario == "routine" else seed + episode
