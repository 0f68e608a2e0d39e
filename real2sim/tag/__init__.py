"""Attribute tagging: YOLO on every node's photos -> per-image detections, node objects, rooms.

The paper's lab experiment ("Real-World Lab Experiment") runs YOLO on the photos taken at each
node and makes the detected objects the node's attributes; :func:`run` does that for a scene
graph whose nodes list their images (as ``real2sim ingest`` writes them). The model is
``TagConfig.model``, else ``$REAL2SIM_MODEL``, else ultralytics' ``yolov8n.pt`` (downloaded by
ultralytics where there is network); see docs/tag.md.

- :mod:`real2sim.tag.stage`: :func:`run` and :class:`TagResult`
- :mod:`real2sim.tag.config`: :class:`TagConfig`, its checks, the result-changing parameters
- :mod:`real2sim.tag.model`: which model, found or downloaded; its format, sha256, class ids
- :mod:`real2sim.tag.images`: the views a graph lists; detections in original-photo pixels
- :mod:`real2sim.tag.cache`: the per-image detection cache (``real2sim/tag-cache``)
- :mod:`real2sim.tag.detector`: the model's worker threads fed by an image-reading thread
- :mod:`real2sim.tag.nodes`: node object stats, the room they point to (:func:`infer_room`)
- the drawings (:func:`draw_node_views`, previews) live in :mod:`real2sim.show.views`
"""

from __future__ import annotations

from real2sim.errors import ModelUnavailable
from real2sim.show.views import draw_detections, draw_node_views, preview_name, write_previews
from real2sim.tag.cache import CACHE_FORMAT, CACHE_VERSION
from real2sim.tag.config import TagConfig, result_params
from real2sim.tag.images import BOX_DECIMALS, CONFIDENCE_DECIMALS, NORMALISED_DECIMALS
from real2sim.tag.model import (
    DEFAULT_MODEL,
    MODEL_ENVIRONMENT_VARIABLE,
    NO_MODEL_WORDS,
    SHIPPED_MODEL,
    class_ids,
    model_format,
    model_sha256,
    network_available,
    resolve_model,
)
from real2sim.tag.nodes import MIN_ROOM_EVIDENCE, infer_room, node_object_stats
from real2sim.tag.stage import TagResult, TagStage, run

__all__ = [
    "BOX_DECIMALS",
    "CACHE_FORMAT",
    "CACHE_VERSION",
    "CONFIDENCE_DECIMALS",
    "DEFAULT_MODEL",
    "MIN_ROOM_EVIDENCE",
    "MODEL_ENVIRONMENT_VARIABLE",
    "NORMALISED_DECIMALS",
    "NO_MODEL_WORDS",
    "SHIPPED_MODEL",
    "ModelUnavailable",
    "TagConfig",
    "TagResult",
    "TagStage",
    "class_ids",
    "draw_detections",
    "draw_node_views",
    "infer_room",
    "model_format",
    "model_sha256",
    "network_available",
    "node_object_stats",
    "preview_name",
    "resolve_model",
    "result_params",
    "run",
    "write_previews",
]
