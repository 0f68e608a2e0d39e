"""The DOM's first-person views: a node's real photo with the portable objects the DOM puts there
at time t composited in (``real2sim render``), and what the detector sees in them.

Every object's composite over every view of a node (its *layer*: placed on a support clear of
the objects before it, sized, colour, blur and noise matched, see :mod:`real2sim.composite`)
is made once and cached in the workspace (``renders/layers/``); a view at t pastes the layers
of the objects there, so several objects never overlap and the same DOM, t and node give the
same bytes. See docs/render.md.

- :mod:`~real2sim.render.config`: ``RenderConfig`` and its checks
- :mod:`~real2sim.render.sources`: the DOM, its workspace revision, views, objects' pictures
- :mod:`~real2sim.render.layers`: the per-(node, object, view) layer cache
- :mod:`~real2sim.render.frames`: a frame, the sheet, GIF and MP4
- :mod:`~real2sim.render.stage`: :func:`render`
- :mod:`~real2sim.render.perception`: :func:`redetections`, the detector on each composite
"""

from __future__ import annotations

from real2sim.render.config import MAX_FRAMES, MAX_GIF_WIDTH, RenderConfig, check_render_config
from real2sim.render.layers import LAYERS_DIRNAME, CachedLayer, LayerCache
from real2sim.render.perception import MATCH_IOU, PERCEPTION_DIRNAME, Seen, redetections
from real2sim.render.sources import ObjectSource, Sources, object_places, read_sources
from real2sim.render.stage import RenderResult, render

__all__ = [
    "LAYERS_DIRNAME",
    "MATCH_IOU",
    "MAX_FRAMES",
    "MAX_GIF_WIDTH",
    "PERCEPTION_DIRNAME",
    "CachedLayer",
    "LayerCache",
    "ObjectSource",
    "RenderConfig",
    "RenderResult",
    "Seen",
    "Sources",
    "check_render_config",
    "object_places",
    "read_sources",
    "redetections",
    "render",
]
