"""The training set the composites make: YOLO labels, data.yaml, train/val lists, COCO JSON,
and the removal of an earlier run's files that this run did not make again."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.composite.boxes import NORMALISED_DECIMALS
from real2sim.imaging import write_text

if TYPE_CHECKING:
    import numpy as np

DATA_YAML = "data.yaml"
COCO_NAME = "coco.json"


@dataclass
class Dataset:
    """What the composites loop made: the records, their COCO annotations, the files."""

    records: list[dict[str, Any]] = field(default_factory=list)
    annotations: list[dict[str, Any]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def yolo_label(box: Sequence[float], width: int, height: int, class_index: int = 0) -> str:
    """One YOLO label line: ``class cx cy w h``, normalised to the image size."""
    x1, y1, x2, y2 = box
    values = ((x1 + x2) / 2 / width, (y1 + y2) / 2 / height, (x2 - x1) / width, (y2 - y1) / height)
    return " ".join([str(class_index), *(f"{v:.{NORMALISED_DECIMALS}f}" for v in values)])


def coco_annotation(record: Mapping[str, Any], mask: np.ndarray, index: int) -> dict[str, Any]:
    """The COCO annotation of one composite (its image has id ``index``)."""
    import numpy as np

    x1, y1, x2, y2 = record["box"]
    return {
        "id": index,
        "image_id": index,
        "category_id": 1,
        "bbox": [x1, y1, x2 - x1, y2 - y1],
        "area": int(np.count_nonzero(mask)),
        "iscrowd": 0,
        "segmentation": [_offset_polygon(_polygon(mask[y1:y2, x1:x2]), x1, y1)],
    }


def _polygon(mask: np.ndarray) -> list[float]:
    """The outline of the mask's largest region as a COCO polygon [x1, y1, x2, y2, ...]."""
    import cv2

    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return []
    largest = max(contours, key=cv2.contourArea)
    simplified = cv2.approxPolyDP(largest, 1.0, True).reshape(-1, 2)
    if len(simplified) < 3:
        simplified = largest.reshape(-1, 2)
    return [float(v) for point in simplified for v in point]


def _offset_polygon(polygon: list[float], dx: int, dy: int) -> list[float]:
    return [v + (dx if i % 2 == 0 else dy) for i, v in enumerate(polygon)]


def _data_yaml(name: str, count: int) -> str:
    return (
        f"# real2sim composites of {name!r}: train with\n"
        f"#   yolo detect train data={DATA_YAML} model=yolov8n.pt\n"
        f"# Paths are relative to this file's folder. {count} images, one class.\n"
        "train: train.txt\n"
        "val: val.txt\n"
        "names:\n"
        f"  0: {json.dumps(name)}\n"
    )


def _split_of(index: int, count: int) -> str:
    """Every fifth composite is for validation (the last one when there are fewer than five);
    a single composite serves both."""
    if count < 2:
        return "both"
    if count < 5:
        return "val" if index == count - 1 else "train"
    return "val" if index % 5 == 4 else "train"


def write_dataset(output_dir: Path, name: str, made: Dataset) -> None:
    """YOLO labels, data.yaml, train.txt and val.txt, and coco.json for ``made``'s composites;
    sets each record's ``split``."""
    count = len(made.records)
    splits: dict[str, list[str]] = {"train": [], "val": []}
    for index, record in enumerate(made.records):
        split = _split_of(index, count)
        record["split"] = split
        for which in ("train", "val") if split == "both" else (split,):
            splits[which].append(f"./{record['image']}")
        label_path = output_dir / record["label"]
        write_text(label_path, yolo_label(record["box"], record["width"], record["height"]) + "\n")
        made.files.append(label_path)
    for which, lines in splits.items():
        path = output_dir / f"{which}.txt"
        write_text(path, "\n".join(lines) + "\n")
        made.files.append(path)
    data_yaml = output_dir / DATA_YAML
    write_text(data_yaml, _data_yaml(name, count))
    made.files.append(data_yaml)
    coco_path = output_dir / COCO_NAME
    write_text(coco_path, json.dumps(_coco(name, made), indent=1) + "\n")
    made.files.append(coco_path)


def _coco(name: str, made: Dataset) -> dict[str, Any]:
    """The COCO detection dataset of ``made``'s composites: one category, the object."""
    return {
        "info": {"description": f"real2sim composites of {name}", "version": "1"},
        "licenses": [],
        "images": [
            {
                "id": index,
                "file_name": record["image"],
                "width": record["width"],
                "height": record["height"],
            }
            for index, record in enumerate(made.records, start=1)
        ],
        "annotations": made.annotations,
        "categories": [{"id": 1, "name": name, "supercategory": "portable object"}],
    }


def relative_path(path: Path, start: Path) -> str:
    """``path`` relative to ``start``, with forward slashes (absolute when no relative exists)."""
    try:
        return Path(os.path.relpath(path.absolute(), start.absolute())).as_posix()
    except ValueError:  # another drive (Windows): no relative path exists
        return path.absolute().as_posix()


def previous_files(record_path: Path) -> set[str]:
    """The files an earlier run listed in ``composites.json`` (relative to its folder)."""
    try:
        previous = json.loads(record_path.read_text(encoding="utf-8"))
        return {
            str(entry[key])
            for entry in previous.get("composites", [])
            for key in ("image", "label")
            if isinstance(entry, Mapping) and entry.get(key)
        }
    except (OSError, ValueError, AttributeError, TypeError):
        return set()


def remove_stale(output_dir: Path, previous: set[str], written: Sequence[Path]) -> None:
    """Deletes the images and labels in ``previous`` that this run did not write again."""
    current = {relative_path(path, output_dir) for path in written}
    for relative in sorted(previous - current):
        if relative.startswith(("images/", "labels/")) and ".." not in relative:
            with contextlib.suppress(OSError):
                (output_dir / relative).unlink()
