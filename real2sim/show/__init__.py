"""Every drawing real2sim makes, and the one deterministic save they share.

- :mod:`real2sim.show.graph`: a scene graph or a DOM at one (episode, timestep) (``real2sim show``)
- :mod:`real2sim.show.save`: image formats, figure size, the byte-identical atomic save
"""

from __future__ import annotations

from real2sim.show.graph import (
    LABEL_NAMES,
    NO_ROOM_COLOUR,
    NODE_ID_MAX_LENGTH,
    NODE_ID_MAX_NODES,
    ROOM_COLOURS,
    UP_AXIS_PLANES,
    Positions,
    draw,
    label_text,
    node_positions,
    objects_at,
)
from real2sim.show.save import DPI, FIGURE_SIZE, IMAGE_FORMATS, image_format_of, save_figure

__all__ = [
    "DPI",
    "FIGURE_SIZE",
    "IMAGE_FORMATS",
    "LABEL_NAMES",
    "NODE_ID_MAX_LENGTH",
    "NODE_ID_MAX_NODES",
    "NO_ROOM_COLOUR",
    "ROOM_COLOURS",
    "UP_AXIS_PLANES",
    "Positions",
    "draw",
    "image_format_of",
    "label_text",
    "node_positions",
    "objects_at",
    "save_figure",
]
