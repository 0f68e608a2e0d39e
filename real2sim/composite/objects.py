"""The portable objects and their supports: detector classes, real sizes, where each one stands."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from real2sim.rooms import object_id

OBJECT_CLASSES: dict[str, tuple[str, ...]] = {
    "mug": ("cup",),
    "water-bottle": ("bottle",),
    "phone": ("cell phone",),
    "laptop": ("laptop",),
    "notebook": ("book",),
    "toothbrush": ("toothbrush",),
    "bowl": ("bowl",),
}
"""The paper's portable objects that COCO (the classes YOLO knows) has a class for: object id
-> the classes a detection of it has. An object id that is itself a class name, spelled with
'-' ("cup", "cell-phone", "teddy-bear"), stands for that class."""

OBJECT_SIZES: dict[str, float] = {
    # The paper's 21 portable objects.
    "charger": 0.10, "water-bottle": 0.25, "smartwatch": 0.05, "laptop": 0.33,
    "notebook": 0.25, "toothbrush": 0.19, "mug": 0.11, "flash-drive": 0.05, "phone": 0.15,
    "headphones": 0.20, "hat": 0.30, "screwdriver": 0.20, "flashlight": 0.20,
    "salt-and-pepper-shakers": 0.10, "portable-speaker": 0.18, "bowl": 0.16,
    "first-aid-kit": 0.25, "playing-cards": 0.09, "dice": 0.016, "dumbbells": 0.30,
    "jumprope": 0.30,
    # COCO classes used as objects directly.
    "cup": 0.11, "bottle": 0.25, "cell-phone": 0.15, "book": 0.24, "remote": 0.18,
    "scissors": 0.18, "teddy-bear": 0.30, "vase": 0.25, "clock": 0.30, "mouse": 0.11,
    "keyboard": 0.45, "wine-glass": 0.20, "banana": 0.20, "apple": 0.08, "orange": 0.08,
    "sports-ball": 0.22, "backpack": 0.45, "handbag": 0.35, "potted-plant": 0.40,
}  # fmt: skip
"""An object's longest side as it is usually seen, in metres: what sets its size in a photo."""
DEFAULT_OBJECT_SIZE = 0.20
"""The size assumed (with a warning) for an object missing from :data:`OBJECT_SIZES`."""


@dataclass(frozen=True)
class SupportSurface:
    """A class of support and where, on its box, an object stands."""

    width: float
    """The support's typical width in metres (the scale an object's size is taken against)."""
    top: float
    """The highest point of the surface, as a fraction of the box height from its top."""
    bottom: float
    """The lowest point of the surface, as a fraction of the box height from its top."""
    inset: float = 0.05
    """How far in from the box's left and right sides the object stays, as a fraction of the
    box width: the whole object stands on the surface, never across its edge."""


SUPPORT_SURFACES: dict[str, SupportSurface] = {
    # COCO classes (YOLO calls most desks "dining table").
    "dining table": SupportSurface(1.4, 0.08, 0.45),
    "bed": SupportSurface(1.6, 0.20, 0.60, 0.10),
    "couch": SupportSurface(2.0, 0.40, 0.65, 0.12),
    "chair": SupportSurface(0.45, 0.45, 0.65, 0.20),
    "bench": SupportSurface(1.5, 0.15, 0.45),
    "sink": SupportSurface(0.55, 0.02, 0.30, 0.10),
    "toilet": SupportSurface(0.40, 0.05, 0.35, 0.20),
    # Classes of other detectors (open-vocabulary or custom models).
    "desk": SupportSurface(1.4, 0.08, 0.45),
    "table": SupportSurface(1.2, 0.08, 0.45),
    "counter": SupportSurface(2.0, 0.03, 0.35),
    "shelf": SupportSurface(0.9, 0.03, 0.30),
}
"""Support classes: real width, the band of the box where the surface is (a table's top, a
chair's seat, a sink's rim, a toilet's lid) and the inset from its sides."""

# A support class missing from SUPPORT_SURFACES (given with --supports) is taken for a table.
_UNKNOWN_SURFACE = SupportSurface(1.2, 0.08, 0.45)

_TABLES = ("dining table", "desk", "table")
DEFAULT_SUPPORTS: tuple[str, ...] = (*_TABLES, "counter", "shelf", "bench", "bed", "couch")
"""Where an object without its own entry in :data:`SUPPORT_PREFERENCES` goes, best first."""

SUPPORT_PREFERENCES: dict[str, tuple[str, ...]] = {
    "toothbrush": ("sink", "counter", "shelf"),
    "mug": (*_TABLES, "counter", "shelf", "bench"),
    "bowl": ("dining table", "table", "counter", "desk"),
    "salt-and-pepper-shakers": ("dining table", "table", "counter"),
    "water-bottle": (*_TABLES, "counter", "shelf", "bench"),
    "laptop": ("desk", "dining table", "table", "bed", "couch"),
    "notebook": ("desk", "dining table", "table", "shelf", "bed", "couch"),
    "phone": ("desk", "dining table", "table", "counter", "bed", "couch", "bench"),
    "headphones": ("desk", "dining table", "table", "bed", "couch"),
    "hat": ("bed", "couch", "chair", "bench", "dining table", "desk", "table", "shelf"),
    "charger": ("desk", "dining table", "table", "counter", "shelf", "bed"),
    "smartwatch": ("desk", "dining table", "table", "shelf", "bed"),
    "flash-drive": ("desk", "dining table", "table", "shelf"),
    "portable-speaker": ("shelf", "desk", "dining table", "table", "counter", "couch"),
    "playing-cards": ("dining table", "table", "desk", "couch"),
    "dice": ("dining table", "table", "desk", "couch"),
    "first-aid-kit": ("counter", "shelf", "desk", "table", "dining table"),
    "screwdriver": ("bench", "shelf", "counter", "table", "desk"),
    "flashlight": ("bench", "shelf", "counter", "table", "desk"),
    "dumbbells": ("bench",),
    "jumprope": ("bench",),
}
"""Object id -> the support classes it is put on, best first; the first class present in a
view is used. Objects not listed use :data:`DEFAULT_SUPPORTS`. Where the capture has poses, a
plane fitted to the view's points (a table top, the floor) comes after these."""


def object_classes(name: str) -> tuple[str, ...]:
    """The detector classes that are ``name`` (an object id): :data:`OBJECT_CLASSES`, else the
    id read as a class name ("cell-phone" -> "cell phone")."""
    name = object_id(name)
    if name in OBJECT_CLASSES:
        return OBJECT_CLASSES[name]
    return (name.replace("-", " "),)


def supports_for(name: str, override: Sequence[str] | None = None) -> tuple[str, ...]:
    """The support classes ``name`` is put on, best first (``override`` wins when given)."""
    if override is not None:
        return tuple(class_name(s) for s in override if str(s).strip())
    return SUPPORT_PREFERENCES.get(object_id(name), DEFAULT_SUPPORTS)


def class_name(name: str) -> str:
    """A detector class as the tables spell it: lower case, words joined by one space."""
    return re.sub(r"[\s_-]+", " ", str(name).strip().lower())


def surface_of(support: Mapping[str, Any]) -> SupportSurface:
    """The surface of a support detection's class (a table's for a class the table lacks)."""
    return SUPPORT_SURFACES.get(class_name(support["class"]), _UNKNOWN_SURFACE)
