"""The compositing stage: :func:`run` pastes the object, writes the dataset and returns the
composites document and the new scene-graph revision."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.composite.compose import Skips, make_composites
from real2sim.composite.config import CompositeConfig, Progress, check_config, config_params
from real2sim.composite.cutouts import (
    Cutout,
    best_cut_off,
    best_refused_confidence,
    find_cutouts,
    missing_cutout,
)
from real2sim.composite.dataset import (
    COCO_NAME,
    DATA_YAML,
    Dataset,
    previous_files,
    relative_path,
    remove_stale,
    write_dataset,
)
from real2sim.composite.layers import MAX_UPSCALE, Setting
from real2sim.composite.nodes import target_nodes
from real2sim.composite.objects import (
    DEFAULT_OBJECT_SIZE,
    OBJECT_SIZES,
    object_classes,
    supports_for,
)
from real2sim.composite.planes import load_level_scene
from real2sim.composite.views import View, collect_views
from real2sim.errors import InputError
from real2sim.pipeline import Inputs, Output
from real2sim.rooms import object_id

KIND = "composites"
"""The document kind of the record :func:`run` writes (``real2sim/composites``)."""
RECORD_NAME = "composites.json"
RUN_KEY_LENGTH = 12
"""How much of a run's key names its folder in a workspace (composites/<object>/<key>)."""


@dataclass(frozen=True)
class CompositeResult:
    """What a compositing run made."""

    graph_document: dict[str, Any]
    """A new real2sim/scene-graph document: the input graph with every composite added to its
    node's ``images`` (``synthetic: true``); earlier composites of the same object replaced."""
    composites: dict[str, Any]
    """The real2sim/composites document (also written to ``output_dir/composites.json``)."""
    output_dir: Path
    """Where the images, labels, data.yaml, coco.json and composites.json are."""
    warnings: tuple[str, ...]
    """Views skipped, cutouts refused, assumptions made (an unknown size, ...)."""
    files: tuple[Path, ...] = field(default=())
    """Every file written."""


def run(
    config: CompositeConfig,
    graph_document: Mapping[str, Any],
    detections: Mapping[str, Any] | None,
    images_dir: Path,
    output_dir: Path,
    assets_dir: Path | None = None,
    photos_dir: Path | None = None,
    poses: Mapping[str, Any] | None = None,
    inputs: Sequence[Mapping[str, Any]] | None = None,
    progress: Progress | None = None,
    model_dir: Path | None = None,
    dom: Mapping[str, Any] | None = None,
) -> CompositeResult:
    """Paste ``config.object`` into the views of ``graph_document``'s nodes.

    ``detections`` is the real2sim/detections document the graph was tagged with;
    ``images_dir`` holds the working copies its ``working_copy`` paths name (a workspace's
    ``images/``); ``photos_dir`` holds the original photos its ``path`` values name (needed for
    ``resolution="original"``); ``assets_dir`` holds ``<object>/*.png`` pictures of objects
    (a workspace's ``objects/``); ``poses``, a real2sim/poses document, gives focal lengths,
    and with ``model_dir`` (its COLMAP model) the points each view sees, for support planes and
    sizes from depth. ``dom``, a DOM of this graph, says which nodes the object can be at.
    ``inputs`` describe the graph and detections documents (path, sha256, kind) for the new
    documents' ``inputs``; by default their content hashes. ``progress(done, total)`` is called
    after each composite.

    Writes into ``output_dir``: ``images/``, ``labels/``, ``data.yaml``, ``train.txt``,
    ``val.txt``, ``coco.json`` and ``composites.json``; the images and labels of an earlier run
    there that this run did not make again are removed. Returns the documents (see
    :class:`CompositeResult`).

    Raises InputError (a bad option; no picture of the object, the message listing the three
    ways to give one; no view to paste into) and DocumentError (not a scene graph, not a
    detections document).
    """
    graph_document, detections, untagged = _read_documents(graph_document, detections)
    name = check_config(config, photos_dir)
    images_dir, output_dir = Path(images_dir), Path(output_dir)
    photos = Path(photos_dir) if photos_dir is not None else None
    warnings: list[str] = []
    classes = object_classes(name)
    if config.size is None and name not in OBJECT_SIZES:
        warnings.append(
            f"the real size of {name!r} is not known; {DEFAULT_OBJECT_SIZE} m was assumed. "
            "Give its longest side in metres (size) for a better scale."
        )
    nodes, nodes_from = target_nodes(config, name, graph_document["graph"], dom)
    all_views = collect_views(graph_document["graph"], detections, None, [])
    views = collect_views(graph_document["graph"], detections, nodes, [] if untagged else warnings)
    _require_a_photo(views, nodes)
    cutouts = find_cutouts(
        config, name, classes, all_views, images_dir, photos, assets_dir, warnings
    )
    if not cutouts:
        low = best_refused_confidence(classes, all_views, config.min_source_conf)
        threshold = float(config.min_source_conf)
        cut_off = best_cut_off(classes, all_views, config.min_source_conf)
        raise missing_cutout(
            name, classes, assets_dir, None if low is None else (low, threshold), cut_off
        )
    scene = load_level_scene(poses, model_dir, detections)
    setting = Setting(
        config=config,
        name=name,
        preferences=tuple(supports_for(name, config.supports)),
        poses=poses,
        scene=scene,
        # An untagged graph knows no detected support: only fitted planes, or --anywhere.
        anywhere=bool(config.anywhere),
    )
    made, skips = make_composites(
        setting, views, cutouts, images_dir, photos, output_dir, progress, warnings
    )
    if not made.records:
        raise _none_made(name, skips, setting, untagged)
    write_dataset(output_dir, name, made)

    params = config_params(config)
    producer_info = documents.producer(**_library_versions())
    given = inputs if inputs is not None else _default_inputs(graph_document, detections)
    all_inputs = [dict(entry) for entry in given] + _cutout_inputs(cutouts)
    record_document = documents.new_document(
        KIND,
        params=params,
        inputs=all_inputs,
        producer_info=producer_info,
        **_record_fields(config, name, classes, cutouts, made),
        nodes={"chosen": sorted(views), **nodes_from},
        views=skips.summary(),
        skipped=skips.record(),
        scale=scene.record() if scene is not None else None,
        warnings=list(warnings),
    )
    record_path = _write_record(record_document, output_dir, made)

    # The record is named relative to the folder that holds images_dir: in a workspace, the
    # workspace itself ("composites/mug/<key>/composites.json").
    record_input = {
        "path": relative_path(record_path, images_dir.parent),
        "sha256": documents.sha256_file(record_path),
        "kind": KIND,
    }
    new_graph = documents.new_document(
        "scene-graph",
        params=params,
        inputs=[*all_inputs, record_input],
        producer_info=producer_info,
        graph=_synthetic_graph(graph_document["graph"], name, made.records, output_dir, images_dir),
    )
    return CompositeResult(
        graph_document=new_graph,
        composites=record_document,
        output_dir=output_dir,
        warnings=tuple(warnings),
        files=tuple(made.files),
    )


def _read_documents(
    graph_document: Mapping[str, Any], detections: Mapping[str, Any] | None
) -> tuple[dict[str, Any], Mapping[str, Any], bool]:
    """The checked scene graph and detections documents, and whether the graph is untagged."""
    graph = documents.load_document(
        graph_document, source="the graph to composite into", expected="scene-graph"
    )
    if detections is None:
        # An untagged graph: nothing is known to be in the views (no supports, nothing to
        # avoid, no cutouts from the capture); the caller warns once.
        return graph, {"images": []}, True
    detections = documents.load_document(
        detections, source="the detections document", expected="detections"
    )
    return graph, detections, False


def _require_a_photo(views: Mapping[str, list[View]], nodes: Sequence[str] | None) -> None:
    """InputError when none of the chosen nodes has a photo to paste into."""
    if not any(views.values()):
        among = f" among --nodes {', '.join(nodes)}" if nodes else ""
        raise InputError(
            f"no node has a photo to paste into{among}. Run 'real2sim ingest' and "
            "'real2sim tag' first."
        )


def _none_made(name: str, skips: Skips, setting: Setting, untagged: bool) -> InputError:
    """The error for a run that made no composite: how many views were tried, why each was
    skipped, and what to do."""
    summary = skips.summary()
    hint = "" if setting.anywhere else " give --anywhere to use the lower part of the image,"
    known = (
        " The graph is not tagged, so no table or other support is known but those marked in "
        "the capture manifest: run 'real2sim tag'."
        if untagged
        else ""
    )
    scene = setting.scene
    if scene is not None and scene.up_from != "dominant plane":
        known += (
            " No plane was fitted: nothing level holds enough of the poses' points (a wall, "
            "not a floor or a table, fills these photos)."
        )
    return InputError(
        f"no composite of {name!r} could be made: of {summary['tried']} view(s) tried, "
        f"{summary['no_support']} show nothing it can rest on, {summary['no_room']} have no "
        f"free place on their support and {summary['upscale']} would enlarge its picture too "
        f"much (more than {MAX_UPSCALE:g}x; by node: {_per_node(skips)}).{known} Photograph a "
        f"table or the floor it can stand on (or run 'real2sim build --poses' for fitted "
        f"planes), mark the surface it rests on in the capture manifest (supports:, see "
        f"docs/ingest.md),{hint} or name other --nodes."
    )


def _per_node(skips: Skips) -> str:
    """Each node's skipped views by reason, e.g. ``part_0: 8 no support, 2 upscale``."""
    by_node: dict[str, dict[str, int]] = {}
    for (node, _), reason in sorted(skips.views.items()):
        counts = by_node.setdefault(node, {})
        counts[reason] = counts.get(reason, 0) + 1
    parts = [
        f"{node[:40]}: " + ", ".join(f"{n} {reason}" for reason, n in sorted(counts.items()))
        for node, counts in by_node.items()
    ]
    shown = "; ".join(parts[:8])
    return shown + ("; ..." if len(parts) > 8 else "")


def _default_inputs(
    graph_document: Mapping[str, Any], detections: Mapping[str, Any]
) -> list[dict[str, Any]]:
    return [
        {
            "path": str(graph_document.get("revision") or "scene-graph"),
            "sha256": documents.sha256_json(dict(graph_document)),
            "kind": "scene-graph",
        },
        {
            "path": "detections",
            "sha256": documents.sha256_json(dict(detections)),
            "kind": "detections",
        },
    ]


def _cutout_inputs(cutouts: Sequence[Cutout]) -> list[dict[str, Any]]:
    """The files the object's pictures came from (the capture's own views are inputs already)."""
    return [
        {"path": c.source["path"], "sha256": c.source["sha256"], "kind": f"object-{c.kind}"}
        for c in cutouts
        if c.kind in ("cutout", "asset")
    ]


def _write_record(record_document: dict[str, Any], output_dir: Path, made: Dataset) -> Path:
    """Writes ``composites.json``, then removes what the run it replaces made and this one did
    not (the earlier record says what that was)."""
    record_path = output_dir / RECORD_NAME
    previous = previous_files(record_path)
    documents.write_document(record_document, record_path)
    made.files.append(record_path)
    remove_stale(output_dir, previous, made.files)
    return record_path


def _library_versions() -> dict[str, str]:
    import cv2
    import numpy as np

    return {"opencv": str(cv2.__version__), "numpy": str(np.__version__)}


def _record_fields(
    config: CompositeConfig, name: str, classes: Sequence[str], cutouts: Sequence[Cutout],
    made: Dataset,
) -> dict[str, Any]:  # fmt: skip
    """The fields of the composites document after its header, in the order they are written."""
    return {
        "object": name,
        "classes": list(classes),
        "label_names": [name],
        "supports": list(supports_for(name, config.supports)),
        "cutouts": [
            {
                "id": c.id,
                "kind": c.kind,
                "width": int(c.pixels.shape[1]),
                "height": int(c.pixels.shape[0]),
                **c.source,
            }
            for c in cutouts
        ],
        "dataset": {
            "images": "images",
            "labels": "labels",
            "data_yaml": DATA_YAML,
            "coco": COCO_NAME,
            "train": "train.txt",
            "val": "val.txt",
        },
        "composites": made.records,
    }


def _synthetic_graph(
    graph: Mapping[str, Any], name: str, records: Sequence[Mapping[str, Any]],
    output_dir: Path, images_dir: Path,
) -> dict[str, Any]:  # fmt: skip
    """A copy of ``graph`` whose nodes list the composites as views (``synthetic: true``),
    in place of any earlier composites of the same object."""
    copy = json.loads(json.dumps(graph))  # a deep copy of plain JSON data
    by_node: dict[str, list[dict[str, Any]]] = {}
    for record in records:
        by_node.setdefault(record["node"], []).append(
            {
                "path": f"synthetic/{name}/{Path(record['image']).name}",
                "sha256": record["sha256"],
                "working_copy": relative_path(output_dir / record["image"], images_dir),
                "width": record["width"],
                "height": record["height"],
                "scale": 1.0,
                "synthetic": True,
                "object": name,
                "box": record["box"],
                "source_view": record["view"]["path"],
            }
        )
    for node in copy["nodes"]:
        images = node.get("images") or []
        kept = [
            entry
            for entry in images
            if not (
                isinstance(entry, Mapping)
                and entry.get("synthetic")
                and entry.get("object") == name
            )
        ]
        added = by_node.get(str(node["id"]), [])
        if added or len(kept) != len(images):
            node["images"] = kept + added
    return copy


# --------------------------------------------------------------------------- the stage interface


@dataclass(frozen=True)
class CompositeStage:
    """Paste ``config.object`` into the graph's views (pipeline.Stage).

    Inputs: "graph"; "detections" (supports, obstacles, capture cutouts) and "poses" (focal
    lengths; with the workspace's COLMAP model, fitted planes) when the graph has them; "dom"
    (the nodes the object can be at) when there is one of the graph; "assets" (the object's
    picture folder) or "cutout" (a file) when given; "photos" (unkeyed: originals for
    ``resolution="original"``). Writes the images, labels and ``composites.json`` in the run's
    own folder,
    ``composites/<object>/<key>/`` (:meth:`run_folder`), so a run with other options never
    overwrites what an older revision records; returns the revision.
    """

    name: str = "composite"
    folder: str = "composites"

    def run_folder(self, config: CompositeConfig, out_dir: Path, key: str) -> Path:
        """``out_dir/<object>/<first 12 characters of the run's key>``."""
        return out_dir / object_id(config.object) / key[:RUN_KEY_LENGTH]

    def params(self, config: CompositeConfig, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        photos = inputs.get("photos")
        check_config(config, photos.path if photos is not None else None)
        return config_params(config)

    def run(
        self, config: CompositeConfig, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output:
        detections = inputs.get("detections")
        poses = inputs.get("poses")
        assets = inputs.get("assets")
        photos = inputs.get("photos")
        dom = inputs.get("dom")
        given = [inputs[role].entry() for role in ("graph", "detections", "dom") if role in inputs]
        workspace = out_dir.parents[2]  # out_dir is <workspace>/composites/<object>/<key>
        poses_document = poses.read() if poses is not None else None
        result = run(
            config,
            inputs["graph"].read(),
            detections.read() if detections is not None else None,
            images_dir=workspace / "images",
            output_dir=out_dir,
            assets_dir=assets.path if assets is not None else None,
            photos_dir=photos.path if photos is not None else None,
            poses=poses_document,
            inputs=given,
            progress=progress,
            model_dir=_model_dir(workspace, poses_document),
            dom=dom.read() if dom is not None else None,
        )
        return Output(
            {"scene-graph": result.graph_document},
            written={KIND: out_dir / RECORD_NAME},
            figures={
                "composites": len(result.composites.get("composites", [])),
                "skipped_views": len(result.composites.get("skipped", [])),
            },
            warnings=list(result.warnings),
            detail=f"labels in {out_dir.relative_to(workspace).as_posix()}",
        )


def _model_dir(workspace: Path, poses: Mapping[str, Any] | None) -> Path | None:
    """The COLMAP model a workspace's poses document was made from (``colmap/<model path>``)."""
    model = (poses or {}).get("model") or {}
    if not isinstance(model.get("path"), str):
        return None
    return workspace / "colmap" / model["path"]


COMPOSITE = CompositeStage()
