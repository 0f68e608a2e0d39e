"""Capture ingestion: a folder of photos of a place (and maybe a manifest) -> a capture document.

Two layouts are read (see docs/ingest.md):

- ``folders``: one subfolder per location; the folder name is the node id, a room is taken from
  the name where it names one ("kitchen_2" -> Kitchen); a manifest may add rooms, edges, scale.
- ``manifest``: any folder plus ``capture.{yaml,yml,json,toml}`` whose ``nodes`` assign images
  (paths or glob patterns) to nodes.

Every image is hashed, fully decoded once (which is what catches truncated and corrupt files),
described (format, size after EXIF orientation, a few EXIF fields) and given a downscaled
8-bit working copy for the later stages. Files that cannot serve (a bad name, a link out of
the folder, bad bytes) are rejected with a reason and a warning, and the run goes on.
Originals are only ever read; a working copy that no longer holds what its photo gives is
made again.

Re-runs are cheap: given the previous capture document, a file whose path, size and mtime are
unchanged (and whose working copy is still there, whole) keeps its record without being read.

- :mod:`~real2sim.ingest.stage`: ``IngestConfig``, ``IngestResult`` and ``run``, the steps in order
- :mod:`~real2sim.ingest.manifest`: finding, parsing and checking the capture manifest
- :mod:`~real2sim.ingest.walk`: listing the photo folder into a plan (nodes, candidate files)
- :mod:`~real2sim.ingest.layouts`: the folders and manifest layouts that fill the plan
- :mod:`~real2sim.ingest.examine`: each file's outcome, reused or read, in a thread pool
- :mod:`~real2sim.ingest.decode`: decoding a photo, why a file does not decode, intact copies
- :mod:`~real2sim.ingest.exif`: the EXIF fields a capture records
- :mod:`~real2sim.ingest.working_copy`: the working copies' size, 8-bit pixels, bytes, write
- :mod:`~real2sim.ingest.capture`: the document's nodes, edges and scale; its scene graph
- :mod:`~real2sim.ingest.rejections`: rejection reasons, advice and entries
- :mod:`~real2sim.ingest.names`: natural order, node ids and other spellings
"""

from __future__ import annotations

# Still imported from here by real2sim.composite; new code uses real2sim.imaging.pillow_open.
from real2sim.imaging import pillow_open as _pil_open
from real2sim.ingest.capture import scene_graph_data
from real2sim.ingest.layouts import IMAGE_SUFFIXES
from real2sim.ingest.manifest import MANIFEST_NAMES, MANIFEST_SCHEMA, find_manifest, read_manifest
from real2sim.ingest.rejections import ADVICE, DUPLICATE_PREFIX, Reason
from real2sim.ingest.stage import (
    GRAPH,
    INGEST,
    GraphStage,
    IngestConfig,
    IngestResult,
    IngestStage,
    Layout,
    run,
)

__all__ = [
    "ADVICE",
    "DUPLICATE_PREFIX",
    "GRAPH",
    "IMAGE_SUFFIXES",
    "INGEST",
    "MANIFEST_NAMES",
    "MANIFEST_SCHEMA",
    "GraphStage",
    "IngestConfig",
    "IngestResult",
    "IngestStage",
    "Layout",
    "Reason",
    "_pil_open",
    "find_manifest",
    "read_manifest",
    "run",
    "scene_graph_data",
]
