"""What ``real2sim composite`` is asked to do: its frozen configuration, checked before any work."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

from real2sim.errors import InputError
from real2sim.pipeline import Progress as Progress  # the one definition, re-exported
from real2sim.rooms import object_id

Blend = Literal["alpha", "poisson"]
BLENDS: tuple[str, ...] = get_args(Blend)
Resolution = Literal["original", "working"]
RESOLUTIONS: tuple[str, ...] = get_args(Resolution)


@dataclass(frozen=True)
class CompositeConfig:
    """What ``real2sim composite`` was asked to do."""

    object: str
    """The portable object: an id of the paper's table ("mug", "toothbrush", "water-bottle")
    or a COCO class ("cup"), in any spelling ("Water Bottle", "water_bottle")."""
    cutout: Path | None = None
    """An RGBA PNG of the object, or a photo of it (segmented with GrabCut); None: the asset
    folder, then the capture's own detections of the object."""
    box: tuple[int, int, int, int] | None = None
    """x1, y1, x2, y2 of the object in the ``cutout`` photo (GrabCut starts from it); None: the
    whole frame."""
    min_source_conf: float = 0.5
    """Smallest confidence of a detection in the capture that may become the object's picture
    (when neither a cutout nor an asset is given): below it, the detector may be naming
    something else (an orange waste bin called a cup at 0.34)."""
    nodes: tuple[str, ...] | None = None
    """The nodes to paste into; None: the nodes the DOM (or the object's rooms) can put it at,
    or, for an object the room table does not know, every node."""
    per_node: int = 2
    """Composites made at each node."""
    seed: int = 0
    """Seeds every random choice: same inputs and seed, same files."""
    blend: Blend = "alpha"
    """"alpha": feathered alpha blending; "poisson": gradient-domain (cv2.seamlessClone)
    inside the object, feathered at its edge. Alpha is the default: YOLO finds the pasted
    object more often with it (docs/composite.md, measured)."""
    shadow: bool = True
    """Darken the surface under the object with a soft contact shadow."""
    supports: tuple[str, ...] | None = None
    """Detected support classes to put the object on, best first; None: the object's entry in
    SUPPORT_PREFERENCES (or DEFAULT_SUPPORTS). An empty tuple: none (only fitted planes)."""
    anywhere: bool = False
    """Where a view shows no support (no detected support, no fitted plane), put the object on
    the lower part of the image instead of skipping the view."""
    size: float | None = None
    """The object's longest side in metres; None: from OBJECT_SIZES."""
    distance: float = 1.0
    """Metres from the camera to the object when its size comes from a focal length."""
    colour_match: float = 0.5
    """How far (0 to 1) the object's brightness and colour move toward the target region's."""
    rotation: float = 8.0
    """Largest random rotation, in degrees either way."""
    resolution: Resolution = "original"
    """"original": paste into the original photos (``photos_dir``), composites at their size;
    "working": into the working copies."""


def config_params(config: CompositeConfig) -> dict[str, Any]:
    """The configuration as the documents' ``params`` (JSON values, the object as its id)."""
    params = dataclasses.asdict(config)
    params["object"] = object_id(config.object)
    params["cutout"] = None if config.cutout is None else str(config.cutout)
    for name in ("box", "nodes", "supports"):
        if params[name] is not None:
            params[name] = list(params[name])
    params["distance"] = float(config.distance)
    params["colour_match"] = float(config.colour_match)
    params["min_source_conf"] = float(config.min_source_conf)
    params["rotation"] = float(config.rotation)
    return params


def config_from_params(params: Mapping[str, Any]) -> CompositeConfig:
    """The configuration a composites document's ``params`` record (the inverse of
    :func:`config_params`); fields it does not name keep their defaults."""
    known = {f.name for f in dataclasses.fields(CompositeConfig)}
    values = {key: value for key, value in params.items() if key in known}
    for name in ("box", "nodes", "supports"):
        if values.get(name) is not None:
            values[name] = tuple(values[name])
    if values.get("cutout") is not None:
        values["cutout"] = Path(values["cutout"])
    return CompositeConfig(**values)


def check_config(config: CompositeConfig, photos_dir: Path | None) -> str:
    """Refuse bad values before any work; returns the object id."""
    name = object_id(str(config.object or ""))
    if not name:
        raise InputError(
            "--object is empty; name a portable object (e.g. --object mug, --object toothbrush)."
        )
    _check_choices(config, photos_dir)
    _check_box(config)
    _check_numbers(config)
    for label, values in (("--nodes", config.nodes), ("--supports", config.supports)):
        if isinstance(values, str):
            raise InputError(f"{label} must be a tuple of names, not one string.")
    if config.nodes is not None and not [n for n in config.nodes if str(n).strip()]:
        raise InputError(
            "--nodes is empty; name nodes (e.g. --nodes kitchen,desk_1) or leave it out."
        )
    return name


def _cut(value: Any) -> str:
    """A user's value for a message, at most 200 characters."""
    text = repr(value)
    return text if len(text) <= 200 else text[:200] + "..."


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_choices(config: CompositeConfig, photos_dir: Path | None) -> None:
    """The counts, the seed and the named choices (blend, resolution)."""
    if not _is_int(config.per_node) or config.per_node < 1:
        raise InputError(f"--per-node must be a positive number, got {_cut(config.per_node)}.")
    if not _is_int(config.seed):
        raise InputError(f"--seed must be an integer, got {_cut(config.seed)}.")
    if config.blend not in BLENDS:
        raise InputError(f"--blend must be one of {', '.join(BLENDS)}, got {_cut(config.blend)}.")
    if config.resolution not in RESOLUTIONS:
        raise InputError(
            f"resolution must be one of {', '.join(RESOLUTIONS)}, got {_cut(config.resolution)}."
        )
    if config.resolution == "original" and photos_dir is None:
        raise InputError(
            "compositing into the original photos needs the photo folder (photos_dir); pass it, "
            "or resolution='working' to paste into the working copies."
        )


def _check_box(config: CompositeConfig) -> None:
    """--box needs --cutout, and must be a rectangle of whole pixels."""
    if config.box is None:
        return
    if config.cutout is None:
        raise InputError(
            "--box says where the object is in the --cutout photo; give --cutout PATH too, "
            "or leave --box out."
        )
    box = tuple(config.box)
    if len(box) != 4 or not all(_is_int(v) for v in box) or box[0] >= box[2] or (box[1] >= box[3]):
        raise InputError(
            f"--box must be four integers x1,y1,x2,y2 with x1 < x2 and y1 < y2 (pixels of "
            f"the cutout photo), got {_cut(config.box)}."
        )


def _check_numbers(config: CompositeConfig) -> None:
    """The bounded numbers (colour_match, rotation) and the lengths in metres."""
    for label, value, low, high in (
        ("--min-source-conf", config.min_source_conf, 0.0, 1.0),
        ("colour_match", config.colour_match, 0.0, 1.0),
        ("rotation", config.rotation, 0.0, 45.0),
    ):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not (low <= float(value) <= high)
        ):
            raise InputError(
                f"{label} must be a number from {low:g} to {high:g}, got {_cut(value)}."
            )
    metres: tuple[tuple[str, float | None], ...] = (
        ("size", config.size),
        ("distance", config.distance),
    )
    for label, amount in metres:
        if amount is None and label == "size":
            continue
        if (
            isinstance(amount, bool)
            or not isinstance(amount, (int, float))
            or not (math.isfinite(float(amount)) and float(amount) > 0)
        ):
            raise InputError(f"{label} must be a positive number of metres, got {_cut(amount)}.")
