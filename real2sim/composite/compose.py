"""Making the composites: the seeded loop that pastes ``per_node`` of them at each node, skips
the views the object cannot rest in, and writes their images and records."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.composite.boxes import NORMALISED_DECIMALS
from real2sim.composite.config import Progress
from real2sim.composite.cutouts import Cutout
from real2sim.composite.dataset import Dataset, coco_annotation
from real2sim.composite.layers import (
    MAX_UPSCALE,
    UPSCALE_WARNING,
    Layer,
    Setting,
    apply_layer,
    final_mask,
    make_layer,
)
from real2sim.composite.views import View, load_view
from real2sim.imaging import slug, write_image

if TYPE_CHECKING:
    import numpy as np


@dataclass
class Skips:
    """The views a run could not paste into, and why."""

    views: dict[tuple[str, str], str] = field(default_factory=dict)
    """(node, photo path) -> "no support", "no room" or "upscale" (the last reason seen)."""
    tried: set[tuple[str, str]] = field(default_factory=set)
    """Every view a paste was tried in."""

    def record(self) -> list[dict[str, str]]:
        return [
            {"node": node, "view": path, "reason": reason}
            for (node, path), reason in sorted(self.views.items())
        ]

    def summary(self) -> dict[str, int]:
        """How many views were tried, and skipped for each reason."""
        return {
            "tried": len(self.tried),
            "no_support": self.count("no support"),
            "no_room": self.count("no room"),
            "upscale": self.count("upscale"),
        }

    def count(self, reason: str) -> int:
        return sum(1 for value in self.views.values() if value == reason)


def seeded_rng(*parts: Any) -> np.random.Generator:
    """A generator seeded by a hash of ``parts``: each composite's choices depend only on the
    seed, the object, its node and its number, not on what else the run makes."""
    import numpy as np

    digest = hashlib.sha256(json.dumps(parts, sort_keys=True).encode("utf-8")).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def make_composites(
    setting: Setting,
    views: Mapping[str, list[View]],
    cutouts: Sequence[Cutout],
    images_dir: Path,
    photos_dir: Path | None,
    output_dir: Path,
    progress: Progress | None,
    warnings: list[str],
) -> tuple[Dataset, Skips]:
    """``per_node`` composites at each node, written to ``output_dir/images`` as they are made.

    Composite ``k`` of a node uses the node's views in a seeded order starting at the ``k``-th,
    moving to the next view when the object cannot rest in one (no support, no room). Views an
    object was cut from are not pasted into (it is there already) unless the node has no other.
    """
    config, name = setting.config, setting.name
    source_views = {cutout.view for cutout in cutouts if cutout.view is not None}
    node_ids = [node_id for node_id, node_views in views.items() if node_views]
    total, done = len(node_ids) * config.per_node, 0
    output, skips = Dataset(), Skips()
    stems: set[str] = set()
    if progress is not None:
        progress(0, total)
    for node_id in node_ids:
        candidates = [v for v in views[node_id] if (v.node, v.path) not in source_views]
        candidates = candidates or views[node_id]
        shuffle = seeded_rng(config.seed, name, node_id, "views").permutation(len(candidates))
        order = [candidates[int(i)] for i in shuffle]
        for number in range(config.per_node):
            made = _one_composite(order, number, cutouts, setting, images_dir, photos_dir,
                                  skips, warnings)  # fmt: skip
            done += 1
            if made is not None:
                layer, view, cutout, image = made
                stem = _unique_stem(node_id, number, stems)
                _write_composite(output, output_dir, stem, layer, image, view, cutout, setting)
            if progress is not None:
                progress(done, total)
        for item in views[node_id]:
            item.pixels = None  # this node's pictures are not needed again
    _warn(setting, views, output, skips, warnings)
    return output, skips


def _one_composite(
    order: Sequence[View], number: int, cutouts: Sequence[Cutout], setting: Setting,
    images_dir: Path, photos_dir: Path | None, skips: Skips, warnings: list[str],
) -> tuple[Layer, View, Cutout, np.ndarray] | None:  # fmt: skip
    """Composite ``number`` of a node: the first view, from the ``number``-th on, the object
    can rest in; its layer, view, cutout and image. None when it rests in none."""
    rng = seeded_rng(setting.config.seed, setting.name, order[0].node, number)
    cutout = cutouts[int(rng.integers(0, len(cutouts)))]
    for offset in range(len(order)):
        view = order[(number + offset) % len(order)]
        canvas = load_view(view, setting.config, images_dir, photos_dir, warnings)
        if canvas is None:
            continue
        made = make_layer(canvas, cutout, view, setting, rng)
        skips.tried.add((view.node, view.path))
        if isinstance(made, str):
            skips.views[(view.node, view.path)] = made
            continue
        skips.views.pop((view.node, view.path), None)
        image = canvas.copy()
        apply_layer(image, made, setting.config.blend)
        return made, view, cutout, image
    return None


def _warn(
    setting: Setting, views: Mapping[str, list[View]], output: Dataset, skips: Skips,
    warnings: list[str],
) -> None:  # fmt: skip
    """The run's warnings: views skipped (by reason), nodes left without a composite,
    cutouts enlarged past UPSCALE_WARNING."""
    name = setting.name
    unsupported = skips.count("no support")
    if unsupported:
        hint = (
            "give --anywhere to use the lower part of the image there"
            if not setting.anywhere
            else ""
        )
        warnings.append(
            f"{unsupported} view(s) show nothing the {name} can rest on (none of "
            f"{', '.join(setting.preferences) or 'no support class'} was detected or marked "
            "in the capture manifest"
            f"{', no plane was fitted' if setting.scene is not None else ''}): skipped"
            f"{'; ' + hint if hint else ''}."
        )
    if skips.count("upscale"):
        warnings.append(
            f"{skips.count('upscale')} view(s) would need the {name}'s picture enlarged more "
            f"than {MAX_UPSCALE:g}x: skipped. Give a bigger picture of it (--cutout)."
        )
    made_at = {record["node"] for record in output.records}
    for node_id, node_views in views.items():
        if node_views and node_id not in made_at:
            warnings.append(
                f"node {node_id!r}: no composite of the {name}: none of its "
                f"{len(node_views)} view(s) has a free place on a support."
            )
    enlarged = [r["scale_factor"] for r in output.records if r["scale_factor"] > UPSCALE_WARNING]
    if enlarged:
        warnings.append(
            f"{len(enlarged)} composite(s) enlarge the {name}'s picture more than "
            f"{UPSCALE_WARNING:g}x (up to {max(enlarged):.1f}x), so they look soft; a bigger "
            "picture of it (--cutout) would look sharper."
        )


def _unique_stem(node_id: str, number: int, stems: set[str]) -> str:
    """The file stem of a node's composite ``number``, unique among ``stems`` (added to it)."""
    stem = f"{slug(node_id)}-{number:03d}"
    if stem in stems:  # two node ids with the same slug
        stem += "-" + hashlib.sha256(node_id.encode("utf-8")).hexdigest()[:8]
    stems.add(stem)
    return stem


def _write_composite(
    output: Dataset, output_dir: Path, stem: str, layer: Layer, image: np.ndarray, view: View,
    cutout: Cutout, setting: Setting,
) -> None:  # fmt: skip
    """Writes the composite's image and adds its file, record and COCO annotation to ``output``."""
    # A composite of a JPEG photo is a JPEG (as cameras write), else a PNG.
    suffix = Path(view.read_file).suffix.lower()
    extension = ".jpg" if suffix in (".jpg", ".jpeg") else ".png"
    image_path = output_dir / "images" / f"{stem}{extension}"
    output.files.append(write_image(image_path, image))
    record = record_of(stem, layer, image, image_path, view, cutout, setting)
    output.records.append(record)
    mask = final_mask(layer, image.shape)
    output.annotations.append(coco_annotation(record, mask, len(output.annotations) + 1))


def record_of(
    stem: str, layer: Layer, image: np.ndarray, image_path: Path, view: View, cutout: Cutout,
    setting: Setting,
) -> dict[str, Any]:  # fmt: skip
    """The entry of one composite in the composites document's ``composites``."""
    height, width = image.shape[:2]
    return {
        "id": stem,
        "image": f"images/{image_path.name}",
        "label": f"labels/{stem}.txt",
        "sha256": documents.sha256_file(image_path),
        "width": width,
        "height": height,
        "node": view.node,
        "object": setting.name,
        "box": layer.tight,
        "box_normalised": [
            round(v / s, NORMALISED_DECIMALS)
            for v, s in zip(layer.tight, (width, height, width, height), strict=True)
        ],
        "view": {
            "path": view.path,
            "sha256": view.sha256,
            "read_from": view.read_from,
            "detections": len(view.detections),
        },
        "source": {"kind": cutout.kind, "id": cutout.id},
        "placement": placement_record(layer),
        "scale_factor": layer.scale_factor,
        "look": layer.look,
        "plausibility": layer.plausibility,
        "blend": setting.config.blend,
        "shadow": bool(setting.config.shadow),
    }


def placement_record(layer: Layer) -> dict[str, Any]:
    """What a record says of where and how the object was put."""
    placement = layer.placement
    return {
        "support": placement.support,
        "size_from": placement.size_from,
        "pixels_per_metre": placement.pixels_per_metre,
        "size": placement.size,
        "depth": placement.depth,
        "pasted_box": list(placement.box),
        "rotation": round(layer.angle, 3),
        "flipped": layer.flip,
    }
