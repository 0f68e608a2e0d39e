"""Making the composites: one object pasted into one view, and the seeded loop that makes
``per_node`` of them at each node and writes their images and records."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.composite.appearance import blend, contact_shadow, feather, lab_stats, match_colour
from real2sim.composite.boxes import NORMALISED_DECIMALS, round_box
from real2sim.composite.config import CompositeConfig, Progress
from real2sim.composite.cutouts import Cutout
from real2sim.composite.dataset import Dataset, coco_annotation
from real2sim.composite.objects import supports_for
from real2sim.composite.placement import (
    MIN_OBJECT_PIXELS,
    Placement,
    choose_support,
    object_size,
    place,
    transform,
)
from real2sim.composite.views import View, load_view
from real2sim.imaging import slug, write_image

if TYPE_CHECKING:
    import numpy as np


@dataclass
class Made:
    """One composite: its pixels, the object's box and mask in them, how it was placed."""

    image: np.ndarray
    box: list[int]
    mask: np.ndarray
    """The object's final alpha (0/255, > half opaque), in the composite's pixels."""
    placement: Placement
    angle: float
    flip: bool


def seeded_rng(*parts: Any) -> np.random.Generator:
    """A generator seeded by a hash of ``parts``: each composite's choices depend only on the
    seed, the object, its node and its number, not on what else the run makes."""
    import numpy as np

    digest = hashlib.sha256(json.dumps(parts, sort_keys=True).encode("utf-8")).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def make_composites(
    config: CompositeConfig,
    name: str,
    views: Mapping[str, list[View]],
    cutouts: Sequence[Cutout],
    images_dir: Path,
    photos_dir: Path | None,
    poses: Mapping[str, Any] | None,
    output_dir: Path,
    progress: Progress | None,
    warnings: list[str],
) -> Dataset:
    """``per_node`` composites at each node, written to ``output_dir/images`` as they are made.

    Composite ``k`` of a node uses the node's views in a seeded order starting at the ``k``-th,
    moving to the next view when the object finds no free place in one. Views an object was
    cut from are not pasted into (it is there already) unless the node has no other.
    """
    preferences = supports_for(name, config.supports)
    source_views = {cutout.view for cutout in cutouts if cutout.view is not None}
    node_ids = [node_id for node_id, node_views in views.items() if node_views]
    total, done = len(node_ids) * config.per_node, 0
    output = Dataset()
    stems: set[str] = set()
    if progress is not None:
        progress(0, total)
    for node_id in node_ids:
        candidates = [v for v in views[node_id] if (v.node, v.path) not in source_views]
        candidates = candidates or views[node_id]
        shuffle = seeded_rng(config.seed, name, node_id, "views").permutation(len(candidates))
        order = [candidates[int(i)] for i in shuffle]
        for number in range(config.per_node):
            rng = seeded_rng(config.seed, name, node_id, number)
            cutout = cutouts[int(rng.integers(0, len(cutouts)))]
            made: Made | None = None
            for offset in range(len(order)):
                view = order[(number + offset) % len(order)]
                canvas = load_view(view, config, images_dir, photos_dir, warnings)
                if canvas is not None:
                    made = compose_one(canvas, cutout, view, config, name, preferences, poses, rng)
                if made is not None:
                    break
            done += 1
            if made is None:
                warnings.append(
                    f"node {node_id!r}: composite {number + 1} of {config.per_node} was not made: "
                    f"no view has a free place for the {name} (every spot is covered by a "
                    "detection)."
                )
            else:
                stem = _unique_stem(node_id, number, stems)
                _write_composite(output, output_dir, stem, made, view, cutout, config, name)
            if progress is not None:
                progress(done, total)
        for item in views[node_id]:
            item.pixels = None  # this node's pictures are not needed again
    return output


def _unique_stem(node_id: str, number: int, stems: set[str]) -> str:
    """The file stem of a node's composite ``number``, unique among ``stems`` (added to it)."""
    stem = f"{slug(node_id)}-{number:03d}"
    if stem in stems:  # two node ids with the same slug
        stem += "-" + hashlib.sha256(node_id.encode("utf-8")).hexdigest()[:8]
    stems.add(stem)
    return stem


def _write_composite(
    output: Dataset, output_dir: Path, stem: str, made: Made, view: View, cutout: Cutout,
    config: CompositeConfig, name: str,
) -> None:  # fmt: skip
    """Writes the composite's image and adds its file, record and COCO annotation to ``output``."""
    # A composite of a JPEG photo is a JPEG (as cameras write), else a PNG.
    suffix = Path(view.read_file).suffix.lower()
    extension = ".jpg" if suffix in (".jpg", ".jpeg") else ".png"
    image_path = output_dir / "images" / f"{stem}{extension}"
    output.files.append(write_image(image_path, made.image))
    record = record_of(stem, made, image_path, view, cutout, config, name)
    output.records.append(record)
    output.annotations.append(coco_annotation(record, made.mask, len(output.annotations) + 1))


def compose_one(
    canvas: np.ndarray,
    cutout: Cutout,
    view: View,
    config: CompositeConfig,
    name: str,
    preferences: Sequence[str],
    poses: Mapping[str, Any] | None,
    rng: np.random.Generator,
) -> Made | None:
    """One composite of ``cutout`` into a copy of ``canvas``, or None if it does not fit."""
    import numpy as np

    height, width = canvas.shape[:2]
    support = choose_support(view, preferences)
    angle = float(rng.uniform(-config.rotation, config.rotation))
    flip = bool(rng.integers(0, 2))
    fitted = _fit(cutout, view, support, config, name, (height, width), poses, angle, flip, rng)
    if fitted is None:
        return None
    placement, transformed = fitted
    result = canvas.copy()
    soft = _paste(result, canvas, cutout, transformed, placement.box, config)
    x1, y1, x2, y2 = placement.box
    final = np.zeros((height, width), np.uint8)
    final[y1:y2, x1:x2] = np.where(soft >= 0.5, 255, 0).astype(np.uint8)
    ys, xs = np.nonzero(final[y1:y2, x1:x2])
    if len(xs) == 0:
        return None
    tight = [x1 + int(xs.min()), y1 + int(ys.min()), x1 + int(xs.max()) + 1, y1 + int(ys.max()) + 1]
    return Made(image=result, box=tight, mask=final, placement=placement, angle=angle, flip=flip)


def _fit(
    cutout: Cutout, view: View, support: dict[str, Any] | None, config: CompositeConfig,
    name: str, canvas_shape: tuple[int, int], poses: Mapping[str, Any] | None, angle: float,
    flip: bool, rng: np.random.Generator,
) -> tuple[Placement, np.ndarray] | None:  # fmt: skip
    """Where the object goes and its flipped, rotated and scaled picture, or None when it
    fits nowhere in the view."""
    height, width = canvas_shape
    # On the support if it has room, else on the lower part; a second try 20% smaller.
    for chosen in [support, None] if support is not None else [None]:
        size, size_from, ppm = object_size(config, name, cutout, view, chosen, width, poses, rng)
        size = min(size, round(0.6 * max(height, width)))
        for shrink in (1.0, 0.8):
            side = max(MIN_OBJECT_PIXELS, round(size * shrink))
            transformed = transform(cutout.pixels, side, angle, flip)
            box = place(transformed, view, chosen, canvas_shape, rng)
            if box is not None:
                placement = Placement(
                    box=box,
                    support=None if chosen is None else _support_record(chosen),
                    size_from=size_from,
                    pixels_per_metre=None if ppm is None else round(ppm, 3),
                    size=side,
                )
                return placement, transformed
    return None


def _support_record(support: Mapping[str, Any]) -> dict[str, Any]:
    """What the record says of the detection the object stands on."""
    return {
        "class": support["class"],
        "confidence": support["confidence"],
        "box": round_box(support["box"]),
    }


def _paste(
    result: np.ndarray,
    canvas: np.ndarray,
    cutout: Cutout,
    transformed: np.ndarray,
    box: tuple[int, int, int, int],
    config: CompositeConfig,
) -> np.ndarray:
    """Pastes ``transformed`` at ``box`` into ``result`` (a copy of ``canvas``), its colour
    matched to the canvas around it, over its contact shadow; returns the feathered alpha."""
    import numpy as np

    height, width = canvas.shape[:2]
    x1, y1, x2, y2 = box
    alpha = transformed[:, :, 3]
    soft = feather(alpha, max(x2 - x1, y2 - y1))
    pad = max(x2 - x1, y2 - y1)
    rx1, ry1 = max(0, x1 - pad), max(0, y1 - pad)
    rx2, ry2 = min(width, x2 + pad), min(height, y2 + pad)
    target_stats = lab_stats(canvas[ry1:ry2, rx1:rx2])
    inside = alpha > 127
    reference = cutout.context or lab_stats(transformed[:, :, :3], inside)
    colour = match_colour(
        np.ascontiguousarray(transformed[:, :, :3]),
        inside,
        target_stats,
        reference,
        float(config.colour_match),
    )
    if config.shadow:
        contact_shadow(result, alpha, box)
    blend(result, colour, soft, box, config.blend)
    return soft


def record_of(
    stem: str, made: Made, image_path: Path, view: View, cutout: Cutout, config: CompositeConfig,
    name: str,
) -> dict[str, Any]:  # fmt: skip
    """The entry of one composite in the composites document's ``composites``."""
    height, width = made.image.shape[:2]
    return {
        "id": stem,
        "image": f"images/{image_path.name}",
        "label": f"labels/{stem}.txt",
        "sha256": documents.sha256_file(image_path),
        "width": width,
        "height": height,
        "node": view.node,
        "object": name,
        "box": made.box,
        "box_normalised": [
            round(v / s, NORMALISED_DECIMALS)
            for v, s in zip(made.box, (width, height, width, height), strict=True)
        ],
        "view": {
            "path": view.path,
            "sha256": view.sha256,
            "read_from": view.read_from,
            "detections": len(view.detections),
        },
        "source": {"kind": cutout.kind, "id": cutout.id},
        "placement": {
            "support": made.placement.support,
            "size_from": made.placement.size_from,
            "pixels_per_metre": made.placement.pixels_per_metre,
            "size": made.placement.size,
            "rotation": round(made.angle, 3),
            "flipped": made.flip,
        },
        "blend": config.blend,
        "shadow": bool(config.shadow),
    }
