"""One pasted object as a layer over one view: where it rests, its size, its look (colour, blur,
noise, feathered edge, contact shadow), and how a layer is put onto a picture."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from real2sim.composite.appearance import (
    blend,
    darken,
    feather,
    lab_stats,
    match_colour,
    shadow_mask,
)
from real2sim.composite.config import CompositeConfig
from real2sim.composite.cutouts import Cutout
from real2sim.composite.look import (
    Look,
    add_noise,
    blur_picture,
    cutout_look,
    extra_blur,
    view_look,
)
from real2sim.composite.placement import (
    MIN_OBJECT_PIXELS,
    Box,
    Placement,
    Support,
    choose_supports,
    detection_record,
    object_size,
    obstacles,
    off_support_plane,
    place_on_box,
    place_on_plane,
    real_size,
    support_depth,
    support_depths,
)
from real2sim.composite.planes import fit_view_plane, level_plane
from real2sim.composite.scene import Scene
from real2sim.composite.transform import transform
from real2sim.composite.views import View

if TYPE_CHECKING:
    import numpy as np

UPSCALE_WARNING = 2.0
"""A cutout enlarged more than this many times is pasted with a warning (it looks soft)."""
MAX_UPSCALE = 4.0
"""A paste that would enlarge its cutout more than this many times is not made."""
_LARGEST_SHARE = 0.6  # an object's side is at most this share of the view's longest side


@dataclass(frozen=True)
class Setting:
    """What every paste of one run shares."""

    config: CompositeConfig
    name: str
    """The object id."""
    preferences: tuple[str, ...]
    """Its support classes, best first."""
    poses: Mapping[str, Any] | None = None
    scene: Scene | None = None
    """The views' cameras and points, for fitted planes and sizes from depth."""
    anywhere: bool = False
    """The lower part of the image where a view has no support."""


@dataclass
class Layer:
    """One object ready to go onto one view: its pixels, alpha and shadow, and how they came."""

    box: Box
    """Where ``colour`` and ``alpha`` go in the view (x1, y1, x2, y2, exclusive ends)."""
    colour: np.ndarray
    """BGR uint8, the box's size: the object, colour matched, blurred and noised."""
    alpha: np.ndarray
    """float32 0..1, the box's size: the feathered alpha."""
    shadow: tuple[Box, np.ndarray] | None
    """The contact shadow: the region it darkens and by how much (0..1)."""
    tight: list[int]
    """The object's box where its alpha is at least one half (view pixels)."""
    placement: Placement
    angle: float
    flip: bool
    scale_factor: float
    """How many times the cutout was enlarged (below 1: shrunk)."""
    look: dict[str, Any]
    """The view's and the cutout's blur and noise, and what was added to match."""
    plausibility: float


def make_layer(
    canvas: np.ndarray, cutout: Cutout, view: View, setting: Setting,
    rng: np.random.Generator, avoid: Sequence[Sequence[float]] = (),
) -> Layer | str:  # fmt: skip
    """``cutout`` made into a layer over ``canvas`` (the view's pixels), or why not: "no
    support" (the view shows nothing it can rest on), "upscale" (only by enlarging the cutout
    past MAX_UPSCALE) or "no room" (every place is covered or off its surface). ``avoid``
    holds boxes it must stay clear of (objects already on the view)."""
    config = setting.config
    plane, camera = _view_plane(view, setting)
    supports = choose_supports(view, setting.preferences, plane, camera, setting.anywhere)
    angle = float(rng.uniform(-config.rotation, config.rotation))
    flip = bool(rng.integers(0, 2))
    if not supports:
        return "no support"
    target = _view_look(view, canvas)
    reasons = []
    for support in supports:
        placed = _place(canvas, cutout, view, support, setting, target, (angle, flip), rng, avoid)
        if isinstance(placed, str):
            reasons.append(placed)
            continue
        placement, picture, factor = placed
        own = cutout_look(picture, cutout.look, factor)
        layer = _finish(canvas, cutout, picture, placement, setting, target, own, rng)
        if layer is None:
            reasons.append("no room")
            continue
        layer.angle, layer.flip, layer.scale_factor = angle, flip, round(factor, 3)
        layer.plausibility = plausibility(cutout, placement, factor)
        return layer
    return "upscale" if reasons and all(r == "upscale" for r in reasons) else "no room"


def _view_plane(view: View, setting: Setting) -> tuple[Any, Any]:
    """The view's fitted plane and camera (fitted once per view), or (None, None)."""
    scene = setting.scene
    if scene is None or view.path not in scene.cameras:
        return None, None
    if not view.plane_fitted:
        view.plane = fit_view_plane(scene, view.path, view.sha256)
        view.plane_fitted = True
    return view.plane, scene.cameras[view.path]


def _view_look(view: View, canvas: np.ndarray) -> Look | None:
    if view.look is None:
        view.look = view_look(canvas)
    return view.look


class _Pictures:
    """The cutout transformed (flipped, rotated, scaled) and blurred to the view's blur, one
    per size asked for; None for a size that enlarges the cutout past MAX_UPSCALE."""

    def __init__(self, cutout: Cutout, target: Look | None, pose: tuple[float, bool]) -> None:
        self.cutout, self.target, self.pose = cutout, target, pose
        self.longest = max(cutout.pixels.shape[:2])
        self.made: dict[int, np.ndarray] = {}
        self.refused = False
        """Whether a size was refused for enlarging the cutout too much."""

    def __call__(self, side: int) -> np.ndarray | None:
        if side / self.longest > MAX_UPSCALE:
            self.refused = True
            return None
        if side not in self.made:
            picture = transform(self.cutout.pixels, side, *self.pose)
            if self.target is not None:
                own = cutout_look(picture, self.cutout.look, side / self.longest)
                picture = blur_picture(picture, extra_blur(self.target, own))
            self.made[side] = picture
        return self.made[side]


def _place(
    canvas: np.ndarray, cutout: Cutout, view: View, support: Support, setting: Setting,
    target: Look | None, pose: tuple[float, bool], rng: np.random.Generator,
    avoid: Sequence[Sequence[float]],
) -> tuple[Placement, np.ndarray, float] | str:  # fmt: skip
    """The placement on ``support``, the picture pasted there and its enlargement; or why
    there is none ("upscale", "no room")."""
    shape = canvas.shape[0], canvas.shape[1]
    blocked = obstacles(view, shape, support, avoid)
    pictures = _Pictures(cutout, target, pose)
    if support.kind == "plane":
        placed = _place_on_plane(view, support, setting, cutout, shape, blocked, rng, pictures)
    else:
        placed = _place_on_box(view, support, setting, cutout, shape, blocked, rng, pictures)
    if placed is None:
        return "upscale" if pictures.refused else "no room"
    return placed


def _place_on_box(
    view: View, support: Support, setting: Setting, cutout: Cutout, shape: tuple[int, int],
    blocked: Sequence[Sequence[float]], rng: np.random.Generator, pictures: _Pictures,
) -> tuple[Placement, np.ndarray, float] | None:  # fmt: skip
    """A placement on a detected support (or the lower part), sized by the depth of the
    points seen on the support (poses with a known scale), else by the support's width (or
    the capture, the focal length, the nominal camera); a second try 20% smaller."""
    detection = support.detection
    distance = _support_distance(view, detection, setting)
    if distance is not None:
        camera = setting.scene.cameras[view.path]  # type: ignore[union-attr]  # has a distance
        per_metre = camera.focal * shape[1] / camera.width / distance
        jitter = float(rng.uniform(0.9, 1.1))
        metres = real_size(setting.config, setting.name)
        size, size_from = max(MIN_OBJECT_PIXELS, round(metres * per_metre * jitter)), "focal"
        ppm: float | None = per_metre
    else:
        size, size_from, ppm = object_size(
            setting.config, setting.name, cutout, view, detection, shape[1], setting.poses, rng
        )
    size = min(size, round(_LARGEST_SHARE * max(shape)))
    refused = _plane_test(view, setting, detection, shape)
    for shrink in (1.0, 0.8):
        side = max(MIN_OBJECT_PIXELS, round(size * shrink))
        picture = pictures(side)
        if picture is None:
            return None
        box = place_on_box(picture, view, support, shape, blocked, rng, refused)
        if box is not None:
            record = None if detection is None else detection_record(detection, view, shape)
            ppm_value = None if ppm is None else round(ppm, 3)
            placement = Placement(box, record, size_from, ppm_value, side, distance)
            return placement, picture, side / pictures.longest
    return None


def _plane_test(
    view: View, setting: Setting, detection: Mapping[str, Any] | None, shape: tuple[int, int]
) -> Callable[[Box], bool] | None:
    """With poses and a plane in the view: whether a box on the detected support is off the
    plane that is the support's top (see placement.off_support_plane); else None."""
    plane, camera = _view_plane(view, setting)
    if plane is None and camera is not None and setting.scene is not None:
        plane = level_plane(setting.scene, view.path)
    if plane is None or camera is None or detection is None:
        return None
    scale = shape[1] / camera.width
    sx, sy = shape[1] / view.width, shape[0] / view.height
    x1, y1, x2, y2 = (float(v) for v in detection["box"])
    depths = support_depths(camera, scale, (x1 * sx, y1 * sy, x2 * sx, y2 * sy))
    if depths is None:
        return None
    return lambda box: off_support_plane(box, plane, camera, scale, depths)


def _support_distance(
    view: View, detection: Mapping[str, Any] | None, setting: Setting
) -> float | None:
    """Metres to a detected support, from the points the view sees in its box (poses with a
    known scale), rounded to mm; None without."""
    scene = setting.scene
    if detection is None or scene is None or scene.metres_per_unit is None:
        return None
    camera = scene.cameras.get(view.path)
    depth = None if camera is None else support_depth(camera, detection, view)
    return None if depth is None else round(depth * scene.metres_per_unit, 3)


def _place_on_plane(
    view: View, support: Support, setting: Setting, cutout: Cutout, shape: tuple[int, int],
    blocked: Sequence[Sequence[float]], rng: np.random.Generator, pictures: _Pictures,
) -> tuple[Placement, np.ndarray, float] | None:  # fmt: skip
    """A placement on the view's fitted plane, sized by the depth of its base (with a known
    scale; else as without a support)."""
    scene, camera, plane = setting.scene, support.camera, support.plane
    assert scene is not None and camera is not None and plane is not None
    metres = real_size(setting.config, setting.name)
    scale = shape[1] / camera.width
    jitter = float(rng.uniform(0.9, 1.1))
    fallback, size_from, _ = object_size(
        setting.config, setting.name, cutout, view, None, shape[1], setting.poses, rng
    )
    per_metre = scene.metres_per_unit

    def side_at(depth: float) -> int:
        if per_metre is None:
            side = fallback
        else:
            side = round(jitter * camera.focal * scale * metres / (depth * per_metre))
        return max(MIN_OBJECT_PIXELS, min(side, round(_LARGEST_SHARE * max(shape))))

    placed = place_on_plane(pictures, side_at, view, support, shape, blocked, rng)
    if placed is None:
        return None
    box, depth, picture = placed
    side = side_at(depth)
    metres_away = None if per_metre is None else round(depth * per_metre, 3)
    ppm = None if per_metre is None else round(camera.focal * scale / (depth * per_metre), 3)
    placement = Placement(
        box=box,
        support=plane.record(per_metre),
        size_from="focal" if per_metre is not None else size_from,
        pixels_per_metre=ppm,
        size=side,
        depth=metres_away,
    )
    return placement, picture, side / pictures.longest


def _finish(
    canvas: np.ndarray, cutout: Cutout, picture: np.ndarray, placement: Placement,
    setting: Setting, target: Look | None, own: Look, rng: np.random.Generator,
) -> Layer | None:  # fmt: skip
    """The layer of ``picture`` at ``placement``: colour matched to the canvas around it,
    noised to the view's noise, its alpha feathered, its contact shadow (the caller sets its
    pose, enlargement and plausibility). None when nothing of it is more than half opaque."""
    import numpy as np

    config = setting.config
    height, width = canvas.shape[:2]
    x1, y1, x2, y2 = placement.box
    alpha = picture[:, :, 3]
    soft = feather(alpha, max(x2 - x1, y2 - y1))
    pad = max(x2 - x1, y2 - y1)
    region = canvas[
        max(0, y1 - pad) : min(height, y2 + pad), max(0, x1 - pad) : min(width, x2 + pad)
    ]
    inside = alpha > 127
    reference = cutout.context or lab_stats(picture[:, :, :3], inside)
    colour = match_colour(
        np.ascontiguousarray(picture[:, :, :3]), inside, lab_stats(region), reference,
        float(config.colour_match),
    )  # fmt: skip
    noise_added = 0.0
    if target is not None:
        colour, noise_added = add_noise(colour, target, own, rng)
    ys, xs = np.nonzero(soft >= 0.5)
    if len(xs) == 0:
        return None
    tight = [x1 + int(xs.min()), y1 + int(ys.min()), x1 + int(xs.max()) + 1, y1 + int(ys.max()) + 1]
    look = {
        "view": None if target is None else target.record(),
        "cutout": own.record(),
        "blur_added": [0.0, 0.0]
        if target is None
        else [round(v, 3) for v in extra_blur(target, own)],
        "noise_added": round(noise_added, 3),
        "colour_match": float(config.colour_match),
    }
    shadow = shadow_mask(alpha, placement.box, canvas.shape) if config.shadow else None
    return Layer(
        box=placement.box, colour=colour, alpha=soft, shadow=shadow, tight=tight,
        placement=placement, angle=0.0, flip=False, scale_factor=1.0, look=look,
        plausibility=0.0,
    )  # fmt: skip


def apply_layer(canvas: np.ndarray, layer: Layer, mode: str) -> None:
    """Put ``layer`` onto ``canvas`` in place: its shadow, then the object blended by ``mode``
    ("alpha" or "poisson")."""
    if layer.shadow is not None:
        darken(canvas, *layer.shadow)
    blend(canvas, layer.colour, layer.alpha, layer.box, mode)


def final_mask(layer: Layer, canvas_shape: tuple[int, ...]) -> np.ndarray:
    """The object's mask in the whole view (0/255 where its alpha is at least one half)."""
    import numpy as np

    mask = np.zeros(canvas_shape[:2], np.uint8)
    x1, y1, x2, y2 = layer.box
    mask[y1:y2, x1:x2] = np.where(layer.alpha >= 0.5, 255, 0).astype(np.uint8)
    return mask


def plausibility(cutout: Cutout, placement: Placement, factor: float) -> float:
    """How believable a paste is, 0 to 1: the product of what it stands on (a detected
    support: its confidence over 0.5, at most 1; a fitted plane: its inliers over 40, at most
    1; the lower part: 0.3), how its size was set (support or depth 1, capture 0.8, focal
    length 0.7, nominal camera 0.5), its enlargement (1 up to 1x, falling to 0.5 at
    MAX_UPSCALE) and its source (a capture detection: its confidence; a file: 1)."""
    support = placement.support
    if support is None:
        rest = 0.3
    elif support.get("kind") == "plane":
        rest = min(1.0, support["inliers"] / 40)
    else:
        rest = min(1.0, float(support["confidence"]) / 0.5)
    sizing = {"support": 1.0, "capture": 0.8, "focal": 0.7, "nominal": 0.5}[placement.size_from]
    if placement.depth is not None:
        sizing = 1.0
    enlarged = 1.0 if factor <= 1 else max(0.5, 1.0 - 0.5 * (factor - 1) / (MAX_UPSCALE - 1))
    source = float(cutout.source.get("confidence", 1.0)) if cutout.kind == "capture" else 1.0
    return round(rest * sizing * enlarged * source, 3)
