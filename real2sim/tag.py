"""Attribute tagging: YOLO on every node's photos -> per-image detections, node objects, rooms.

The paper's lab experiment ("Real-World Lab Experiment") runs YOLO on the photos taken at each
node and makes the detected objects the node's attributes. :func:`run` does that for a scene
graph whose nodes list their images (as ``real2sim ingest`` writes them):

- every working copy goes through the model once; its detections are mapped back to the pixels
  of the original photo and kept in a ``real2sim/detections`` document;
- each node gets ``objects`` (the classes seen there) and ``object_stats`` (in how many of its
  views each class appears, with what confidence) in a new scene-graph document;
- a node without a room gets one inferred from what it shows (:func:`infer_room`, with the
  table ``real2sim.rooms.COCO_ROOM_EVIDENCE``); a room given by a name or a manifest is kept.

Detections are cached per image under ``cache_dir`` (one small JSON file each, keyed by the
image, the model file and the parameters that change results), so a re-run does not even load
the model and a new photo costs one inference. Inference overlaps with image decoding (a reader
thread) and, for TFLite models on CPU, runs on two copies of the model at once.

The model is ``TagConfig.model``, else ``$REAL2SIM_MODEL``, else ultralytics' ``yolov8n.pt``
(downloaded by ultralytics where there is network); see docs/tag.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import json
import logging
import math
import os
import queue
import re
import socket
import sys
import threading
import zlib
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import InputError, ModelUnavailable
from real2sim.rooms import COCO_ROOM_EVIDENCE, ROOMS, room_scores

if TYPE_CHECKING:
    import numpy as np

DEFAULT_MODEL = "yolov8n.pt"
"""What ultralytics calls its default detector; downloaded by ultralytics when not present."""
MODEL_ENVIRONMENT_VARIABLE = "REAL2SIM_MODEL"
"""The model to use when ``--model`` is not given (a path or an ultralytics model name)."""

MIN_ROOM_EVIDENCE = 0.5
"""The smallest winning room score for which a room is inferred (see :func:`infer_room`)."""

CONFIDENCE_DECIMALS = 4
BOX_DECIMALS = 2
NORMALISED_DECIMALS = 5

CACHE_FORMAT = "real2sim/tag-cache"
CACHE_VERSION = 1

# Where ultralytics fetches its weights from; reaching it is what "network" means here.
_DOWNLOAD_HOST = ("github.com", 443)
_NETWORK_TIMEOUT = 3.0
_TRUTHY = {"1", "true", "yes", "on", "y", "t"}

# Model formats by file suffix or folder-name ending, as ultralytics exports them.
_FORMAT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_edgetpu.tflite", "edgetpu"),
    (".pt", "pt"),
    (".torchscript", "torchscript"),
    (".onnx", "onnx"),
    (".engine", "engine"),
    (".mlpackage", "coreml"),
    (".pb", "pb"),
    (".tflite", "tflite"),
    (".mnn", "mnn"),
    ("_openvino_model", "openvino"),
    ("_saved_model", "saved_model"),
    ("_web_model", "tfjs"),
    ("_paddle_model", "paddle"),
    ("_ncnn_model", "ncnn"),
    ("_imx_model", "imx"),
    ("_rknn_model", "rknn"),
    ("_executorch_model", "executorch"),
)

# Tasks whose results carry boxes (Results.boxes); classification and OBB models do not.
_BOX_TASKS = frozenset({"detect", "segment", "pose"})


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


# --------------------------------------------------------------------------- the model


def _env_true(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in _TRUTHY


def network_available(timeout: float = _NETWORK_TIMEOUT) -> bool:
    """Whether ultralytics could download weights: False when ``$YOLO_OFFLINE`` is set, True
    when a proxy is configured (ultralytics' downloads go through it), else whether a TCP
    connection to github.com:443 opens within ``timeout`` seconds."""
    if _env_true("YOLO_OFFLINE"):
        return False
    if any(
        os.environ.get(name) for name in ("HTTPS_PROXY", "https_proxy", "ALL_PROXY", "all_proxy")
    ):
        return True
    try:
        with socket.create_connection(_DOWNLOAD_HOST, timeout=timeout):
            return True
    except OSError:
        return False


_FIX = (
    "Point --model (or the REAL2SIM_MODEL environment variable) at a local model file, e.g. "
    "--model path/to/yolov8n.pt (any format ultralytics loads: .pt, .onnx, .tflite, an "
    "OpenVINO folder, ...)"
)


def _looks_like_path(text: str) -> bool:
    return "/" in text or os.sep in text or text.startswith(("~", ".")) or Path(text).is_absolute()


def _ultralytics_weights_dir() -> Path | None:
    """ultralytics' weights folder, read from its settings file: importing ultralytics just to
    ask would patch Pillow for the whole process (see ingest._pil_open)."""
    if "ultralytics" in sys.modules:
        from ultralytics.utils import SETTINGS

        return Path(SETTINGS["weights_dir"])
    base = os.environ.get("YOLO_CONFIG_DIR") or os.path.join(
        os.environ.get("XDG_CONFIG_HOME") or os.path.expanduser("~/.config"), "Ultralytics"
    )
    try:
        with open(os.path.join(base, "settings.json"), encoding="utf-8") as handle:
            weights = json.load(handle).get("weights_dir")
    except (OSError, ValueError, AttributeError):
        return None
    return Path(weights) if isinstance(weights, str) else None


def _download(name: str, origin: str) -> str:
    from ultralytics.utils import checks
    from ultralytics.utils.downloads import attempt_download_asset

    try:
        local = attempt_download_asset(str(checks.check_model_file_from_stem(name)))
    except Exception as error:  # ultralytics raises ConnectionError, HTTPError, OSError, ...
        raise ModelUnavailable(
            f"model {name!r} ({origin}): ultralytics could not download it ({error}). "
            f"{_FIX}, or try again when the network is back."
        ) from None
    if not Path(local).exists():
        raise ModelUnavailable(
            f"model {name!r} ({origin}): not a file here, and not a model ultralytics can "
            f"download (it knows names like yolov8n.pt, yolo11n.pt). {_FIX}."
        )
    return str(local)


def resolve_model(name: str | None) -> str:
    """The local path of the model to use; downloads it (through ultralytics) when needed.

    ``name`` (from ``--model``), else ``$REAL2SIM_MODEL``, else ``yolov8n.pt``. A path must
    exist. A bare name ("yolov8s.pt", "yolo11n") is looked for in the current folder and in
    ultralytics' weights folder, and downloaded by ultralytics when neither has it and there
    is network. Raises ModelUnavailable, naming --model and REAL2SIM_MODEL, when there are no
    local weights and no network (checked quickly, see :func:`network_available`).
    """
    environment = os.environ.get(MODEL_ENVIRONMENT_VARIABLE, "").strip()
    if name is not None and name.strip():
        requested, origin = name.strip(), "from --model"
    elif environment:
        requested, origin = environment, f"from ${MODEL_ENVIRONMENT_VARIABLE}"
    else:
        requested, origin = DEFAULT_MODEL, "the default, as neither --model nor "
        origin += f"${MODEL_ENVIRONMENT_VARIABLE} is set"
    if requested.lower().startswith(("http://", "https://")):
        if not network_available():
            raise ModelUnavailable(
                f"model {requested!r} ({origin}) is a URL, and there is no network to download "
                f"it. {_FIX}."
            )
        return _download(requested, origin)
    path = Path(requested).expanduser()
    if path.exists():
        return str(path)
    if _looks_like_path(requested):
        raise ModelUnavailable(
            f"model {requested!r} ({origin}): no such file or folder. Check the path. {_FIX}."
        )
    candidates = [requested] if Path(requested).suffix else [requested, requested + ".pt"]
    for candidate in candidates[1:]:
        if Path(candidate).exists():
            return candidate
    weights_dir = _ultralytics_weights_dir()
    for candidate in candidates:
        if weights_dir is not None and (weights_dir / candidate).exists():
            return str(weights_dir / candidate)
    if not network_available():
        raise ModelUnavailable(
            f"no local weights for model {requested!r} ({origin}): it is not a file in "
            f"{Path.cwd()} nor in ultralytics' weights folder {weights_dir}, and there is no "
            f"network to download it. {_FIX}; or connect to the network so ultralytics can "
            "download it."
        )
    return _download(requested, origin)


def model_format(path: str | os.PathLike[str]) -> str:
    """The ultralytics export format of a model file or folder ("pt", "onnx", "tflite",
    "openvino", ...), from its name; "unknown" when the name does not say."""
    name = Path(path).name.lower()
    for suffix, fmt in _FORMAT_SUFFIXES:
        if name.endswith(suffix):
            return fmt
    return "unknown"


def _model_files(path: Path) -> list[Path]:
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file())
    return [path]


def model_sha256(path: str | os.PathLike[str], cache_dir: Path | None = None) -> str:
    """The sha256 of a model file; of a model folder, the hash of its files' names and hashes.

    With ``cache_dir``, hashes are remembered by path, size and mtime, so a large model is not
    read again on every run.
    """
    root = Path(path)
    files = _model_files(root)
    signature = [
        [str(file.resolve()), file.stat().st_size, file.stat().st_mtime_ns] for file in files
    ]
    memo = None
    if cache_dir is not None:
        memo = cache_dir / "models" / f"{documents.sha256_json(signature)}.json"
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            stored = json.loads(memo.read_text(encoding="utf-8"))
            if stored["signature"] == signature:
                return str(stored["sha256"])
    if root.is_dir():
        listing = [
            [file.relative_to(root).as_posix(), documents.sha256_file(file)] for file in files
        ]
        digest = documents.sha256_json(listing)
    else:
        digest = documents.sha256_file(root)
    if memo is not None:
        with contextlib.suppress(OSError), documents.atomic_writer(memo) as handle:
            handle.write(json.dumps({"signature": signature, "sha256": digest}))
    return digest


# --------------------------------------------------------------------------- configuration


def _normalise_class(name: str) -> str:
    return re.sub(r"[\s_]+", " ", name.strip().lower())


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


def class_ids(
    requested: Sequence[str] | None, names: Mapping[int, str], model: str
) -> list[int] | None:
    """The model's class indices for ``requested`` names (any case, "_" for spaces).

    Raises InputError naming the unknown class, the nearest names, and the model's classes.
    """
    if requested is None:
        return None
    by_name = {_normalise_class(name): index for index, name in names.items()}
    ids: list[int] = []
    for name in requested:
        wanted = _normalise_class(name)
        if wanted not in by_name:
            close = difflib.get_close_matches(wanted, list(by_name), n=3)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            listing = ", ".join(names[index] for index in sorted(names))
            raise InputError(
                f"--classes: {name!r} is not a class of model {model}{hint}. Its classes are: "
                f"{listing}."
            )
        ids.append(by_name[wanted])
    return sorted(set(ids))


# --------------------------------------------------------------------------- images


@dataclass(frozen=True)
class _Image:
    """One view of one node, as the graph lists it, with where its working copy is."""

    node: str
    path: str
    sha256: str
    working_copy: str
    file: Path
    width: int | None
    height: int | None
    scale: float | None
    key: str = ""


def _image_entries(node: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    entries: list[Mapping[str, Any]] = []
    for entry in node.get("images") or ():
        if isinstance(entry, str):
            entries.append({"path": entry, "working_copy": entry})
        elif isinstance(entry, Mapping):
            entries.append(entry)
    return entries


def _collect(
    graph: Mapping[str, Any], images_dir: Path, warnings: list[str]
) -> tuple[list[_Image], int]:
    """The images of every node whose working copy exists; missing ones become warnings."""
    images: list[_Image] = []
    listed = 0
    for node in graph["nodes"]:
        node_id = str(node["id"])
        for entry in _image_entries(node):
            listed += 1
            path = str(entry.get("path") or entry.get("working_copy") or "")
            relative = str(entry.get("working_copy") or path)
            file = images_dir / relative
            if not relative or not file.is_file():
                warnings.append(
                    f"node {node_id!r}: image {path or '(no path)'}: working copy "
                    f"{file} is missing, so it was not tagged. Run 'real2sim ingest' again to "
                    "recreate the working copies (or pass the folder that holds them)."
                )
                continue
            sha256 = entry.get("sha256") or documents.sha256_file(file)
            scale = entry.get("scale")
            images.append(
                _Image(
                    node=node_id,
                    path=path,
                    sha256=str(sha256),
                    working_copy=relative,
                    file=file,
                    width=int(entry["width"]) if entry.get("width") else None,
                    height=int(entry["height"]) if entry.get("height") else None,
                    scale=float(scale) if scale else None,
                )
            )
    return images, listed


def _cache_key(image: _Image, params: Mapping[str, Any]) -> str:
    # The working copy's name and size are part of the key: the same photo downscaled
    # differently (another --max-size) is a different input to the model.
    return documents.sha256_json(
        {
            "cache": CACHE_VERSION,
            "image": image.sha256,
            "working_copy": {
                "name": Path(image.working_copy).name,
                "bytes": image.file.stat().st_size,
            },
            # The model by content: a renamed or moved copy of the same file shares the cache.
            "params": {name: value for name, value in params.items() if name != "model"},
        }
    )


def _cache_path(cache_dir: Path, key: str) -> Path:
    return cache_dir / key[:2] / f"{key}.json"


def _read_cache(cache_dir: Path, key: str) -> dict[str, Any] | None:
    try:
        entry = json.loads(_cache_path(cache_dir, key).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # missing or damaged: tag the image again, which rewrites the entry
    if (
        not isinstance(entry, dict)
        or entry.get("format") != CACHE_FORMAT
        or entry.get("version") != CACHE_VERSION
        or entry.get("key") != key
        or not isinstance(entry.get("detections"), list)
        or not isinstance(entry.get("working_size"), list)
    ):
        return None
    return entry


def _write_cache(cache_dir: Path, key: str, image: _Image, found: Mapping[str, Any]) -> None:
    entry = {
        "format": CACHE_FORMAT,
        "version": CACHE_VERSION,
        "key": key,
        "image": image.sha256,
        "working_copy": Path(image.working_copy).name,
        **found,
    }
    with documents.atomic_writer(_cache_path(cache_dir, key)) as handle:
        handle.write(json.dumps(entry, sort_keys=True, allow_nan=False))


# --------------------------------------------------------------------------- inference


class _Detector:
    """One copy of the model with the run's settings; ``detect`` takes decoded BGR images.

    Constructing it only opens the model file; ultralytics builds its predictor (and the
    interpreter or network) on the first prediction, so copies load in their own threads.
    """

    def __init__(self, model_path: str, config: TagConfig) -> None:
        from ultralytics import YOLO

        self.path = model_path
        try:
            self.model: Any = YOLO(model_path)
        except Exception as error:  # ultralytics raises many kinds for a file it cannot read
            raise ModelUnavailable(
                f"model {model_path}: ultralytics could not load it ({type(error).__name__}: "
                f"{error}). Check that it is a complete YOLO model export. {_FIX}."
            ) from None
        if self.model.task not in _BOX_TASKS:
            raise ModelUnavailable(
                f"model {model_path} is a {self.model.task!r} model; tagging needs a detection "
                f"model (task 'detect'). {_FIX}."
            )
        self.options: dict[str, Any] = {
            "imgsz": config.imgsz,
            "conf": float(config.conf),
            "iou": float(config.iou),
            "device": config.device,
            "verbose": False,
        }
        self.ready = False

    def _predict(self, source: Any, **options: Any) -> list[Any]:
        try:
            results = self.model.predict(source, **self.options, **options)
        except Exception as error:
            if self.ready:
                raise
            raise ModelUnavailable(
                f"model {self.path}: ultralytics could not run it on {self.options['device']!r} "
                f"({type(error).__name__}: {error}). {_FIX}."
            ) from None
        self.ready = True
        return list(results)

    def select(self, requested: Sequence[str] | None) -> None:
        """Keep only the ``requested`` classes; the model's class names are known only once its
        predictor exists, so this warms it up on a blank image first."""
        if requested is None:
            return
        import numpy as np

        self._predict(np.zeros((64, 64, 3), dtype=np.uint8))
        names = {int(k): str(v) for k, v in self.model.names.items()}
        self.options["classes"] = class_ids(requested, names, Path(self.path).name)

    def fixed_size(self) -> list[int] | None:
        """The input size a fixed-size export was made for (its predictor must exist)."""
        backend = self.model.predictor.model
        size = getattr(backend, "imgsz", None)
        if backend.format == "pt" or getattr(backend, "dynamic", False) or not size:
            return None
        return [int(v) for v in size]

    def detect(self, images: list[np.ndarray]) -> list[dict[str, Any]]:
        source: Any = images[0] if len(images) == 1 else images
        found: list[dict[str, Any]] = []
        for result in self._predict(source, batch=len(images)):
            boxes = result.boxes
            height, width = (int(v) for v in result.orig_shape)
            detections = [
                {
                    "class": str(result.names[int(c)]),
                    "confidence": float(p),
                    "box": list(map(float, b)),
                }
                for b, p, c in zip(
                    boxes.xyxy.tolist(), boxes.conf.tolist(), boxes.cls.tolist(), strict=True
                )
            ]
            found.append({"working_size": [width, height], "detections": detections})
        return found


# Formats that run a batch of images in one call; exports are mostly made with a fixed batch of
# 1 (ultralytics then splits a batch into single calls, slower than sending single images).
_BATCHING_FORMATS = frozenset({"pt", "torchscript"})


def _auto_workers(fmt: str, device: str) -> int:
    on_cpu = device.strip().lower() == "cpu"
    if fmt == "tflite" and on_cpu and (os.cpu_count() or 1) >= 2:
        # ultralytics gives a TFLite interpreter cpu_count - 1 threads, one on a 2-core machine;
        # a second copy of the model keeps the other core busy (measured: 2x the images/s).
        return 2
    return 1


def _disable_ultralytics_events() -> None:
    # ultralytics sends anonymous usage events when its "sync" setting is on and it is online;
    # switch them off for this process without changing the user's settings file.
    with contextlib.suppress(Exception):
        from ultralytics.utils.events import events

        events.enabled = False


class _CollectWarnings(logging.Handler):
    def __init__(self, warnings: list[str]) -> None:
        super().__init__(logging.WARNING)
        self.warnings = warnings

    def emit(self, record: logging.LogRecord) -> None:
        message = f"ultralytics: {record.getMessage().strip()}"
        if message not in self.warnings:
            self.warnings.append(message)


@contextlib.contextmanager
def _ultralytics_quiet(warnings: list[str]) -> Iterator[None]:
    """ultralytics logs to stdout, which ``--json`` keeps for the result: while tagging, its
    warnings become the run's warnings and its progress messages are dropped."""
    logger = logging.getLogger("ultralytics")
    handlers, level = list(logger.handlers), logger.level
    for handler in handlers:
        logger.removeHandler(handler)
    collector = _CollectWarnings(warnings)
    logger.addHandler(collector)
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.removeHandler(collector)
        for handler in handlers:
            logger.addHandler(handler)
        logger.setLevel(level)


def _validate_device(device: str) -> None:
    from ultralytics.utils.torch_utils import select_device

    try:
        select_device(device, verbose=False)
    except Exception as error:  # ultralytics explains over several lines; the first says it
        reason = (str(error).strip().splitlines() or [type(error).__name__])[0].rstrip(".")
        raise InputError(
            f"--device {device!r}: ultralytics cannot use it ({reason}). Use 'cpu', or a GPU "
            "this machine has ('cuda:0', ...)."
        ) from None


_Found = tuple[_Image, dict[str, Any] | None]
_Decoded = tuple[_Image, "np.ndarray"]


def _detect_all(
    model_path: str,
    config: TagConfig,
    todo: list[_Image],
    warnings: list[str],
) -> Generator[_Found, None, None]:
    """Run the model over ``todo``; yields (image, found) as images complete, found None for an
    image whose working copy cannot be decoded.

    A reader thread decodes working copies, in order, into a bounded queue; ``workers`` threads,
    each loading its own copy of the model, take images from it. Batches (for the formats that
    batch, with one worker so that batches are always the same) are runs of consecutive
    same-sized images, so an image's letterbox, and so its result, never depends on its
    neighbours.
    """
    import cv2

    _disable_ultralytics_events()
    _validate_device(config.device)
    fmt = model_format(model_path)
    size = config.batch if fmt in _BATCHING_FORMATS else 1
    workers = config.workers or _auto_workers(fmt, config.device)
    workers = 1 if size > 1 else max(1, min(workers, len(todo)))
    requested = _requested_classes(config)

    stop = threading.Event()
    decoded: queue.Queue[_Decoded | None] = queue.Queue(maxsize=2 * workers * size + 2)
    done: queue.Queue[tuple[str, Any]] = queue.Queue()

    def put(value: _Decoded | None) -> bool:
        while not stop.is_set():
            try:
                decoded.put(value, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def take() -> _Decoded | None:
        while True:
            try:
                return decoded.get(timeout=0.1)
            except queue.Empty:
                if stop.is_set():
                    return None

    def read() -> None:
        try:
            for image in todo:
                if stop.is_set():
                    return
                pixels = cv2.imread(str(image.file), cv2.IMREAD_COLOR)
                if pixels is None:
                    done.put(("unreadable", image))
                elif not put((image, pixels)):
                    return
        except BaseException as error:
            done.put(("error", error))
        finally:
            for _ in range(workers):
                put(None)

    def infer(index: int) -> None:
        try:
            detector = _Detector(model_path, config)
            detector.select(requested)
            finished = False  # the reader's end marker was taken
            pending = take()
            while pending is not None and not stop.is_set():
                chunk, pending = [pending], None
                while len(chunk) < size:
                    following = take()
                    if following is None:
                        finished = True
                        break
                    if following[1].shape != chunk[-1][1].shape:
                        pending = following
                        break
                    chunk.append(following)
                found = detector.detect([pixels for _, pixels in chunk])
                for (image, _), result in zip(chunk, found, strict=True):
                    done.put(("done", (image, result)))
                if index == 0:
                    index = -1  # warn once
                    fixed = detector.fixed_size()
                    if fixed is not None and max(fixed) != config.imgsz:
                        done.put(("warning", f"model {Path(model_path).name} was exported for "
                                  f"{fixed[1]}x{fixed[0]} input; imgsz {config.imgsz} has no "
                                  "effect with it."))  # fmt: skip
                if pending is None and not finished:
                    pending = take()
        except BaseException as error:
            done.put(("error", error))
        finally:
            done.put(("exit", None))

    threads = [threading.Thread(target=read, name="real2sim-tag-reader", daemon=True)]
    threads += [
        threading.Thread(target=infer, args=(index,), name=f"real2sim-tag-{index}", daemon=True)
        for index in range(workers)
    ]
    for thread in threads:
        thread.start()
    try:
        running = workers
        while running:
            kind, value = done.get()
            if kind == "exit":
                running -= 1
            elif kind == "error":
                raise value
            elif kind == "warning":
                warnings.append(value)
            elif kind == "unreadable":
                yield value, None
            else:
                yield value
    finally:
        stop.set()
        for thread in threads:
            thread.join()


# --------------------------------------------------------------------------- documents


def _original_size(image: _Image, working: Sequence[int]) -> tuple[int, int]:
    if image.width and image.height:
        return image.width, image.height
    if image.scale:
        return round(working[0] / image.scale), round(working[1] / image.scale)
    return int(working[0]), int(working[1])


def _in_original(image: _Image, found: Mapping[str, Any]) -> tuple[int, int, list[dict[str, Any]]]:
    """Detections in the original photo's pixels, rounded and sorted (best first)."""
    working = found["working_size"]
    width, height = _original_size(image, working)
    sx, sy = width / working[0], height / working[1]
    detections: list[dict[str, Any]] = []
    for detection in found["detections"]:
        x1, y1, x2, y2 = detection["box"]
        box = [
            min(max(x1 * sx, 0.0), width),
            min(max(y1 * sy, 0.0), height),
            min(max(x2 * sx, 0.0), width),
            min(max(y2 * sy, 0.0), height),
        ]
        detections.append(
            {
                "class": detection["class"],
                "confidence": round(detection["confidence"], CONFIDENCE_DECIMALS),
                "box": [round(v, BOX_DECIMALS) for v in box],
                "box_normalised": [
                    round(v / size, NORMALISED_DECIMALS)
                    for v, size in zip(box, (width, height, width, height), strict=True)
                ],
            }
        )
    detections.sort(key=lambda d: (-d["confidence"], d["class"], d["box"]))
    return width, height, detections


def node_object_stats(views: Iterable[Iterable[Mapping[str, Any]]]) -> dict[str, dict[str, Any]]:
    """What a node's views show: for each class, in how many views it appears (``views``),
    how many boxes it has in all (``detections``), its best confidence (``max_confidence``)
    and the mean over those views of its best confidence in each (``mean_confidence``).

    ``views`` holds one list of detections ({class, confidence}) per image of the node.
    """
    best_per_view: dict[str, list[float]] = {}
    boxes: dict[str, int] = {}
    for detections in views:
        best: dict[str, float] = {}
        for detection in detections:
            name = str(detection["class"])
            confidence = float(detection["confidence"])
            best[name] = max(best.get(name, 0.0), confidence)
            boxes[name] = boxes.get(name, 0) + 1
        for name, confidence in best.items():
            best_per_view.setdefault(name, []).append(confidence)
    return {
        name: {
            "views": len(values),
            "detections": boxes[name],
            "max_confidence": round(max(values), CONFIDENCE_DECIMALS),
            "mean_confidence": round(sum(values) / len(values), CONFIDENCE_DECIMALS),
        }
        for name, values in sorted(best_per_view.items())
    }


def infer_room(object_stats: Mapping[str, Mapping[str, Any]]) -> dict[str, Any] | None:
    """The room a node's objects point to, or None when they do not point to one clearly.

    Each class's *support* is ``views * mean_confidence`` (the sum, over the node's views that
    show it, of its best confidence there). A room's *score* is the sum over classes of
    ``weight(class, room) * support`` with the weights of ``rooms.COCO_ROOM_EVIDENCE``. The
    room with the highest score wins if that score is at least :data:`MIN_ROOM_EVIDENCE` and no
    other room has the same score; its ``confidence`` is its share of all rooms' scores (1.0
    when no other room has any evidence). ``evidence`` lists the classes behind the winner.
    """
    support: dict[str, float] = {}
    views: dict[str, int] = {}
    for name, stats in object_stats.items():
        count = int(stats.get("views", 0))
        mean = float(stats.get("mean_confidence", 1.0))
        if count > 0:
            support[name] = count * mean
            views[name] = count
    scores = room_scores(support)
    if not scores:
        return None
    ranked = sorted(scores.items(), key=lambda item: (-item[1], ROOMS.index(item[0])))
    room, best = ranked[0]
    if best < MIN_ROOM_EVIDENCE:
        return None
    if len(ranked) > 1 and math.isclose(ranked[1][1], best, rel_tol=1e-9, abs_tol=1e-12):
        return None  # a tie: the objects do not decide
    evidence: list[dict[str, Any]] = []
    for name, amount in support.items():
        weight = COCO_ROOM_EVIDENCE.get(name.strip().lower(), {}).get(room)
        if weight:
            evidence.append(
                {
                    "class": name,
                    "views": views[name],
                    "weight": weight,
                    "score": round(weight * amount, CONFIDENCE_DECIMALS),
                }
            )
    evidence.sort(key=lambda item: (-item["score"], item["class"]))
    return {
        "room": room,
        "confidence": round(best / sum(scores.values()), CONFIDENCE_DECIMALS),
        "score": round(best, CONFIDENCE_DECIMALS),
        "scores": {name: round(score, CONFIDENCE_DECIMALS) for name, score in ranked},
        "evidence": evidence,
    }


def _tag_node(node: dict[str, Any], views: list[list[dict[str, Any]]]) -> None:
    stats = node_object_stats(views)
    node["objects"] = sorted(stats)
    node["object_stats"] = stats
    inferred = infer_room(stats)
    given = node.get("room") if node.get("room_source") != "inferred" else None
    if given is not None:
        # A room from the node's name or a manifest is the truth; the inference is kept beside
        # it so a disagreement can be seen.
        if inferred is not None:
            node["room_inferred"] = inferred
        else:
            node.pop("room_inferred", None)
        return
    if inferred is not None:
        node["room"] = inferred["room"]
        node["room_source"] = "inferred"
        node["room_inferred"] = inferred
    else:
        node["room"] = None
        node.pop("room_inferred", None)
        if node.get("room_source") == "inferred":
            node["room_source"] = None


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


def run(
    config: TagConfig,
    graph_document: Mapping[str, Any],
    images_dir: Path,
    cache_dir: Path,
    previews_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    inputs: Sequence[Mapping[str, Any]] | None = None,
) -> TagResult:
    """Tag every image of ``graph_document``'s nodes and return the new documents.

    ``images_dir`` holds the working copies the nodes' ``images[].working_copy`` name (the
    workspace's ``images/``); ``cache_dir`` keeps one detection file per image and model.
    ``previews_dir``, when given, receives every image with its boxes drawn. ``progress(done,
    total)`` is called as images complete. ``inputs`` are the ``inputs`` entries describing the
    graph document (its file and sha256); by default, its revision and content hash. The model
    file is added to them.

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
    images, listed = _collect(graph_document["graph"], Path(images_dir), warnings)
    if listed and not images:
        raise InputError(
            f"{images_dir}: none of the {listed} images of the graph has its working copy here. "
            "Pass the folder the images' 'working_copy' paths are relative to (the workspace's "
            "images/), or run 'real2sim ingest' again."
        )
    images = [dataclasses.replace(image, key=_cache_key(image, params)) for image in images]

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
    cached = len(found)
    total = cached + len(todo)
    if progress is not None:
        progress(cached, total)
    tagged = unreadable = 0
    if todo:
        import ultralytics  # noqa: F401  (its import configures the logger _ultralytics_quiet takes over)

        results = _detect_all(model_path, config, list(todo.values()), warnings)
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

    graph = json.loads(json.dumps(graph_document["graph"]))  # a deep copy of plain JSON data
    for node in graph["nodes"]:
        node_id = str(node["id"])
        if node_id in views_of:
            _tag_node(node, views_of[node_id])
        elif not _image_entries(node):
            warnings.append(f"node {node_id!r} has no images; its attributes are kept as they are.")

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
        previews = write_previews(detections_document, Path(images_dir), Path(previews_dir))
    return TagResult(
        graph_document=new_graph,
        detections=detections_document,
        tagged=tagged,
        cached=cached,
        warnings=tuple(warnings),
        previews=tuple(previews),
    )


# --------------------------------------------------------------------------- drawing

# BGR colours, one per class by a stable hash of its name.
_PALETTE = (
    (56, 56, 255), (151, 157, 255), (31, 112, 255), (29, 178, 255), (49, 210, 207),
    (10, 249, 72), (23, 204, 146), (134, 219, 61), (52, 147, 26), (187, 212, 0),
    (168, 153, 44), (255, 194, 0), (147, 69, 52), (255, 115, 100), (236, 24, 0),
    (255, 56, 132), (133, 0, 82), (255, 56, 203), (200, 149, 255), (199, 55, 255),
)  # fmt: skip


def _colour(name: str) -> tuple[int, int, int]:
    return _PALETTE[zlib.crc32(name.encode("utf-8")) % len(_PALETTE)]


def _ascii(text: str) -> str:
    # OpenCV's built-in Hershey fonts (no font files to download) draw ASCII only.
    return text.encode("ascii", "replace").decode("ascii")


def _slug(text: str) -> str:
    return re.sub(r"[^0-9A-Za-z._-]+", "_", text).strip("._") or "node"


def draw_detections(
    image: np.ndarray, detections: Iterable[Mapping[str, Any]], scale: float = 1.0
) -> np.ndarray:
    """``image`` (BGR) with each detection's box and "class confidence" label drawn on it;
    boxes are in the pixels of the original photo, ``scale`` maps them onto ``image``."""
    import cv2

    canvas = image.copy()
    height, width = canvas.shape[:2]
    thickness = max(1, round(min(width, height) / 320))
    font_scale = max(0.35, min(width, height) / 1200)
    # Lowest confidence first, so the best boxes are drawn on top.
    for detection in sorted(detections, key=lambda d: d["confidence"]):
        colour = _colour(str(detection["class"]))
        x1, y1, x2, y2 = (round(v * scale) for v in detection["box"])
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, thickness, cv2.LINE_AA)
        label = _ascii(f"{detection['class']} {detection['confidence']:.2f}")
        (text_width, text_height), baseline = cv2.getTextSize(
            label, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1
        )
        top = y1 - text_height - baseline - 2 if y1 - text_height - baseline - 2 >= 0 else y1
        cv2.rectangle(
            canvas, (x1, top), (x1 + text_width + 4, top + text_height + baseline + 2), colour, -1
        )
        cv2.putText(
            canvas,
            label,
            (x1 + 2, top + text_height + 1),
            cv2.FONT_HERSHEY_SIMPLEX,
            font_scale,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return canvas


def _write_image(path: Path, image: np.ndarray) -> Path:
    import cv2

    ok, encoded = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise InputError(f"{path}: OpenCV cannot write this image type; use .png or .jpg.")
    with documents.atomic_writer(path, "wb") as handle:
        handle.write(encoded.tobytes())
    return path


def preview_name(record: Mapping[str, Any]) -> str:
    """Where an image's preview goes inside ``previews_dir``: ``<node>/<photo stem>-<sha8>.jpg``."""
    stem = Path(str(record["path"])).stem or "image"
    return f"{_slug(str(record['node']))}/{_slug(stem)}-{str(record['sha256'])[:8]}.jpg"


def write_previews(
    detections: Mapping[str, Any], images_dir: Path, previews_dir: Path
) -> list[Path]:
    """Every image of a detections document, with its boxes drawn, as a JPEG in
    ``previews_dir`` (see :func:`preview_name`); returns the files written."""
    import cv2

    written: list[Path] = []
    for record in detections["images"]:
        pixels = cv2.imread(str(images_dir / record["working_copy"]), cv2.IMREAD_COLOR)
        if pixels is None:
            continue  # the run that made the document already warned about it
        scale = pixels.shape[1] / record["width"]
        canvas = draw_detections(pixels, record["detections"], scale)
        written.append(_write_image(previews_dir / preview_name(record), canvas))
    return written


def draw_node_views(
    detections: Mapping[str, Any], images_dir: Path, node: str, output: Path
) -> Path:
    """A contact sheet of ``node``'s views with their detections, written to ``output`` (PNG).

    One tile per image (the working copy with its boxes and a caption), three to a row, under
    a header naming the node and the objects seen there. Raises InputError for a node that has
    no images in ``detections``.
    """
    import cv2
    import numpy as np

    records = [record for record in detections["images"] if record["node"] == node]
    if not records:
        nodes = sorted({str(record["node"]) for record in detections["images"]})
        raise InputError(
            f"node {node!r} has no tagged images in this detections document (nodes with "
            f"images: {', '.join(nodes) or 'none'})."
        )
    tile_width, caption_height, gap = 480, 28, 8
    tiles = []
    for record in records:
        pixels = cv2.imread(str(images_dir / record["working_copy"]), cv2.IMREAD_COLOR)
        if pixels is None:
            height = round(tile_width * record["height"] / record["width"])
            tile = np.full((height, tile_width, 3), 96, dtype=np.uint8)
            cv2.putText(
                tile,
                _ascii(f"missing: {record['working_copy']}")[:60],
                (8, height // 2),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (255, 255, 255),
                1,
                cv2.LINE_AA,
            )
        else:
            scale = tile_width / record["width"]
            height = max(1, round(record["height"] * scale))
            resized = cv2.resize(pixels, (tile_width, height), interpolation=cv2.INTER_AREA)
            tile = draw_detections(resized, record["detections"], scale)
        caption = np.full((caption_height, tile_width, 3), 255, dtype=np.uint8)
        count = len(record["detections"])
        text = f"{Path(record['path']).name}: {count} detection{'s' if count != 1 else ''}"
        cv2.putText(
            caption,
            _ascii(text)[:64],
            (6, 19),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
        tiles.append(np.vstack([tile, caption]))
    columns = min(3, len(tiles))
    rows = math.ceil(len(tiles) / columns)
    row_height = max(tile.shape[0] for tile in tiles)
    header_height = 40
    sheet_width = columns * tile_width + (columns + 1) * gap
    sheet_height = header_height + rows * row_height + (rows + 1) * gap
    sheet = np.full((sheet_height, sheet_width, 3), 235, dtype=np.uint8)
    stats = node_object_stats(record["detections"] for record in records)
    seen = ", ".join(f"{name} x{entry['views']}" for name, entry in stats.items()) or "nothing"
    header = f"node {node}: {len(records)} views; seen: {seen}"
    cv2.putText(
        sheet,
        _ascii(header)[: sheet_width // 9],
        (gap, 27),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.6,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    for index, tile in enumerate(tiles):
        row, column = divmod(index, columns)
        top = header_height + gap + row * (row_height + gap)
        left = gap + column * (tile_width + gap)
        sheet[top : top + tile.shape[0], left : left + tile.shape[1]] = tile
    return _write_image(Path(output), sheet)
