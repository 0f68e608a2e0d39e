"""The per-(node, object, view) composites a render is built from, cached in the workspace:
each object's layer over a view, placed clear of the objects before it, made once."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.composite.compose import placement_record, seeded_rng
from real2sim.composite.config import config_params
from real2sim.composite.layers import Layer, make_layer
from real2sim.composite.placement import Placement
from real2sim.composite.views import View, load_view
from real2sim.imaging import slug, write_image, write_text
from real2sim.render.sources import Sources

if TYPE_CHECKING:
    pass

LAYERS_DIRNAME = "renders/layers"
"""Where in a workspace the layers are cached: ``renders/layers/<node>/<key>.{json,png}``."""
LAYER_VERSION = 1
"""Part of every layer's key: a change of how layers are made makes new ones."""


@dataclass
class CachedLayer:
    """One object's layer over one view, as stored: what ``apply_layer`` needs and its record."""

    layer: Layer
    record: dict[str, Any]


class LayerCache:
    """Layers of the objects ``sources`` holds, made on first use and kept on disk."""

    def __init__(self, sources: Sources, places: dict[str, list[str]]) -> None:
        self.sources = sources
        self.places = places
        """For each node, the objects the DOM ever puts there, in DOM order."""
        self.folder = sources.workspace.root / LAYERS_DIRNAME
        self.made = 0
        """Layers made (not found in the cache) by this render."""
        self._memo: dict[tuple[str, str], dict[str, CachedLayer | None]] = {}

    def layers(self, view: View) -> dict[str, CachedLayer | None]:
        """Every object the DOM puts at the view's node, each as its layer over the view (None
        where it has no place there), each placed clear of the ones before it."""
        key = (view.node, view.path)
        if key not in self._memo:
            self._memo[key] = self._layers(view)
        return self._memo[key]

    def _layers(self, view: View) -> dict[str, CachedLayer | None]:
        found: dict[str, CachedLayer | None] = {}
        taken: list[list[int]] = []
        for name in self.places.get(view.node, []):
            cached = self._one(view, name, taken)
            found[name] = cached
            if cached is not None:
                taken.append(list(cached.layer.box))
        return found

    def _one(self, view: View, name: str, taken: list[list[int]]) -> CachedLayer | None:
        source = self.sources.objects[name]
        key = _layer_key(self.sources, view, name, taken)
        base = self.folder / slug(view.node) / key
        if not base.with_suffix(".json").is_file():
            self._make(view, name, taken, base)
            self.made += 1
        stored = json.loads(base.with_suffix(".json").read_text(encoding="utf-8"))
        if stored.get("failed"):
            return None
        layer = _read_layer(base, stored)
        if layer is None:  # its pictures are damaged or gone: made again
            base.with_suffix(".json").unlink()
            return self._one(view, name, taken)
        layer_record = {**stored["record"], "object": name, "node": view.node}
        layer_record["source"] = {**layer_record["source"], "record": source.record}
        return CachedLayer(layer, layer_record)

    def _make(self, view: View, name: str, taken: list[list[int]], base: Path) -> None:
        """Makes the layer of ``name`` over ``view`` and writes it (or why it failed)."""
        sources = self.sources
        source = sources.objects[name]
        config = source.setting.config
        canvas = load_view(
            view, sources.canvas_config, sources.images_dir, sources.photos_dir, sources.warnings
        )
        if canvas is None:
            write_text(base.with_suffix(".json"), json.dumps({"failed": "unreadable"}) + "\n")
            return
        rng = seeded_rng(config.seed, name, view.node, "render", view.path)
        cutout = source.cutouts[int(rng.integers(0, len(source.cutouts)))]
        made = make_layer(canvas, cutout, view, source.setting, rng, avoid=taken)
        if isinstance(made, str):
            write_text(base.with_suffix(".json"), json.dumps({"failed": made}) + "\n")
            return
        _write_layer(base, made, view, cutout.kind, cutout.id, canvas.shape)


def _layer_key(sources: Sources, view: View, name: str, taken: list[list[int]]) -> str:
    """What decides a layer: the view's photo, the object's settings and pictures, the scene,
    the places taken before it."""
    source = sources.objects[name]
    parts = {
        "version": LAYER_VERSION,
        "view": [view.node, view.path, view.sha256],
        "object": name,
        "params": config_params(source.setting.config),
        "cutouts": [[c.id, c.source.get("sha256")] for c in source.cutouts],
        "scene": None if sources.scene is None else sources.scene.record(),
        "taken": taken,
    }
    return documents.sha256_json(json.loads(json.dumps(parts)))[:20]


def _write_layer(
    base: Path, layer: Layer, view: View, kind: str, cutout_id: str, shape: tuple[int, ...]
) -> None:
    """The layer as files: ``<key>.png`` (colour and alpha), ``<key>.shadow.png`` and
    ``<key>.json`` (boxes and the record), the JSON last so a half-written layer is remade."""
    import numpy as np

    alpha = np.clip(np.rint(layer.alpha * 255), 0, 255).astype(np.uint8)
    write_image(base.with_suffix(".png"), np.dstack([layer.colour, alpha]))
    shadow_region = None
    if layer.shadow is not None:
        region, mask = layer.shadow
        shadow_region = list(region)
        quantised = np.clip(np.rint(mask * 255), 0, 255).astype(np.uint8)
        write_image(base.with_name(base.name + ".shadow.png"), quantised)
    record = {
        "view": {"path": view.path, "sha256": view.sha256, "read_from": view.read_from},
        "width": int(shape[1]),
        "height": int(shape[0]),
        "box": layer.tight,
        "source": {"kind": kind, "id": cutout_id},
        "placement": placement_record(layer),
        "scale_factor": layer.scale_factor,
        "look": layer.look,
        "plausibility": layer.plausibility,
    }
    stored = {"box": list(layer.box), "shadow": shadow_region, "record": record}
    write_text(base.with_suffix(".json"), json.dumps(stored, indent=1) + "\n")


def _read_layer(base: Path, stored: dict[str, Any]) -> Layer | None:
    """A stored layer, read back exactly as every render uses it; None when its pictures
    cannot be read."""
    import cv2
    import numpy as np

    pixels = cv2.imread(str(base.with_suffix(".png")), cv2.IMREAD_UNCHANGED)
    mask = cv2.imread(str(base.with_name(base.name + ".shadow.png")), cv2.IMREAD_GRAYSCALE)
    if pixels is None or (stored.get("shadow") is not None and mask is None):
        return None
    shadow = None
    if stored.get("shadow") is not None and mask is not None:
        region = tuple(int(v) for v in stored["shadow"])
        shadow = ((region[0], region[1], region[2], region[3]), mask.astype(np.float32) / 255.0)
    record = stored["record"]
    placement = record["placement"]
    return Layer(
        box=(stored["box"][0], stored["box"][1], stored["box"][2], stored["box"][3]),
        colour=np.ascontiguousarray(pixels[:, :, :3]),
        alpha=pixels[:, :, 3].astype(np.float32) / 255.0,
        shadow=shadow,
        tight=list(record["box"]),
        placement=Placement(
            box=(stored["box"][0], stored["box"][1], stored["box"][2], stored["box"][3]),
            support=placement["support"],
            size_from=placement["size_from"],
            pixels_per_metre=placement["pixels_per_metre"],
            size=int(placement["size"]),
            depth=placement["depth"],
        ),
        angle=float(placement["rotation"]),
        flip=bool(placement["flipped"]),
        scale_factor=float(record["scale_factor"]),
        look=record["look"],
        plausibility=float(record["plausibility"]),
    )
