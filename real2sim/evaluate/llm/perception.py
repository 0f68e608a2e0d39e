"""What an LGX agent sees from its node: the object list towards each adjacent node.

The supplement: the list is "a set of objects that have been detected using YOLO-v8", plus
"if a portable object is present at a certain node at a given timestep, we add it". Here, for
each neighbour ``u`` of the agent's node at timestep ``t``:

* the static objects of ``u``: the DOM graph node's ``objects`` (YOLO tags from ``tag``, or the
  REVERIE objects of ``import-mp3d``), and
* the portable objects at ``u`` at ``t`` (the episode's positions: the only thing the agent
  reads from ``observation.episode``, what the robot would see from where it stands). With
  ``evaluate --perception detector`` these are the detected ones only: the episode's masks are
  then what the capture's YOLO finds in ``u``'s composite views (static classes plus detected
  portable objects, as the paper's prompt lists them; :mod:`real2sim.evaluate.perception`).

Names are shown as people write them: lower case, ``-`` and ``_`` as spaces
(``water-bottle`` -> ``water bottle``). A node's list keeps at most
:data:`MAX_OBJECTS_PER_NODE` static names of at most :data:`MAX_NAME_CHARS` characters each, so
a hostile graph cannot blow up a prompt. The agent's own node is not a candidate: the paper
maps the answer "to an adjacent node".
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from real2sim.evaluate.agents import Observation
from real2sim.evaluate.task import DomView

MAX_NAME_CHARS = 60
MAX_OBJECTS_PER_NODE = 40

_SEPARATORS = re.compile(r"[\s_\-]+")


def display_name(name: Any) -> str:
    """``"Water-Bottle"`` -> ``"water bottle"``; cut to :data:`MAX_NAME_CHARS`."""
    return _SEPARATORS.sub(" ", str(name)).strip().lower()[:MAX_NAME_CHARS].strip()


def static_objects(dom: DomView) -> tuple[tuple[str, ...], ...]:
    """Per node index, its static object names (sorted, distinct, at most the cap)."""
    table: list[tuple[str, ...]] = []
    for node in dom.document["graph"]["nodes"]:
        given = node.get("objects") if isinstance(node, Mapping) else None
        names = given if isinstance(given, list) else []
        shown = sorted({display_name(n) for n in names if isinstance(n, str)} - {""})
        table.append(tuple(shown[:MAX_OBJECTS_PER_NODE]))
    return tuple(table)


def neighbour_objects(
    observation: Observation, static: Sequence[Sequence[str]]
) -> dict[str, tuple[str, ...]]:
    """For each move to an adjacent node (in the order of ``observation.moves``), what is seen
    there at ``t``: its static objects, then the portable objects found there (DOM order; with
    a detector, those it detects)."""
    episode = observation.episode
    dom = episode.dom
    masks = episode.masks[observation.t - 1]
    lists: dict[str, tuple[str, ...]] = {}
    for node in observation.moves:
        if node == observation.node:
            continue
        u = dom.index[node]
        portable = [display_name(name) for name in episode.names(masks[u])]
        seen = dict.fromkeys([*static[u], *portable])
        lists[node] = tuple(seen)
    return lists


def candidates(lists: Mapping[str, Sequence[str]]) -> list[str]:
    """``<OBJECT_LIST>``: every name seen towards any neighbour, distinct, sorted."""
    return sorted({name for names in lists.values() for name in names})
