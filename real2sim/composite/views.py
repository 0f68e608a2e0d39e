"""The real views of the graph's nodes: the photos to paste into, their detections, the supports
marked in them, their pixels."""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.composite.config import CompositeConfig
from real2sim.composite.look import Look
from real2sim.composite.planes import Plane
from real2sim.errors import InputError
from real2sim.imaging import read_upright
from real2sim.photos import image_entries

if TYPE_CHECKING:
    import numpy as np


MARKED_CONFIDENCE = 1.0
"""The confidence a support marked in the capture manifest is used with: the user saw it."""


@dataclass
class View:
    """One real view of a node: its graph entry, its detections, the supports marked in it,
    where its pixels are."""

    node: str
    entry: dict[str, Any]
    path: str
    sha256: str
    width: int
    """Width of the original photo (the detections' pixels)."""
    height: int
    detections: list[dict[str, Any]]
    """What the detector found in it (the tag stage's detections), in original pixels."""
    marked: list[dict[str, Any]] = field(default_factory=list)
    """The supports the capture manifest marks in it, as detections of their class (confidence
    1, ``source: "manifest"``): never detections for rooms or node objects, never cutouts."""
    pixels: np.ndarray | None = None
    read_from: str = ""
    """"original" or "working": which picture ``pixels`` came from."""
    read_file: str = ""
    """The file ``pixels`` were read from."""
    look: Look | None = None
    """The blur and noise of ``pixels`` (estimated once, when first pasted into)."""
    plane: Plane | None = None
    """The support plane fitted to the points the view sees (with poses)."""
    plane_fitted: bool = False
    """Whether ``plane`` was looked for already (it may be None: no plane found)."""

    def boxes(self) -> list[dict[str, Any]]:
        """What the view is known to show, to rest on or to keep clear of: its detections,
        then the supports marked in it."""
        return [*self.detections, *self.marked]


def marked_supports(entry: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The supports the capture manifest marks in a graph image entry, as detections."""
    return [
        {
            "class": str(mark["class"]),
            "confidence": MARKED_CONFIDENCE,
            "box": [float(value) for value in mark["box"]],
            "source": "manifest",
        }
        for mark in entry.get("supports") or ()
    ]


def _chosen_nodes(node_ids: list[str], wanted: Sequence[str] | None) -> set[str]:
    """The node ids ``wanted`` names (every node for None); InputError for an unknown one."""
    if wanted is None:
        return set(node_ids)
    requested = [str(n).strip() for n in wanted if str(n).strip()]
    unknown = [n for n in requested if n not in node_ids]
    if unknown:
        raise InputError(
            f"--nodes: {', '.join(repr(n) for n in unknown)} "
            f"{'is not a node' if len(unknown) == 1 else 'are not nodes'} of the graph "
            f"(nodes: {', '.join(node_ids)})."
        )
    return set(requested)


def collect_views(
    graph: Mapping[str, Any],
    detections: Mapping[str, Any],
    wanted: Sequence[str] | None,
    warnings: list[str],
) -> dict[str, list[View]]:
    """The real (not synthetic) views of each chosen node, with their detections and the
    supports the graph's image entries mark (those of an untagged graph too)."""
    records: dict[tuple[str, str], Mapping[str, Any]] = {}
    for record in detections.get("images", []):
        records[(str(record["node"]), str(record["path"]))] = record
    chosen = _chosen_nodes([str(node["id"]) for node in graph["nodes"]], wanted)
    views: dict[str, list[View]] = {}
    for node in graph["nodes"]:
        node_id = str(node["id"])
        if node_id not in chosen:
            continue
        for entry in image_entries(node):
            if entry.get("synthetic"):
                continue
            path = str(entry.get("path") or entry.get("working_copy") or "")
            record = records.get((node_id, path))
            if (
                record is not None
                and entry.get("sha256")
                and record.get("sha256") != entry.get("sha256")
            ):
                record = None  # the detections are of another version of this photo
            width = int((record or entry).get("width") or 0)
            height = int((record or entry).get("height") or 0)
            if record is None:
                warnings.append(
                    f"node {node_id!r}: image {path}: not in the detections document, so what "
                    "it shows is unknown; the object may be pasted over something. Run "
                    "'real2sim tag' again."
                )
            views.setdefault(node_id, []).append(
                View(
                    node=node_id,
                    entry=entry,
                    path=path,
                    sha256=str(entry.get("sha256") or (record or {}).get("sha256") or ""),
                    width=width,
                    height=height,
                    detections=list(record["detections"]) if record is not None else [],
                    marked=marked_supports(entry),
                )
            )
    return views


def load_view(
    view: View,
    config: CompositeConfig,
    images_dir: Path,
    photos_dir: Path | None,
    warnings: list[str],
) -> np.ndarray | None:
    """The view's pixels (BGR): the original photo, checked against its sha256, else (with a
    warning) or by choice the working copy. None when neither can be read."""
    import cv2

    if view.pixels is not None:
        return view.pixels
    if config.resolution == "original" and photos_dir is not None:
        _read_original(view, photos_dir, warnings)
    if view.pixels is None:
        working = images_dir / str(view.entry.get("working_copy") or view.path)
        pixels = cv2.imread(str(working), cv2.IMREAD_COLOR)
        if pixels is None:
            warnings.append(
                f"node {view.node!r}: image {view.path}: neither the original nor the working "
                f"copy {working} can be read, so nothing was pasted into it."
            )
            return None
        view.pixels = pixels
        view.read_from, view.read_file = "working", str(working)
    if not view.width or not view.height:
        view.height, view.width = view.pixels.shape[:2]
    return view.pixels


def _read_original(view: View, photos_dir: Path, warnings: list[str]) -> None:
    """Sets the view's pixels from its original photo when that is intact and readable; warns
    (the working copy will be used) when it is not."""
    original = photos_dir / view.path
    try:
        intact = original.is_file() and (
            not view.sha256 or documents.sha256_file(original) == view.sha256
        )
    except OSError:
        intact = False
    if intact:
        with contextlib.suppress(InputError):
            view.pixels = read_upright(original, "photo")[:, :, :3].copy()
            view.read_from, view.read_file = "original", str(original)
    if view.pixels is None:
        if not original.is_file():
            problem = "is missing"
        elif not intact:
            problem = "has changed since it was tagged"
        else:
            problem = "cannot be decoded"
        warnings.append(
            f"node {view.node!r}: image {view.path}: the original photo {problem} "
            f"({original}); its working copy was used instead."
        )
