"""Habits files: which objects a user has and where each one lives."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from real2sim.domify.config import SCENARIOS, normalise_scenario
from real2sim.errors import InputError
from real2sim.rooms import ROOMS, canonical_room, object_id
from real2sim.strict_json import cut, shown
from real2sim.userfiles import read_user_file

_HABIT_KEYS = ("places", "rooms", "nodes", "scenario", "label")


def read_habits(path: Path) -> dict[str, dict[str, Any]]:
    """Read a habits file (YAML or JSON): which objects a user has and where each one lives.

    Accepted shapes (top level may also be ``{"objects": {...}}``)::

        black-remote: [sofa, desk]          # entries are node ids or room names
        mug: {rooms: [Office, Kitchen], nodes: [coffee_corner], scenario: routine, label: White mug}

    Read with :func:`real2sim.userfiles.read_user_file`: no YAML aliases, no key given twice.
    """
    # Every scalar stays a string, so node ids like 01 or 010 stay what they are (a YAML
    # number would make them 1 and 8); YAML is a superset of JSON, so JSON reads too.
    data = read_user_file(path, "habits file", syntax="yaml-or-json", strings=True)
    if isinstance(data, dict) and set(data) == {"objects"}:
        data = data["objects"]
    if not isinstance(data, dict) or not data:
        raise InputError(
            f"{path}: expected a mapping of objects to where they live, e.g. 'mug: [Office]'."
        )
    habits: dict[str, dict[str, Any]] = {}
    for raw_name, entry in data.items():
        name = object_id(str(raw_name))
        where = f"{path}: object {shown(raw_name)}"
        if not name:
            raise InputError(f"{where}: the name has no letters or digits.")
        habits[name] = _read_habit(where, raw_name, entry)
    return habits


def _read_habit(where: str, raw_name: Any, entry: Any) -> dict[str, Any]:
    """One object's entry: a place, a list of places, or a mapping of _HABIT_KEYS."""
    if isinstance(entry, (list, str)):
        entry = {"places": [entry] if isinstance(entry, str) else entry}
    if not isinstance(entry, dict):
        raise InputError(f"{where}: expected a list of places or a mapping with 'rooms'/'nodes'.")
    unknown = set(entry) - set(_HABIT_KEYS)
    if unknown:
        raise InputError(
            f"{where}: unknown keys {cut(str(sorted(unknown)))} "
            "(use rooms, nodes, scenario, label)."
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
                f"{where}: {shown(room)} is not a room; rooms are {', '.join(ROOMS)} "
                "(use 'nodes' for node ids)."
            ) from None
    habit["rooms"] = [canonical_room(room) for room in habit["rooms"]]
    if "scenario" in entry:
        try:
            habit["scenario"] = normalise_scenario(str(entry["scenario"]))
        except InputError:
            raise InputError(
                f"{where}: 'scenario': {shown(entry['scenario'])} is not a scenario; use one "
                f"of {', '.join(SCENARIOS)}."
            ) from None
    if not (habit["places"] or habit["rooms"] or habit["nodes"]):
        raise InputError(f"{where}: says nowhere it lives; give rooms or node ids.")
    return habit
