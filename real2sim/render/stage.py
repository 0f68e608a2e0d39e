"""``real2sim render``: one view, a sheet of every node, or an animation of a DOM, written to
one file from cached per-(node, object, view) composites."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import InputError
from real2sim.imaging import write_image
from real2sim.render.config import MAX_FRAMES, RenderConfig, check_render_config
from real2sim.render.frames import (
    Frame,
    animation_frames,
    frame,
    objects_at,
    write_gif,
    write_mp4,
    write_sheet,
)
from real2sim.render.layers import LayerCache
from real2sim.render.sources import object_places, read_sources
from real2sim.workspace import Workspace


@dataclass
class RenderResult:
    """What a render drew."""

    output: Path
    frames: list[dict[str, Any]]
    """Per frame: node, t, the photo, the objects pasted (object, box, ...), those missing."""
    layers_made: int
    """Per-(node, object, view) composites made now (0 when all came from the cache)."""
    warnings: list[str] = field(default_factory=list)


def render(config: RenderConfig, dom_path: Path, workspace: Workspace) -> RenderResult:
    """Draws what ``config`` asks of the DOM at ``dom_path`` (made in ``workspace``) to
    ``config.output``. Raises InputError for options that do not fit the DOM, a DOM not of
    this workspace, and objects without a picture."""
    dom = documents.read_document(dom_path, expected="dom")
    check_render_config(config, dom)
    trajectory = _trajectory(config, dom) if config.results is not None else None
    sources = read_sources(workspace, dom_path, config.objects)
    cache = LayerCache(sources, object_places(sources.dom, list(sources.objects)))
    episode = config.episode if trajectory is None else trajectory[0]
    if config.sheet:
        frames = [
            frame(sources, cache, node, config.t, objects_at(sources, episode, config.t, node))
            for node in sources.views
        ]
        header = f"episode {episode}, t={config.t}: {len(frames)} nodes"
        write_sheet(frames, config.output, header)
    elif config.animate:
        nodes = trajectory[1] if trajectory is not None else [config.node] * int(dom["steps"])
        frames = [
            frame(sources, cache, str(node), t, objects_at(sources, episode, t, str(node)))
            for t, node in enumerate(nodes[:MAX_FRAMES], start=1)
        ]
        pictures = animation_frames(frames)
        writer = write_mp4 if config.output.suffix.lower() == ".mp4" else write_gif
        writer(pictures, config.output, config.fps)
    else:
        assert config.node is not None
        present = objects_at(sources, episode, config.t, config.node)
        frames = [frame(sources, cache, config.node, config.t, present)]
        write_image(config.output, frames[0].image)
    warnings = list(dict.fromkeys(sources.warnings + _missing_warnings(frames)))
    return RenderResult(config.output, [f.record() for f in frames], cache.made, warnings)


def _missing_warnings(frames: Sequence[Frame]) -> list[str]:
    return [
        f"t={made.t} node {made.node!r}: no view has room for {', '.join(made.missing)} beside "
        "the other objects there; drawn without."
        for made in frames
        if made.missing
    ]


def _trajectory(config: RenderConfig, dom: Mapping[str, Any]) -> tuple[int, list[str]]:
    """(episode, node at each t) of the results record ``config.record``, checked against
    the DOM it must have been evaluated on."""
    from real2sim.evaluate.task import dom_content_sha256

    assert config.results is not None and config.record is not None
    results = documents.read_document(config.results, expected="results")
    records = results.get("records") or []
    if not 0 <= config.record < len(records):
        raise InputError(
            f"--record {config.record}: {config.results} has records 0 to {len(records) - 1}."
        )
    record = records[config.record]
    path = record.get("trajectory")
    if not path:
        raise InputError(
            f"{config.results}: record {config.record} has no trajectory; run 'real2sim "
            "evaluate --trajectories' to keep them."
        )
    graphs = results.get("graphs") or []
    graph = graphs[int(record.get("graph", 0))] if graphs else {}
    expected = (graph.get("doms") or {}).get(record.get("scenario"))
    if expected is not None and expected != dom_content_sha256(dom):
        raise InputError(
            f"{config.results}: record {config.record} was evaluated on another "
            f"{record.get('scenario')} DOM than this one; give the DOM it names."
        )
    return int(record["episode"]), [str(node) for node in path]
