"""The ingest stage: its configuration, its result, and ``run``, which puts the steps together."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import PIL

from real2sim import documents
from real2sim.errors import InputError, Real2SimError
from real2sim.ingest.capture import (
    capture_edges,
    capture_nodes,
    capture_scale,
    capture_supports,
    keep_first_copies,
    no_usable_image_message,
    scene_graph_data,
)
from real2sim.ingest.examine import examine_all
from real2sim.ingest.layouts import check_folder_edges, plan_folders, plan_manifest
from real2sim.ingest.manifest import find_manifest, read_manifest
from real2sim.ingest.names import inside, node_id_of, path_key
from real2sim.ingest.rejections import warning_for
from real2sim.ingest.walk import Plan, Walker
from real2sim.pipeline import Inputs, Output, Progress
from real2sim.workspace import OBJECTS_DIRNAME

Layout = Literal["folders", "manifest"]


@dataclass(frozen=True)
class IngestConfig:
    """What ``real2sim ingest`` was asked to do."""

    photos: Path
    """The capture folder: one subfolder per location, or any folder plus a manifest."""
    working_dir: Path
    """Where downscaled working copies go (named by content, shared between runs)."""
    max_size: int = 1600
    """Long side of working copies in pixels; smaller images are never upscaled."""
    manifest: Path | None = None
    """The manifest file; by default photos/capture.{yaml,yml,json,toml} if there is one."""
    ignore: tuple[Path, ...] = ()
    """Paths under ``photos`` to skip, such as an explicit workspace inside it."""
    workers: int = 2
    """Threads that read, hash, decode and write working copies."""


@dataclass(frozen=True)
class IngestResult:
    """The capture document of a run, and how much work the run did to make it."""

    document: dict[str, Any]
    """The capture document (format real2sim/capture)."""
    warnings: tuple[str, ...]
    """The document's warnings (rejected files, chained edges, unassigned photos, ...), then
    what the run repaired (working copies made again), which the document does not keep."""
    processed: int
    """Files read this run (hashed and decoded, whether accepted or rejected)."""
    reused: int
    """Files whose record or rejection came from ``previous`` without being read."""


def _load_manifest(
    config: IngestConfig, photos: str
) -> tuple[dict[str, Any] | None, str | None, list[dict[str, Any]]]:
    """The manifest (with "file", its path for messages), its path as recorded, its input."""
    try:
        path = config.manifest if config.manifest is not None else find_manifest(config.photos)
    except OSError as error:  # a folder that may be listed but not searched (no x permission)
        raise InputError(
            f"{config.photos}: cannot look inside the folder ({error.strerror or error}); "
            "check its permissions."
        ) from None
    if path is None:
        return None, None, []
    manifest = read_manifest(path)
    manifest["file"] = str(path)
    absolute = os.path.abspath(path)
    # Inside the capture, recorded relative to it, so the document does not depend on the cwd.
    label = (
        Path(os.path.relpath(absolute, photos)).as_posix()
        if inside(absolute, photos)
        else str(path)
    )
    return manifest, label, [{**documents.file_input(path, "capture-manifest"), "path": label}]


def run(
    config: IngestConfig,
    previous: Mapping[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> IngestResult:
    """Ingest the capture in ``config.photos``: the capture document, and what was done.

    ``previous`` is the capture document of the last run; files it describes whose size and
    mtime are unchanged are not read again. ``progress(done, total)`` is called as files are
    handled. Raises InputError for a missing folder, a bad manifest, or no usable image.
    """
    photos = os.path.abspath(config.photos)
    if not os.path.isdir(photos):
        what = "not a folder" if os.path.exists(photos) else "no such folder"
        raise InputError(f"{config.photos}: {what}; give the folder that holds the photos.")
    if config.max_size < 1:
        raise InputError(f"--max-size must be a positive number of pixels, got {config.max_size}.")
    if config.workers < 1:
        raise InputError(f"workers must be at least 1, got {config.workers}.")
    working_dir = os.path.abspath(config.working_dir)
    if working_dir == photos:
        raise InputError(
            f"{config.working_dir}: the working directory cannot be the photo folder itself; "
            "choose a folder inside the workspace (the default is PHOTOS/.real2sim)."
        )
    name = node_id_of(Path(photos).name or "photos")
    manifest, manifest_label, inputs = _load_manifest(config, photos)
    listing = manifest is not None and any("images" in s for s in manifest["nodes"].values())
    layout: Layout = "manifest" if listing else "folders"

    ignore = [*map(str, config.ignore)]
    if inside(working_dir, photos):  # the workspace is never part of the capture
        ignore.append(working_dir)
    plan = Plan()
    walker = Walker(photos, ignore, plan)
    if manifest is not None and listing:
        plan_manifest(photos, manifest, walker, plan)
    else:
        plan_folders(photos, name, manifest, walker, plan)
        if manifest is not None:
            check_folder_edges(manifest, plan, str(config.photos))
    if manifest is not None:
        plan.candidates = [
            c for c in plan.candidates if c.absolute != os.path.abspath(manifest["file"])
        ]

    outcomes = examine_all(
        plan.candidates, Path(working_dir), config.max_size, previous, config.workers, progress
    )

    rejected = list(plan.rejected)
    records = keep_first_copies(outcomes, rejected)
    nodes, dropped = capture_nodes(plan, records, rejected)
    rejected.sort(key=lambda entry: (path_key(entry["path"] or ""), entry["node"] or ""))
    if not records:
        raise InputError(no_usable_image_message(str(config.photos), plan, rejected))

    warn = [*plan.warnings, *map(warning_for, rejected)]
    kept_nodes = [node["id"] for node in nodes]
    edges = capture_edges(manifest, kept_nodes, dropped, warn)
    by_path = {record["path"]: record for record in records}
    rejected_by_path = {entry["path"]: entry for entry in rejected if entry["path"]}
    scale = capture_scale(manifest, photos, plan, dropped, by_path, rejected_by_path, warn)
    supports = capture_supports(manifest, photos, by_path, rejected_by_path, warn)
    # Only when the manifest marks supports: a capture without them keeps its bytes.
    marked = {} if supports is None else {"supports": supports}

    document = documents.new_document(
        "capture",
        params={"max_size": config.max_size, "manifest": manifest_label, "layout": layout},
        inputs=inputs,
        producer_info=documents.producer(pillow=PIL.__version__),
        name=name,
        layout=layout,
        photos=str(config.photos),
        nodes=nodes,
        images=records,
        rejected=rejected,
        edges=edges,
        scale=scale,
        **marked,
        warnings=warn,
    )
    processed = sum(outcome.read for outcome in outcomes)
    reused = sum(outcome.reused for outcome in outcomes)
    # Repairs are news about this run, not about the photos: the document stays the same.
    repaired = [warning for outcome in outcomes for warning in outcome.warnings]
    return IngestResult(document, (*warn, *repaired), processed=processed, reused=reused)


# --------------------------------------------------------------------------- the stage interface


@dataclass(frozen=True)
class IngestStage:
    """Photos -> ``capture.json`` and the working copies in ``images/`` (pipeline.Stage).

    Inputs: "photos" (the folder, keyed by its listing: a changed, added or touched file
    reruns it), "manifest" when one is given outside the folder, and "previous" (the last
    capture, unkeyed: unchanged images reuse its records without being decoded).
    """

    name: str = "ingest"
    folder: str = "images"
    up_to_date: str = "nothing changed in the photos"

    def params(self, config: IngestConfig, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        return {"max_size": config.max_size}

    def figures_when_unchanged(self, figures: dict[str, Any]) -> dict[str, Any]:
        return {**figures, "decoded": 0, "reused": figures["images"] + figures["rejected"]}

    def run(
        self, config: IngestConfig, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output:
        previous: dict[str, Any] | None = None
        if "previous" in inputs:
            try:
                previous = inputs["previous"].read()
            except Real2SimError:
                previous = None  # unreadable: redo everything, the new document replaces it
        photos = inputs["photos"]
        manifest = inputs.get("manifest")
        config = dataclasses.replace(
            config,
            photos=photos.path,
            working_dir=out_dir,
            manifest=manifest.path if manifest is not None else None,
            # The workspace and PHOTOS/objects/<name>/*.png (cutouts of the user's objects)
            # are not locations.
            ignore=(out_dir.parent, photos.path / OBJECTS_DIRNAME),
        )
        result = run(config, previous=previous, progress=progress)
        capture = result.document
        # Relative to the workspace, so another spelling of the same folder (or the same
        # photos elsewhere) gives the same document.
        capture["photos"] = photos.name
        figures = {
            "images": len(capture["images"]),
            "rejected": len(capture["rejected"]),
            "nodes": len(capture["nodes"]),
            "edges": len(capture["edges"]),
            "decoded": result.processed,
            "reused": result.reused,
        }
        return Output({"capture": capture}, figures=figures, warnings=list(result.warnings))


@dataclass(frozen=True)
class GraphStage:
    """``capture.json`` -> the first scene-graph revision (nodes, rooms, images, edges); with a
    "choices" input (the workspace's rooms.json), the user's room decisions applied."""

    name: str = "ingest"
    label: str = "graph"
    folder: str = "revisions"

    def params(self, config: None, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        return {}

    def run(self, config: None, inputs: Inputs, out_dir: Path, progress: Progress | None) -> Output:
        from real2sim.room_choices import apply_choices

        capture = inputs["capture"]
        graph = scene_graph_data(capture.read())
        entries = [capture.entry()]
        warnings: list[str] = []
        if "choices" in inputs:  # the user's room decisions (real2sim rooms set) win
            warnings = apply_choices(graph, inputs["choices"].read()["choices"])
            entries.append(inputs["choices"].entry())
        document = documents.new_document(
            "scene-graph", params={"source": "capture"}, inputs=entries, graph=graph
        )
        figures = {"nodes": len(graph["nodes"]), "edges": len(graph["edges"])}
        return Output({"scene-graph": document}, figures=figures, warnings=warnings)


INGEST = IngestStage()
GRAPH = GraphStage()
