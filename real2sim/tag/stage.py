"""The tagging stage: run() -> TagResult (the tagged scene graph and the detections)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import InputError, ModelUnavailable, StageNotRun
from real2sim.photos import image_entries
from real2sim.pipeline import Inputs, Output, Progress
from real2sim.show.views import write_previews
from real2sim.tag.cache import _cache_key, _read_cache, _write_cache
from real2sim.tag.config import TagConfig, _check_config, result_params
from real2sim.tag.detector import _detect_all, _ultralytics_quiet
from real2sim.tag.images import _collect, _Image, _in_original
from real2sim.tag.model import import_ultralytics, model_format, model_sha256, resolve_model
from real2sim.tag.nodes import _tag_node


@dataclass(frozen=True)
class TagResult:
    """The documents a tagging run made, and how much work it did."""

    graph_document: dict[str, Any]
    """New scene-graph document (format real2sim/scene-graph): the input graph with node
    ``objects``, ``object_stats`` and, where the node had no room, ``room`` inferred."""
    detections: dict[str, Any]
    """The real2sim/detections document: the model, the parameters, every image's detections."""
    tagged: int
    """Images run through the model this time."""
    cached: int
    """Images answered from the cache."""
    warnings: tuple[str, ...]
    """Images that could not be tagged, ignored options, nodes without images."""
    previews: tuple[Path, ...] = field(default=())
    """Preview images written (when ``previews_dir`` was given)."""


def _ultralytics_version() -> str:
    import importlib.metadata  # here: importing it costs 25 ms that `real2sim --help` need not pay

    try:
        return importlib.metadata.version("ultralytics")
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _default_inputs(graph_document: Mapping[str, Any]) -> list[dict[str, Any]]:
    return [
        {
            "path": str(graph_document.get("revision") or "scene-graph"),
            "sha256": documents.sha256_json(dict(graph_document)),
            "kind": "scene-graph",
        }
    ]


def _look_up_cache(
    images: Sequence[_Image], cache_dir: Path
) -> tuple[dict[str, dict[str, Any]], dict[str, _Image]]:
    """(what the cache holds, what must go through the model), both by cache key; an image
    listed twice (the same photo at two nodes) is looked up and tagged once."""
    found: dict[str, dict[str, Any]] = {}
    todo: dict[str, _Image] = {}
    for image in images:
        if image.key in found or image.key in todo:
            continue
        entry = _read_cache(cache_dir, image.key)
        if entry is not None:
            found[image.key] = entry
        else:
            todo[image.key] = image
    return found, todo


def _tag_images(
    model_path: str,
    config: TagConfig,
    todo: Sequence[_Image],
    cache_dir: Path,
    found: dict[str, dict[str, Any]],
    warnings: list[str],
    progress: Callable[[int, int], None] | None,
) -> int:
    """Run the model over ``todo``, adding each result to ``found`` and the cache; returns how
    many images were tagged (an undecodable working copy becomes a warning)."""
    import_ultralytics()  # its import configures the logger _ultralytics_quiet takes over

    cached = len(found)
    total = cached + len(todo)
    tagged = unreadable = 0
    results = _detect_all(model_path, config, list(todo), warnings)
    # closing(): an error here (a full disk, Ctrl-C) stops and joins the threads at once.
    with _ultralytics_quiet(warnings), contextlib.closing(results):
        for image, result in results:
            if result is None:
                warnings.append(
                    f"node {image.node!r}: image {image.path}: working copy {image.file} could "
                    "not be decoded, so it was not tagged. Run 'real2sim ingest' again to "
                    "recreate it."
                )
                unreadable += 1
            else:
                _write_cache(cache_dir, image.key, image, result)
                found[image.key] = result
                tagged += 1
            if progress is not None:
                progress(cached + tagged + unreadable, total)
    return tagged


def _image_records(
    images: Sequence[_Image], found: Mapping[str, Mapping[str, Any]]
) -> tuple[list[dict[str, Any]], dict[str, list[list[dict[str, Any]]]]]:
    """The detections document's ``images`` entries, and each node's views' detections."""
    records: list[dict[str, Any]] = []
    views_of: dict[str, list[list[dict[str, Any]]]] = {}
    for image in images:
        if image.key not in found:
            continue
        width, height, detections = _in_original(image, found[image.key])
        working_width, working_height = found[image.key]["working_size"]
        records.append(
            {
                "path": image.path,
                "sha256": image.sha256,
                "node": image.node,
                "working_copy": image.working_copy,
                "width": width,
                "height": height,
                "working_width": working_width,
                "working_height": working_height,
                "detections": detections,
            }
        )
        views_of.setdefault(image.node, []).append(detections)
    return records, views_of


def document_params(config: TagConfig, params: Mapping[str, Any]) -> dict[str, Any]:
    """The documents' params (and the stage key): the detector's, plus ``accept_low`` only
    when set, so default runs keep their keys and bytes. Not the per-image cache key: the
    choice changes no detection."""
    return {**params, "accept_low": True} if config.accept_low else dict(params)


def _warn_unapplied_guesses(graph: Mapping[str, Any], warnings: list[str]) -> None:
    """One warning naming the nodes whose low-confidence room guess was not applied."""
    unapplied = [
        f"{node['id']} ({node['room_inferred']['room']}?)"
        for node in graph["nodes"]
        if node.get("room") is None and (node.get("room_inferred") or {}).get("low_confidence")
    ]
    if unapplied:
        shown = ", ".join(unapplied[:8]) + (
            f" and {len(unapplied) - 8} more" if len(unapplied) > 8 else ""
        )
        warnings.append(
            f"{len(unapplied)} node(s) have only a low-confidence room guess, not applied: "
            f"{shown}. Check them with 'real2sim info', give their rooms in a manifest (or "
            "folder names), or tag with --accept-low to apply the guesses."
        )


def _tagged_graph(
    graph: Mapping[str, Any],
    views_of: Mapping[str, list[list[dict[str, Any]]]],
    warnings: list[str],
    accept_low: bool = False,
) -> dict[str, Any]:
    """A copy of ``graph`` whose nodes carry what their views show (``accept_low``: apply
    low-confidence room guesses too)."""
    tagged = json.loads(json.dumps(graph))  # a deep copy of plain JSON data
    for node in tagged["nodes"]:
        node_id = str(node["id"])
        if node_id in views_of:
            _tag_node(node, views_of[node_id], accept_low=accept_low)
        elif not image_entries(node):
            warnings.append(f"node {node_id!r} has no images; its attributes are kept as they are.")
    return tagged


def run(
    config: TagConfig,
    graph_document: Mapping[str, Any],
    images_dir: Path,
    cache_dir: Path,
    previews_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    inputs: Sequence[Mapping[str, Any]] | None = None,
    use_cache: bool = True,
) -> TagResult:
    """Tag every image of ``graph_document``'s nodes and return the new documents.

    ``images_dir`` holds the working copies the nodes' ``images[].working_copy`` name (the
    workspace's ``images/``); ``cache_dir`` keeps one detection file per image and model.
    ``previews_dir``, when given, receives every image with its boxes drawn. ``progress(done,
    total)`` is called as images complete. ``inputs`` are the ``inputs`` entries describing the
    graph document (its file and sha256); by default, its revision and content hash. The model
    file is added to them. ``use_cache=False`` runs the model on every image (``--force``);
    the cache is refreshed with what it finds.

    Raises ModelUnavailable (no model), InputError (bad option, unknown class, no working copy
    at all) and DocumentError (not a scene graph).
    """
    graph_document = documents.load_document(
        graph_document, source="the graph to tag", expected="scene-graph"
    )
    _check_config(config)
    cache_dir, images_dir = Path(cache_dir), Path(images_dir)
    model_path = resolve_model(config.model)
    model = {
        "name": Path(model_path).name,
        "sha256": model_sha256(model_path, cache_dir),
        "format": model_format(model_path),
    }
    params = result_params(config, model["name"], model["sha256"])
    warnings: list[str] = []
    images, listed = _collect(graph_document["graph"], images_dir, warnings)
    if listed and not images:
        raise InputError(
            f"{images_dir}: none of the {listed} images of the graph has its working copy here. "
            "Pass the folder the images' 'working_copy' paths are relative to (the workspace's "
            "images/), or run 'real2sim ingest' again."
        )
    images = [dataclasses.replace(image, key=_cache_key(image, params)) for image in images]

    if use_cache:
        found, todo = _look_up_cache(images, cache_dir)
    else:
        found, todo = {}, {image.key: image for image in images}
    cached = len(found)
    if progress is not None:
        progress(cached, cached + len(todo))
    tagged = 0
    if todo:
        tagged = _tag_images(
            model_path, config, list(todo.values()), cache_dir, found, warnings, progress
        )
    records, views_of = _image_records(images, found)
    graph = _tagged_graph(graph_document["graph"], views_of, warnings, config.accept_low)
    _warn_unapplied_guesses(graph, warnings)
    params = document_params(config, params)

    producer_info = documents.producer(ultralytics=_ultralytics_version())
    all_inputs = [
        dict(entry) for entry in (inputs if inputs is not None else _default_inputs(graph_document))
    ]
    all_inputs.append({"path": model_path, "sha256": model["sha256"], "kind": "model"})
    detections_document = documents.new_document(
        "detections",
        params=params,
        inputs=all_inputs,
        producer_info=producer_info,
        model=model,
        images=records,
    )
    new_graph = documents.new_document(
        "scene-graph", params=params, inputs=all_inputs, producer_info=producer_info, graph=graph
    )
    previews: list[Path] = []
    if previews_dir is not None:
        previews = write_previews(detections_document, images_dir, Path(previews_dir))
    return TagResult(
        graph_document=new_graph,
        detections=detections_document,
        tagged=tagged,
        cached=cached,
        warnings=tuple(warnings),
        previews=tuple(previews),
    )


# --------------------------------------------------------------------------- the stage interface


@dataclass(frozen=True)
class TagStage:
    """The scene graph's views -> per-image detections, node objects, inferred rooms
    (pipeline.Stage).

    Input: "graph" (the parent revision). The key holds the model's sha256 and every detector
    parameter, so a known key returns the recorded revision without loading ultralytics.
    Per-image results are cached below ``out_dir`` (``tag/cache``). Without weights it raises
    ModelUnavailable when ``required``, else StageNotRun("skipped"): the graph goes on untagged.
    """

    name: str = "tag"
    folder: str = "tag"
    required: bool = True
    fresh: bool = False
    """Run the model on every image, not only those the per-image cache lacks (--force)."""

    def params(self, config: TagConfig, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        _check_config(config)
        try:
            model = resolve_model(config.model)
            digest = model_sha256(model, out_dir / "cache")
            return document_params(config, result_params(config, Path(model).name, digest))
        except ModelUnavailable as problem:
            if self.required:
                raise
            raise StageNotRun(
                f"tagging skipped: {problem}",
                "skipped",
                "no detector (see the warning above); the DOM is made untagged",
            ) from None

    def figures_when_unchanged(self, figures: dict[str, Any]) -> dict[str, Any]:
        return {**figures, "tagged": 0, "cached": figures["images"]}

    def run(
        self, config: TagConfig, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output:
        graph = inputs["graph"]
        result = run(
            config,
            graph.read(),
            images_dir=out_dir.parent / "images",
            cache_dir=out_dir / "cache",
            previews_dir=None,
            progress=progress,
            inputs=[graph.entry()],
            use_cache=not self.fresh,
        )
        nodes = result.graph_document["graph"]["nodes"]
        figures = {
            "images": len(result.detections["images"]),
            "tagged": result.tagged,
            "cached": result.cached,
            "nodes with objects": sum(1 for node in nodes if node.get("objects")),
            "rooms inferred": sum(1 for node in nodes if node.get("room_source") == "inferred"),
        }
        return Output(
            {"detections": result.detections, "scene-graph": result.graph_document},
            figures=figures,
            warnings=list(result.warnings),
        )
