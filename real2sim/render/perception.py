"""Perception on the composites: whether the detector that tagged the capture finds each object
in each (node, object, view) composite of a DOM, cached beside the layers."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.composite.boxes import box_iou
from real2sim.composite.layers import apply_layer
from real2sim.composite.objects import class_name, object_classes
from real2sim.composite.views import load_view
from real2sim.errors import InputError
from real2sim.imaging import write_text
from real2sim.render.layers import LayerCache
from real2sim.render.sources import Sources, object_places, read_sources
from real2sim.workspace import Workspace

MATCH_IOU = 0.5
"""A detection finds the pasted object when its box overlaps the object's by this IoU."""
PERCEPTION_DIRNAME = "renders/perception"


@dataclass(frozen=True)
class Seen:
    """What the detector saw in one (node, object, view) composite: ``detected`` when a
    detection of one of the object's classes overlaps its box at IoU >= MATCH_IOU, the best
    such ``iou`` and its ``confidence`` (0 and 0 without one), and every class detected there
    (``classes``: what an agent reading the node is told)."""

    detected: bool
    iou: float
    confidence: float
    classes: tuple[str, ...]


def redetections(
    dom_path: Path, workspace: Workspace, model: str | None = None,
    objects: tuple[str, ...] | None = None,
) -> dict[tuple[str, str, str], Seen]:  # fmt: skip
    """For every (node, object, view) of the DOM (each real view of each node, each object
    the DOM ever puts there), what the detector sees in the composite of that object alone
    over that view: the same per-(node, object, view) composites ``real2sim render`` draws.

    ``model`` (a path or name; default as ``real2sim tag``) must be the model the capture was
    tagged with (its sha256 is checked), and runs with the tag run's imgsz, conf and iou.
    Results are cached in ``renders/perception/``, keyed by the layer and the model: a second
    call runs no model. Raises InputError for another model than the tagging one."""
    sources = read_sources(workspace, dom_path, objects)
    cache = LayerCache(sources, object_places(sources.dom, list(sources.objects)))
    model_info = sources.detections.get("model") or {}
    detector: Any = None
    found: dict[tuple[str, str, str], Seen] = {}
    for node, views in sources.views.items():
        for view in views:
            for name, cached in cache.layers(view).items():
                if cached is None:
                    continue
                target = _cache_file(workspace, view.node, cached.record, model_info)
                seen = _read_seen(target)
                if seen is None:
                    detector = detector or _detector(sources, model)
                    seen = _detect(sources, detector, view, name, cached)
                    write_text(target, json.dumps(seen.__dict__, sort_keys=True) + "\n")
                found[(node, name, view.path)] = seen
    return found


def _cache_file(
    workspace: Workspace, node: str, record: dict[str, Any], model: dict[str, Any]
) -> Path:
    key = documents.sha256_json({"layer": record, "model": model.get("sha256")})[:20]
    return workspace.root / PERCEPTION_DIRNAME / f"{key}.json"


def _read_seen(path: Path) -> Seen | None:
    if not path.is_file():
        return None
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
        return Seen(
            bool(stored["detected"]),
            float(stored["iou"]),
            float(stored["confidence"]),
            tuple(str(c) for c in stored["classes"]),
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None  # a damaged entry is made again


def _detector(sources: Sources, model: str | None) -> Any:
    """The tagging model, with the tag run's settings; InputError for another model."""
    from real2sim.tag.config import TagConfig
    from real2sim.tag.detector import _Detector
    from real2sim.tag.model import model_sha256, resolve_model

    params = sources.detections.get("params") or {}
    path = resolve_model(model)
    expected = (sources.detections.get("model") or {}).get("sha256")
    if expected and model_sha256(path) != expected:
        raise InputError(
            f"model {path}: not the model the capture was tagged with "
            f"({(sources.detections.get('model') or {}).get('name')}); perception must use "
            "the same detector. Give that one (--model or $REAL2SIM_MODEL)."
        )
    config = TagConfig(
        model=path,
        imgsz=int(params.get("imgsz", 640)),
        conf=float(params.get("conf", 0.25)),
        iou=float(params.get("iou", 0.7)),
    )
    return _Detector(path, config)


def _detect(sources: Sources, detector: Any, view: Any, name: str, cached: Any) -> Seen:
    """Run the detector on the view with the one layer pasted; match the object's classes."""
    canvas = load_view(
        view, sources.canvas_config, sources.images_dir, sources.photos_dir, sources.warnings
    )
    assert canvas is not None  # the layer was made over it
    image = canvas.copy()
    apply_layer(image, cached.layer, sources.objects[name].setting.config.blend)
    detections = detector.detect([image])[0]["detections"]
    wanted = {class_name(c) for c in object_classes(name)}
    best_iou, best_confidence = 0.0, 0.0
    for detection in detections:
        if class_name(detection["class"]) not in wanted:
            continue
        overlap = box_iou(detection["box"], cached.record["box"])
        if overlap > best_iou:
            best_iou, best_confidence = overlap, float(detection["confidence"])
    classes = tuple(sorted({str(d["class"]) for d in detections}))
    return Seen(best_iou >= MATCH_IOU, round(best_iou, 4), round(best_confidence, 4), classes)
