"""A node's attributes from its views' detections: object stats and the room they point to."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from real2sim.room_evidence import ROOM_EVIDENCE, evidence_class, room_scores
from real2sim.rooms import ROOMS
from real2sim.tag.images import CONFIDENCE_DECIMALS

MIN_ROOM_EVIDENCE = 0.5
"""The smallest score of steady (not weak) evidence for which a guess is applied as the node's
room (see :func:`infer_room`): e.g. a toilet in one view at 0.5 or in two at 0.25 each."""
WEAK_CONFIDENCE = 0.4
"""A class whose mean confidence over the views that show it is below this is weak evidence
(so is one seen in a single view below it): the detector was never sure of it."""
WEAK_SHARE = 0.25
"""The share of its support that weak evidence keeps: one toilet at 0.38 (0.095 for Bathroom)
then weighs less than one clear chair (0.36 for Office), and never decides a room alone."""


def node_object_stats(views: Iterable[Iterable[Mapping[str, Any]]]) -> dict[str, dict[str, Any]]:
    """What a node's views show: for each class, in how many views it appears (``views``),
    how many boxes it has in all (``detections``), its best confidence (``max_confidence``)
    and the mean over those views of its best confidence in each (``mean_confidence``).

    ``views`` holds one list of detections ({class, confidence}) per image of the node.
    """
    best_per_view: dict[str, list[float]] = {}
    boxes: dict[str, int] = {}
    for detections in views:
        best: dict[str, float] = {}
        for detection in detections:
            name = str(detection["class"])
            confidence = float(detection["confidence"])
            best[name] = max(best.get(name, 0.0), confidence)
            boxes[name] = boxes.get(name, 0) + 1
        for name, confidence in best.items():
            best_per_view.setdefault(name, []).append(confidence)
    return {
        name: {
            "views": len(values),
            "detections": boxes[name],
            "max_confidence": round(max(values), CONFIDENCE_DECIMALS),
            "mean_confidence": round(sum(values) / len(values), CONFIDENCE_DECIMALS),
        }
        for name, values in sorted(best_per_view.items())
    }


def _support(object_stats: Mapping[str, Mapping[str, Any]]) -> tuple[dict[str, float], set[str]]:
    """Each evidence class's support (``views * mean_confidence``, cut to :data:`WEAK_SHARE`
    for weak evidence) and the names of the weak ones; classes that give no evidence are left
    out."""
    support: dict[str, float] = {}
    weak: set[str] = set()
    for name, stats in object_stats.items():
        views = int(stats.get("views", 0))
        mean = float(stats.get("mean_confidence", 1.0))
        if views <= 0 or evidence_class(name) is None:
            continue
        support[name] = views * mean
        if mean < WEAK_CONFIDENCE:
            weak.add(name)
            support[name] *= WEAK_SHARE
    return support, weak


def _evidence(
    object_stats: Mapping[str, Mapping[str, Any]],
    support: Mapping[str, float],
    weak: set[str],
    room: str,
) -> list[dict[str, Any]]:
    """Every class behind the guess or against it: its views and confidence, whether it is weak,
    its weight for ``room`` and its part of ``room``'s score (0 for evidence of other rooms)."""
    entries: list[dict[str, Any]] = []
    for name, amount in support.items():
        evidence = evidence_class(name) or name
        weight = ROOM_EVIDENCE[evidence].get(room, 0.0)
        entry: dict[str, Any] = {"class": name}
        if evidence != name:
            entry["counts_as"] = evidence
        entry.update(
            views=int(object_stats[name]["views"]),
            mean_confidence=float(object_stats[name].get("mean_confidence", 1.0)),
            weak=name in weak,
            weight=weight,
            score=round(weight * amount, CONFIDENCE_DECIMALS),
        )
        entries.append(entry)
    entries.sort(key=lambda item: (-item["score"], item["class"]))
    return entries


def infer_room(object_stats: Mapping[str, Mapping[str, Any]]) -> dict[str, Any] | None:
    """The best guess at a node's room from its objects, or None when none of them is evidence.

    A class's *support* is ``views * mean_confidence`` (the sum, over the views that show it,
    of its best confidence there). A class whose mean confidence is below
    :data:`WEAK_CONFIDENCE` (e.g. one view at 0.38) is *weak* and keeps :data:`WEAK_SHARE` of
    its support. A room's *score* is the sum over classes of ``weight(class, room) * support``
    (``room_evidence.ROOM_EVIDENCE``, each name counted as its ``evidence_class``). The guess is
    the room with the highest score; equal scores go to the room first in ``rooms.ROOMS`` and
    are all listed in ``tied``. ``confidence``: see :func:`_confidence`.

    The guess is ``low_confidence`` (with a ``reason``) when rooms tie, or when its score from
    steady (not weak) classes is below :data:`MIN_ROOM_EVIDENCE`; it is then recorded but not
    applied unless asked for (``accept_low``). ``evidence``: see :func:`_evidence`.
    """
    support, weak = _support(object_stats)
    scores = room_scores(support)
    if not scores:
        return None
    ranked = sorted(scores.items(), key=lambda item: (-item[1], ROOMS.index(item[0])))
    room, best = ranked[0]
    tied = [name for name, score in ranked if _same(score, best)]
    steady = room_scores({name: s for name, s in support.items() if name not in weak})
    reason = _low_confidence_reason(room, tied, steady.get(room, 0.0))
    guess: dict[str, Any] = {
        "room": room,
        "confidence": round(_confidence(best, scores), CONFIDENCE_DECIMALS),
        "low_confidence": reason is not None,
        "score": round(best, CONFIDENCE_DECIMALS),
        "scores": {name: round(score, CONFIDENCE_DECIMALS) for name, score in ranked},
        "evidence": _evidence(object_stats, support, weak, room),
    }
    if len(tied) > 1:
        guess["tied"] = tied
    if reason is not None:
        guess["reason"] = reason
    return guess


def _low_confidence_reason(room: str, tied: list[str], steady: float) -> str | None:
    """Why the guess ``room`` is not sure enough to be applied, or None when it is."""
    if len(tied) > 1:
        return f"a tie: {', '.join(tied)} have the same evidence"
    if steady <= 0.0:
        return f"only weak evidence (mean confidence below {WEAK_CONFIDENCE})"
    if steady < MIN_ROOM_EVIDENCE:
        return (
            f"steady evidence for {room} is {round(steady, CONFIDENCE_DECIMALS)}, "
            f"below {MIN_ROOM_EVIDENCE}"
        )
    return None


def _confidence(best: float, scores: Mapping[str, float]) -> float:
    """The guess's share of all rooms' scores, scaled down in proportion when its score is
    below :data:`MIN_ROOM_EVIDENCE` (one weak microwave is all Kitchen, but not 1.0 sure)."""
    return best / sum(scores.values()) * min(1.0, best / MIN_ROOM_EVIDENCE)


def _same(score: float, best: float) -> bool:
    return math.isclose(score, best, rel_tol=1e-9, abs_tol=1e-12)


def _tag_node(
    node: dict[str, Any], views: list[list[dict[str, Any]]], accept_low: bool = False
) -> None:
    """Give ``node`` what its views show: ``objects``, ``object_stats`` and ``room_inferred``
    (the guess of :func:`infer_room`, when there is evidence). The guess becomes ``room``
    (``room_source: "inferred"``) only when the node has no given room (folder name, manifest,
    import, the user's choice) and the guess is not low confidence, or ``accept_low``."""
    stats = node_object_stats(views)
    node["objects"] = sorted(stats)
    node["object_stats"] = stats
    guess = infer_room(stats)
    given = node.get("room") if node.get("room_source") != "inferred" else None
    # The user's decision (real2sim rooms set) is final, a decision of "no room" included.
    decided = node.get("room_source") == "confirmed"
    if given is None and not decided:
        if guess is not None and (accept_low or not guess["low_confidence"]):
            node["room"] = guess["room"]
            node["room_source"] = "inferred"
        else:
            node["room"] = None
            if node.get("room_source") == "inferred":
                node["room_source"] = None
    # Kept beside a given room too, so that a disagreement can be seen.
    if guess is not None:
        node["room_inferred"] = guess
    else:
        node.pop("room_inferred", None)
