"""What ``real2sim tag`` was asked to do (TagConfig), its checks, the result-changing params."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from real2sim.errors import InputError
from real2sim.tag.model import _normalise_class


@dataclass(frozen=True)
class TagConfig:
    """What ``real2sim tag`` was asked to do."""

    model: str | None = None
    """Model file or folder, or an ultralytics model name; None: $REAL2SIM_MODEL, then
    "yolov8n.pt". Any format ultralytics loads (.pt, .onnx, .tflite, an OpenVINO folder, ...)."""
    device: str = "cpu"
    """Where the model runs: "cpu", "cuda:0", "0", "mps", ..."""
    imgsz: int = 640
    """Inference size in pixels (long side). Models exported at a fixed size use their own."""
    conf: float = 0.25
    """Smallest confidence a detection must have to be kept."""
    iou: float = 0.7
    """IoU above which non-maximum suppression merges boxes of the same class."""
    classes: tuple[str, ...] | None = None
    """Keep only these classes (names of the model's classes); None keeps all."""
    batch: int = 8
    """Images per inference call for .pt and .torchscript models; exports (mostly made with a
    fixed batch of 1) run one image per call."""
    workers: int = 0
    """Copies of the model run at once; 0 chooses: 2 for TFLite on a CPU with 2 or more cores
    (ultralytics gives its interpreter cpu_count - 1 threads, one on 2 cores), else 1. Always 1
    when batching, so that batches are always the same."""
    accept_low: bool = False
    """Apply low-confidence room guesses (ties, weak evidence) as the node's room; by default
    they are recorded beside the node (``room_inferred``) but placement does not use them."""


def _check_config(config: TagConfig) -> None:
    if isinstance(config.imgsz, bool) or not isinstance(config.imgsz, int) or config.imgsz < 32:
        raise InputError(
            f"--imgsz must be a number of pixels of at least 32 (a multiple of 32, e.g. 640), "
            f"got {config.imgsz!r}."
        )
    for flag, value in (("--conf", config.conf), ("--iou", config.iou)):
        if not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
            raise InputError(f"{flag} must be a number between 0 and 1, got {value!r}.")
    if isinstance(config.batch, bool) or not isinstance(config.batch, int) or config.batch < 1:
        raise InputError(f"--batch must be a positive number of images, got {config.batch!r}.")
    if (
        isinstance(config.workers, bool)
        or not isinstance(config.workers, int)
        or config.workers < 0
    ):
        raise InputError(
            f"workers must be 0 (choose) or a positive number, got {config.workers!r}."
        )
    if config.classes is not None:
        if isinstance(config.classes, str):
            raise InputError("classes must be a tuple of class names, not one string.")
        if not [name for name in config.classes if str(name).strip()]:
            raise InputError(
                "--classes is empty; give class names (e.g. --classes chair,cup) or leave it out."
            )


def _requested_classes(config: TagConfig) -> list[str] | None:
    if config.classes is None:
        return None
    return sorted({_normalise_class(str(name)) for name in config.classes if str(name).strip()})


def result_params(config: TagConfig, model_name: str, model_digest: str) -> dict[str, Any]:
    """The parameters that change what the model finds: the cache key and the documents'
    ``params``. ``device``, ``batch`` and ``workers`` are not among them: they change speed."""
    return {
        "model": model_name,
        "model_sha256": model_digest,
        "imgsz": config.imgsz,
        "conf": float(config.conf),
        "iou": float(config.iou),
        "classes": _requested_classes(config),
    }
