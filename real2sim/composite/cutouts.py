"""Pictures of the object to paste, from the first source that has one: --cutout, the asset
folder, or the capture's own detections of the object's classes."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from real2sim import documents
from real2sim.composite.boxes import intersection, round_box
from real2sim.composite.config import CompositeConfig
from real2sim.composite.look import Look, view_look
from real2sim.composite.objects import OBJECT_CLASSES, class_name
from real2sim.composite.segment import cutout_from_alpha, has_alpha, segment
from real2sim.composite.views import View, load_view
from real2sim.errors import InputError
from real2sim.imaging import read_upright

if TYPE_CHECKING:
    import numpy as np

# Cutouts from the capture: how many detections to take, and what makes one usable.
CAPTURE_CUTOUTS = 3
_MIN_SOURCE_SIDE = 16
_MAX_SOURCE_COVERED = 0.2
_BORDER_FRACTION = 0.01


@dataclass
class Cutout:
    """One picture of the object: BGRA pixels cropped to the object, and where it came from."""

    id: str
    kind: Literal["cutout", "asset", "capture"]
    """Which of the three sources: --cutout, the asset folder, or the capture's detections."""
    pixels: np.ndarray
    """BGRA uint8, the object's alpha in the fourth channel, cropped to the alpha's box."""
    source: dict[str, Any]
    """For the record: the file (path, sha256), the box GrabCut started from, the view."""
    context: tuple[float, float, float, float] | None = None
    """LAB mean (L, a, b) and L standard deviation of the photo around the object, when it was
    cut from a photo: the lighting it was seen in."""
    width_fraction: float | None = None
    """The object's longest side as a fraction of its photo's width, for a cutout from the
    capture (what it looks like at this capture's distances)."""
    view: tuple[str, str] | None = None
    """(node, photo path) of the capture view it was cut from."""
    look: Look | None = None
    """The blur and noise of the photo it was cut from (a capture cutout)."""


def find_cutouts(
    config: CompositeConfig,
    name: str,
    classes: Sequence[str],
    all_views: Mapping[str, list[View]],
    images_dir: Path,
    photos_dir: Path | None,
    assets_dir: Path | None,
    warnings: list[str],
) -> list[Cutout]:
    """The pictures of the object, from the first of the three sources that has any."""
    if config.cutout is not None:
        made = _file_cutout(
            Path(config.cutout), "cutout", config.box, config.seed, str(config.cutout), warnings
        )
        return [made] if made is not None else []
    cutouts = []
    for path in asset_files(assets_dir, name):
        made = _file_cutout(path, "asset", None, config.seed, f"{name}/{path.name}", warnings)
        if made is not None:
            cutouts.append(made)
    if cutouts:
        return cutouts
    return _capture_cutouts(classes, all_views, config, images_dir, photos_dir, warnings)


def missing_cutout(
    name: str, classes: Sequence[str], assets_dir: Path | None, low: tuple[float, float] | None,
    cut_off: float | None = None,
) -> InputError:  # fmt: skip
    """The error for an object no source has a picture of: the three ways to give one.
    ``low`` is (the best confidence refused, the threshold) when the capture's detections
    were refused for their confidence; ``cut_off`` the best confidence of those refused for
    touching the frame's edge."""
    folder = (Path(assets_dir) / name) if assets_dir is not None else Path("objects") / name
    # Whether the detector knows the class is not known here (the tags do not list the
    # model's classes): name the classes looked for and let the user judge.
    known = name in OBJECT_CLASSES
    looked_for = "/".join(OBJECT_CLASSES.get(name) or classes)
    if cut_off is not None:
        capture = (
            f"(3) photograph it in place: the capture's confident detections of {looked_for} "
            f"(best {cut_off:.2f}) all touch the frame's edge, so they hold a cut-off object "
            "(or something else); add photos that show the whole of it and run 'real2sim tag' "
            "again"
        )
    elif low is not None:
        capture = (
            f"(3) photograph it in place: the capture's best detection of {looked_for} has "
            f"confidence {low[0]:.2f}, under --min-source-conf {low[1]:g}, so it may be "
            "something else; add photos that show it clearly and run 'real2sim tag' again, "
            "or lower --min-source-conf if it is the object"
        )
    else:
        capture = (
            f"(3) photograph it in place: the capture has no usable detection of {looked_for} "
            "(confident, not hidden, not cut by the frame), so add photos that show it clearly "
            "and run 'real2sim tag' again"
        )
    if not known:
        capture += f" (only if {looked_for!r} is a class of your detector, e.g. COCO's cup)"
    return InputError(
        f"no picture of the object {name!r}. Give one of: (1) --cutout PATH, an RGBA PNG of it "
        f"or a photo of it (with --box x1,y1,x2,y2 around it); (2) PNG files in {folder}/; "
        f"{capture}."
    )


def asset_files(assets_dir: Path | None, name: str) -> list[Path]:
    """The object's asset pictures: ``<assets_dir>/<name>/*.png`` (and .jpg), sorted."""
    if assets_dir is None:
        return []
    folder = Path(assets_dir) / name
    if not folder.is_dir():
        return []
    return sorted(
        path
        for path in folder.iterdir()
        if path.is_file()
        and not path.name.startswith(".")
        and path.suffix.lower() in (".png", ".jpg", ".jpeg")
    )


# --------------------------------------------------------------------------- from files


def _file_cutout(
    path: Path, kind: Literal["cutout", "asset"], box: Sequence[int] | None, seed: int,
    label: str, warnings: list[str],
) -> Cutout | None:  # fmt: skip
    """A cutout from an RGBA PNG (its alpha) or a photo (GrabCut from ``box`` or the frame)."""
    what = "--cutout" if kind == "cutout" else "object asset"
    pixels = read_upright(path, what)
    source: dict[str, Any] = {"path": label, "sha256": documents.sha256_file(path)}
    height, width = pixels.shape[:2]
    if box is None and has_alpha(pixels):
        cropped = cutout_from_alpha(pixels)
        if cropped is None:
            raise InputError(
                f"{what} {path}: fully transparent; its alpha channel must show the object."
            )
        source["segmentation"] = "alpha"
        return Cutout(id=label, kind=kind, pixels=cropped, source=source)
    if box is not None:
        x1, y1, x2, y2 = (int(v) for v in box)
        if x1 < 0 or y1 < 0 or x2 > width or y2 > height:
            raise InputError(
                f"--box {x1},{y1},{x2},{y2} is outside the --cutout photo {path} "
                f"({width}x{height} pixels); give a box inside it."
            )
        rect = (x1, y1, x2 - x1, y2 - y1)
        source["box"] = [x1, y1, x2, y2]
    else:
        margin_x, margin_y = max(1, round(width * 0.03)), max(1, round(height * 0.03))
        rect = (margin_x, margin_y, width - 2 * margin_x, height - 2 * margin_y)
    segmented = segment(pixels[:, :, :3], rect, seed, tight=box is not None)
    if segmented is None:
        message = (
            f"{what} {path}: GrabCut found no object "
            f"{'in --box' if box is not None else 'in the frame'}. Photograph the object "
            "against a plain background, give --box around it, or use an RGBA PNG whose "
            "alpha shows it."
        )
        if kind == "cutout":
            raise InputError(message)
        warnings.append(message + " The file was skipped.")
        return None
    cropped, context, _ = segmented
    source["segmentation"] = "grabcut"
    return Cutout(id=label, kind=kind, pixels=cropped, source=source, context=context)


# --------------------------------------------------------------------------- from the capture


@dataclass(frozen=True)
class _Candidate:
    """A detection of the object in the capture that could become a cutout."""

    confidence: float
    whole: bool
    """Clear of the frame's edge (a box cut by the edge holds a cut-off object)."""
    view: View
    detection: Mapping[str, Any]


def _capture_cutouts(
    classes: Sequence[str],
    all_views: Mapping[str, list[View]],
    config: CompositeConfig,
    images_dir: Path,
    photos_dir: Path | None,
    warnings: list[str],
) -> list[Cutout]:
    """Up to CAPTURE_CUTOUTS cutouts of the object from the capture's own detections of its
    classes (see :func:`_source_candidates`); never of a box cut by the frame's edge."""
    wanted = {class_name(c) for c in classes}
    candidates = _source_candidates(wanted, all_views, config.min_source_conf)
    cutouts: list[Cutout] = []
    refused = 0
    # A box cut by the frame's edge holds a cut-off object (the office's "cup" is the bottom
    # of an orange waste bin): never a picture of the whole object.
    for candidate in (c for c in candidates if c.whole):
        if len(cutouts) >= CAPTURE_CUTOUTS:
            break
        pixels = load_view(candidate.view, config, images_dir, photos_dir, warnings)
        if pixels is None:
            continue
        made = _cut_detection(candidate, pixels)
        if made is None:
            refused += 1
        else:
            cutouts.append(made)
    if refused:
        warnings.append(
            f"{refused} detection(s) of {'/'.join(sorted(wanted))} were not used as cutouts: "
            "GrabCut could not separate the object from what is around it."
        )
    return cutouts


def best_cut_off(
    classes: Sequence[str], all_views: Mapping[str, list[View]], threshold: float
) -> float | None:
    """The best confidence among the capture's usable detections of ``classes`` that touch
    the frame's edge (None when there is none): what the error says when those were all."""
    found = _source_candidates({class_name(c) for c in classes}, all_views, threshold)
    return max((c.confidence for c in found if not c.whole), default=None)


def best_refused_confidence(
    classes: Sequence[str], all_views: Mapping[str, list[View]], threshold: float
) -> float | None:
    """The best confidence among the capture's detections of ``classes`` under ``threshold``
    (None when there is none): what the error says when no detection was confident enough."""
    wanted = {class_name(c) for c in classes}
    low = [
        float(d["confidence"])
        for node_views in all_views.values()
        for view in node_views
        for d in view.detections
        if class_name(d["class"]) in wanted and float(d["confidence"]) < threshold
    ]
    return max(low, default=None)


def _source_candidates(
    wanted: set[str], all_views: Mapping[str, list[View]], threshold: float
) -> list[_Candidate]:
    """The detections of the wanted classes that are confident (at least ``threshold``), big
    enough and not hidden by a neighbour, best first: whole objects, then by confidence."""
    found: list[_Candidate] = []
    for node_views in all_views.values():
        for view in node_views:
            for detection in view.detections:
                if class_name(detection["class"]) not in wanted:
                    continue
                candidate = _candidate(view, detection, threshold)
                if candidate is not None:
                    found.append(candidate)
    found.sort(
        key=lambda c: (not c.whole, -c.confidence, c.view.node, c.view.path, c.detection["box"])
    )
    return found


def _candidate(view: View, detection: Mapping[str, Any], threshold: float) -> _Candidate | None:
    """``detection`` as a candidate, or None when it is unsure, small or partly hidden."""
    confidence = float(detection["confidence"])
    x1, y1, x2, y2 = (float(v) for v in detection["box"])
    smallest = _MIN_SOURCE_SIDE * max(1.0, view.width / 640)
    if confidence < threshold or min(x2 - x1, y2 - y1) < smallest:
        return None
    area = (x2 - x1) * (y2 - y1)
    # Boxes of a similar size that overlap it hide part of it (the next bottle in a row); a
    # big box behind it (the table it stands on) does not.
    covered = sum(
        intersection(detection["box"], other["box"])
        for other in view.detections
        if other is not detection
        and (other["box"][2] - other["box"][0]) * (other["box"][3] - other["box"][1]) <= 3 * area
    )
    if covered / area > _MAX_SOURCE_COVERED:
        return None
    margin_x = max(2.0, _BORDER_FRACTION * view.width)
    margin_y = max(2.0, _BORDER_FRACTION * view.height)
    whole = (
        x1 > margin_x
        and y1 > margin_y
        and x2 < view.width - margin_x
        and y2 < view.height - margin_y
    )
    return _Candidate(confidence, whole, view, detection)


def _cut_detection(candidate: _Candidate, pixels: np.ndarray) -> Cutout | None:
    """GrabCut the candidate's box (with a 30% margin of context) out of its view."""
    view, detection = candidate.view, candidate.detection
    height, width = pixels.shape[:2]
    scale_x, scale_y = width / view.width, height / view.height
    x1, y1, x2, y2 = detection["box"]
    bx1, by1 = math.floor(x1 * scale_x), math.floor(y1 * scale_y)
    bx2, by2 = math.ceil(x2 * scale_x), math.ceil(y2 * scale_y)
    margin = round(0.3 * max(bx2 - bx1, by2 - by1)) + 2
    cx1, cy1 = max(0, bx1 - margin), max(0, by1 - margin)
    cx2, cy2 = min(width, bx2 + margin), min(height, by2 + margin)
    crop = pixels[cy1:cy2, cx1:cx2]
    # GrabCut takes everything outside the rectangle as background: give the box 2 px.
    rx1, ry1 = max(1, bx1 - cx1 - 2), max(1, by1 - cy1 - 2)
    rx2 = min(crop.shape[1] - 1, bx2 - cx1 + 2)
    ry2 = min(crop.shape[0] - 1, by2 - cy1 + 2)
    seed = int.from_bytes(hashlib.sha256(f"{view.sha256}{x1}{y1}".encode()).digest()[:4])
    segmented = segment(crop, (rx1, ry1, rx2 - rx1, ry2 - ry1), seed, tight=True)
    if segmented is None:
        return None
    bgra, context, share = segmented
    return Cutout(
        id=f"{view.path}#{'/'.join(str(round(v)) for v in detection['box'])}",
        kind="capture",
        pixels=bgra,
        source={
            "path": view.path,
            "sha256": view.sha256,
            "node": view.node,
            "class": detection["class"],
            "confidence": candidate.confidence,
            "box": round_box(detection["box"]),
            "segmentation": "grabcut",
            "foreground_share": round(share, 4),
            "read_from": view.read_from,
        },
        context=context,
        width_fraction=max(bgra.shape[:2]) / width,
        view=(view.node, view.path),
        look=view.look if view.look is not None else view_look(pixels),
    )
