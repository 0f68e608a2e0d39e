"""The views a graph lists, and their detections mapped back to the original photo's pixels."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.photos import image_entries

CONFIDENCE_DECIMALS = 4
BOX_DECIMALS = 2
NORMALISED_DECIMALS = 5

# The old name, which real2sim.tag.stage still imports from here.
_image_entries = image_entries


@dataclass(frozen=True)
class _Image:
    """One view of one node, as the graph lists it, with where its working copy is."""

    node: str
    path: str
    sha256: str
    working_copy: str
    file: Path
    width: int | None
    height: int | None
    scale: float | None
    key: str = ""


def _collect(
    graph: Mapping[str, Any], images_dir: Path, warnings: list[str]
) -> tuple[list[_Image], int]:
    """The images of every node whose working copy exists; missing ones become warnings."""
    images: list[_Image] = []
    listed = 0
    for node in graph["nodes"]:
        node_id = str(node["id"])
        for entry in image_entries(node):
            listed += 1
            path = str(entry.get("path") or entry.get("working_copy") or "")
            relative = str(entry.get("working_copy") or path)
            file = images_dir / relative
            if not relative or not file.is_file():
                warnings.append(
                    f"node {node_id!r}: image {path or '(no path)'}: working copy "
                    f"{file} is missing, so it was not tagged. Run 'real2sim ingest' again to "
                    "recreate the working copies (or pass the folder that holds them)."
                )
                continue
            sha256 = entry.get("sha256") or documents.sha256_file(file)
            scale = entry.get("scale")
            images.append(
                _Image(
                    node=node_id,
                    path=path,
                    sha256=str(sha256),
                    working_copy=relative,
                    file=file,
                    width=int(entry["width"]) if entry.get("width") else None,
                    height=int(entry["height"]) if entry.get("height") else None,
                    scale=float(scale) if scale else None,
                )
            )
    return images, listed


def _original_size(image: _Image, working: Sequence[int]) -> tuple[int, int]:
    if image.width and image.height:
        return image.width, image.height
    if image.scale:
        return round(working[0] / image.scale), round(working[1] / image.scale)
    return int(working[0]), int(working[1])


def _in_original(image: _Image, found: Mapping[str, Any]) -> tuple[int, int, list[dict[str, Any]]]:
    """Detections in the original photo's pixels, rounded and sorted (best first)."""
    working = found["working_size"]
    width, height = _original_size(image, working)
    sx, sy = width / working[0], height / working[1]
    detections: list[dict[str, Any]] = []
    for detection in found["detections"]:
        x1, y1, x2, y2 = detection["box"]
        box = [
            min(max(x1 * sx, 0.0), width),
            min(max(y1 * sy, 0.0), height),
            min(max(x2 * sx, 0.0), width),
            min(max(y2 * sy, 0.0), height),
        ]
        detections.append(
            {
                "class": detection["class"],
                "confidence": round(detection["confidence"], CONFIDENCE_DECIMALS),
                "box": [round(v, BOX_DECIMALS) for v in box],
                "box_normalised": [
                    round(v / size, NORMALISED_DECIMALS)
                    for v, size in zip(box, (width, height, width, height), strict=True)
                ],
            }
        )
    detections.sort(key=lambda d: (-d["confidence"], d["class"], d["box"]))
    return width, height, detections
