"""A camera's blur and noise: estimated from a picture, then given to the pasted object so that
a sharp cutout does not stand out in a motion-blurred or noisy view."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

SHARP_SIGMA = 0.8
"""The blur (Gaussian sigma, pixels) the estimator reads on a sharp picture; assumed for a
cutout with too few edges to measure."""
VIEW_SAMPLE = 720
"""A view's blur and noise are estimated on its middle, at most this many pixels square."""
_REBLUR = 1.0  # sigma of the second blur the edge ratio is taken against
_PREFILTER = 1.0  # sigma of the smoothing before edges are measured (taken off after)
_MIN_EDGE_PIXELS = 20
_MIN_GRADIENT = 40.0
_DOMINANCE = 4.0  # an x edge: its x gradient at least this many times its y gradient
_NOISE_KERNEL = ((1, -2, 1), (-2, 4, -2), (1, -2, 1))


@dataclass(frozen=True)
class Look:
    """How a picture was taken, as far as its pixels tell."""

    blur: tuple[float, float]
    """Gaussian sigma (pixels) across vertical edges (x) and across horizontal ones (y):
    motion blur makes them differ."""
    noise: float
    """Standard deviation of the noise, in grey levels."""

    def record(self) -> dict[str, Any]:
        return {"blur": [round(v, 3) for v in self.blur], "noise": round(self.noise, 3)}


def view_look(bgr: np.ndarray) -> Look | None:
    """The look of a view, estimated on its middle, at most VIEW_SAMPLE pixels square (a big
    photo's blur is the same there, and this keeps a 1920x1080 view to a quarter)."""
    height, width = bgr.shape[:2]
    side_y, side_x = min(height, VIEW_SAMPLE), min(width, VIEW_SAMPLE)
    top, left = (height - side_y) // 2, (width - side_x) // 2
    return estimate_look(bgr[top : top + side_y, left : left + side_x])


def estimate_look(bgr: np.ndarray, mask: np.ndarray | None = None) -> Look | None:
    """The blur and noise of a BGR picture (where ``mask``, if given); None when it has too
    few edges to tell its blur.

    Blur: at a blurred step edge the gradient falls as 1/sigma, so the ratio R of the
    gradient to that of the picture blurred again by s gives sigma = s / sqrt(R^2 - 1)
    (Zhuo and Sim's defocus estimate); the median over strong edges, taken separately
    across x and y, on the picture smoothed by a known sigma (taken off in squares) so that
    noise does not pass for sharp edges. Noise: Immerkaer's estimate, the mean absolute
    response to a Laplacian-difference kernel away from edges.
    """
    import cv2
    import numpy as np

    grey = cv2.cvtColor(np.ascontiguousarray(bgr[:, :, :3]), cv2.COLOR_BGR2GRAY)
    if min(grey.shape) < 8:
        return None
    noise = _noise(grey, mask)
    # Noise makes sharp gradients of its own: the picture is smoothed by a known sigma first
    # (taken off again below) and only gradients well above the noise count as edges.
    values = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), _PREFILTER)
    edges = cv2.Canny(np.clip(values, 0, 255).astype(np.uint8), 30, 90) > 0
    if mask is not None:
        edges &= mask
    reblurred = cv2.GaussianBlur(values, (0, 0), _REBLUR)
    least = max(_MIN_GRADIENT, 8.0 * noise)
    gx, gy = (cv2.Sobel(values, cv2.CV_32F, dx, 1 - dx, ksize=3) for dx in (1, 0))
    bx, by = (cv2.Sobel(reblurred, cv2.CV_32F, dx, 1 - dx, ksize=3) for dx in (1, 0))
    sigmas: list[float | None] = []
    for along, across, again in ((gx, gy, bx), (gy, gx, by)):
        strong = edges & (np.abs(along) > _DOMINANCE * np.abs(across) + 1.0)
        strong &= np.abs(along) > least
        ratio = np.abs(along[strong]) / np.maximum(np.abs(again[strong]), 1e-3)
        ratio = ratio[ratio > 1.01]
        if len(ratio) < _MIN_EDGE_PIXELS:
            sigmas.append(None)
        else:
            total = float(np.median(_REBLUR / np.sqrt(ratio**2 - 1.0)))
            sigmas.append(math.sqrt(max(total**2 - _PREFILTER**2, 0.09)))
    if sigmas[0] is None and sigmas[1] is None:
        return None
    blur_x = sigmas[0] if sigmas[0] is not None else sigmas[1]
    blur_y = sigmas[1] if sigmas[1] is not None else sigmas[0]
    assert blur_x is not None and blur_y is not None
    return Look((blur_x, blur_y), noise)


def _noise(grey: np.ndarray, mask: np.ndarray | None) -> float:
    import cv2
    import numpy as np

    response = cv2.filter2D(grey.astype(np.float32), -1, np.array(_NOISE_KERNEL, np.float32))
    flat = cv2.dilate((cv2.Canny(grey, 40, 120) > 0).astype(np.uint8), np.ones((5, 5))) == 0
    flat[:1, :], flat[-1:, :], flat[:, :1], flat[:, -1:] = False, False, False, False
    if mask is not None:
        flat &= mask
    if int(flat.sum()) < 16:
        return 0.0
    return float(math.sqrt(math.pi / 2) * np.abs(response[flat]).mean() / 6.0)


def cutout_look(picture: np.ndarray, native: Look | None, factor: float) -> Look:
    """The look of a cutout scaled by ``factor`` (BGRA): its blur that of the photo it was cut
    from (``native``; SHARP_SIGMA for a file) times the enlargement, never below SHARP_SIGMA
    (a cutout's own few edges are mostly shading, which reads as blur); its noise measured
    inside the object, away from its outline."""
    import cv2
    import numpy as np

    base = native.blur if native is not None else (SHARP_SIGMA, SHARP_SIGMA)
    blur = (max(SHARP_SIGMA, base[0] * factor), max(SHARP_SIGMA, base[1] * factor))
    inside = cv2.erode((picture[:, :, 3] > 127).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    return Look(blur, _noise(_grey(picture), inside))


def _grey(picture: np.ndarray) -> np.ndarray:
    import cv2
    import numpy as np

    grey: np.ndarray = cv2.cvtColor(np.ascontiguousarray(picture[:, :, :3]), cv2.COLOR_BGR2GRAY)
    return grey


def extra_blur(target: Look, own: Look) -> tuple[float, float]:
    """The Gaussian sigmas (x, y) that take a picture of ``own`` blur to ``target``'s (blurs
    add in squares; none where the cutout is already the blurrier)."""
    return (
        math.sqrt(max(0.0, target.blur[0] ** 2 - own.blur[0] ** 2)),
        math.sqrt(max(0.0, target.blur[1] ** 2 - own.blur[1] ** 2)),
    )


def blur_picture(picture: np.ndarray, sigmas: tuple[float, float]) -> np.ndarray:
    """A BGRA picture blurred by ``sigmas`` (x, y), premultiplied so no dark fringe comes in,
    on a canvas grown to hold the spread edge, cropped to what is visible."""
    import cv2
    import numpy as np

    if max(sigmas) < 0.2:
        return picture
    pad = math.ceil(3 * max(sigmas)) + 1
    alpha = picture[:, :, 3:4].astype(np.float32) / 255.0
    premultiplied = np.concatenate([picture[:, :, :3].astype(np.float32) * alpha, alpha], 2)
    premultiplied = cv2.copyMakeBorder(premultiplied, pad, pad, pad, pad, cv2.BORDER_CONSTANT)
    blurred = cv2.GaussianBlur(
        premultiplied, (0, 0), sigmaX=max(sigmas[0], 0.01), sigmaY=max(sigmas[1], 0.01)
    )
    alpha_out = np.clip(blurred[:, :, 3], 0.0, 1.0)
    colour = np.where(
        alpha_out[:, :, None] > 1e-4, blurred[:, :, :3] / np.maximum(alpha_out[:, :, None], 1e-6), 0
    )
    result = np.rint(np.dstack([np.clip(colour, 0, 255), alpha_out * 255.0])).astype(np.uint8)
    x, y, w, h = cv2.boundingRect((result[:, :, 3] >= 8).astype(np.uint8))
    if w == 0 or h == 0:
        return picture
    return np.ascontiguousarray(result[y : y + h, x : x + w])


def add_noise(
    colour: np.ndarray, target: Look, own: Look, rng: np.random.Generator
) -> tuple[np.ndarray, float]:
    """``colour`` (BGR uint8) with grey noise added to reach the view's noise (noises add in
    squares); returns it and the standard deviation added. The same value goes to the three
    channels: after demosaicing and compression a camera's noise is mostly in brightness."""
    import numpy as np

    sigma = math.sqrt(max(0.0, target.noise**2 - own.noise**2))
    if sigma < 0.1:
        return colour, 0.0
    noise = rng.normal(0.0, sigma, colour.shape[:2]).astype(np.float32)
    noisy = np.clip(np.rint(colour.astype(np.float32) + noise[:, :, None]), 0, 255)
    return noisy.astype(np.uint8), sigma
