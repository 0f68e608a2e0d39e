"""What ``real2sim render`` is asked to draw: its frozen configuration, checked before any work."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim.errors import InputError

MAX_GIF_WIDTH = 640
"""GIF and MP4 frames are scaled down to at most this width (a GIF of full photos is huge)."""
MAX_FRAMES = 1000
"""An animation has at most this many frames."""


@dataclass(frozen=True)
class RenderConfig:
    """What ``real2sim render`` was asked to draw."""

    output: Path
    """The file to write: an image (.jpg, .png) for one view or --sheet, .gif or .mp4 for an
    animation."""
    episode: int = 1
    """The DOM episode (1..E)."""
    t: int = 1
    """The timestep (1..T) of a view or a sheet."""
    node: str | None = None
    """The node whose view is drawn (a view, an animation of that node over t = 1..T)."""
    sheet: bool = False
    """Draw every node at t, one tile each, captioned with the objects there."""
    animate: bool = False
    """Draw the node (or the agent of --results/--record) at t = 1..T into a GIF or MP4."""
    results: Path | None = None
    """An evaluate results document (made with --trajectories): the agent's path is drawn."""
    record: int | None = None
    """The index (from 0) of the results' record whose trajectory is drawn."""
    objects: tuple[str, ...] | None = None
    """The DOM objects to draw; None: all of them (each needs a picture: see composite)."""
    fps: float = 2.0
    """Frames per second of an animation."""


def check_render_config(config: RenderConfig, dom: Mapping[str, Any]) -> None:
    """Refuse options that do not fit together or do not fit ``dom``, before any work."""
    episodes, steps = len(dom["episodes"]), int(dom["steps"])
    node_ids = [str(node["id"]) for node in dom["graph"]["nodes"]]
    if not 1 <= config.episode <= episodes:
        raise InputError(f"--episode {config.episode}: the DOM has episodes 1 to {episodes}.")
    if not 1 <= config.t <= steps:
        raise InputError(f"--t {config.t}: the DOM has timesteps 1 to {steps}.")
    if config.node is not None and config.node not in node_ids:
        shown = config.node if len(config.node) <= 200 else config.node[:200] + "..."
        raise InputError(
            f"--node {shown!r} is not a node of the DOM (nodes: {', '.join(node_ids[:40])})."
        )
    suffix = config.output.suffix.lower()
    if config.animate != (suffix in (".gif", ".mp4")):
        raise InputError(
            f"-o {config.output.name}: an animation (--gif, --mp4) is written to a .gif or .mp4 "
            "file, a view or --sheet to an image (.jpg, .png)."
        )
    if config.sheet and (config.animate or config.results is not None):
        raise InputError("--sheet draws every node at one t; leave out --gif/--mp4/--results.")
    if (config.results is None) != (config.record is None):
        raise InputError("--results and --record go together: the record's trajectory is drawn.")
    if config.results is not None and not config.animate:
        raise InputError("--results draws an agent over t = 1..T: add --gif or --mp4.")
    if not config.sheet and config.results is None and config.node is None:
        raise InputError("render: name the node to draw (--node N), or give --sheet.")
    if not 0.1 <= float(config.fps) <= 60:
        raise InputError(f"--fps must be from 0.1 to 60, got {config.fps}.")
