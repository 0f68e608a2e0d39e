"""A node's attributes from its views' detections: object stats and the room they point to."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from real2sim.rooms import COCO_ROOM_EVIDENCE, ROOMS, room_scores
from real2sim.tag.images import CONFIDENCE_DECIMALS

MIN_ROOM_EVIDENCE = 0.5
"""The smallest winning room score for which a room is inferred (see :func:`infer_room`)."""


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


def infer_room(object_stats: Mapping[str, Mapping[str, Any]]) -> dict[str, Any] | None:
    """The room a node's objects point to, or None when they do not point to one clearly.

    Each class's *support* is ``views * mean_confidence`` (the sum, over the node's views that
    show it, of its best confidence there). A room's *score* is the sum over classes of
    ``weight(class, room) * support`` with the weights of ``rooms.COCO_ROOM_EVIDENCE``. The
    room with the highest score wins if that score is at least :data:`MIN_ROOM_EVIDENCE` and no
    other room has the same score; its ``confidence`` is its share of all rooms' scores (1.0
    when no other room has any evidence). ``evidence`` lists the classes behind the winner.
    """
    support: dict[str, float] = {}
    views: dict[str, int] = {}
    for name, stats in object_stats.items():
        count = int(stats.get("views", 0))
        mean = float(stats.get("mean_confidence", 1.0))
        if count > 0:
            support[name] = count * mean
            views[name] = count
    scores = room_scores(support)
    if not scores:
        return None
    ranked = sorted(scores.items(), key=lambda item: (-item[1], ROOMS.index(item[0])))
    room, best = ranked[0]
    if best < MIN_ROOM_EVIDENCE:
        return None
    if len(ranked) > 1 and math.isclose(ranked[1][1], best, rel_tol=1e-9, abs_tol=1e-12):
        return None  # a tie: the objects do not decide
    evidence: list[dict[str, Any]] = []
    for name, amount in support.items():
        weight = COCO_ROOM_EVIDENCE.get(name.strip().lower(), {}).get(room)
        if weight:
            evidence.append(
                {
                    "class": name,
                    "views": views[name],
                    "weight": weight,
                    "score": round(weight * amount, CONFIDENCE_DECIMALS),
                }
            )
    evidence.sort(key=lambda item: (-item["score"], item["class"]))
    return {
        "room": room,
        "confidence": round(best / sum(scores.values()), CONFIDENCE_DECIMALS),
        "score": round(best, CONFIDENCE_DECIMALS),
        "scores": {name: round(score, CONFIDENCE_DECIMALS) for name, score in ranked},
        "evidence": evidence,
    }


def _tag_node(node: dict[str, Any], views: list[list[dict[str, Any]]]) -> None:
    stats = node_object_stats(views)
    node["objects"] = sorted(stats)
    node["object_stats"] = stats
    inferred = infer_room(stats)
    given = node.get("room") if node.get("room_source") != "inferred" else None
    if given is not None:
        # A room from the node's name or a manifest is the truth; the inference is kept beside
        # it so a disagreement can be seen.
        if inferred is not None:
            node["room_inferred"] = inferred
        else:
            node.pop("room_inferred", None)
        return
    if inferred is not None:
        node["room"] = inferred["room"]
        node["room_source"] = "inferred"
        node["room_inferred"] = inferred
    else:
        node["room"] = None
        node.pop("room_inferred", None)
        if node.get("room_source") == "inferred":
            node["room_source"] = None
