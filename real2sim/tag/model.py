"""Which detection model: found or downloaded; its format, sha256 and class ids."""

from __future__ import annotations

import contextlib
import difflib
import json
import os
import re
import socket
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from real2sim import documents
from real2sim.errors import InputError, ModelUnavailable

DEFAULT_MODEL = "yolov8n.pt"
"""What ultralytics calls its default detector; downloaded by ultralytics when not present."""
MODEL_ENVIRONMENT_VARIABLE = "REAL2SIM_MODEL"
"""The model to use when ``--model`` is not given (a path or an ultralytics model name)."""
NO_MODEL_WORDS = ("none", "off")
"""``--model none`` (or ``REAL2SIM_MODEL=none``): no detector, so ``build`` skips tagging."""
SHIPPED_MODEL = Path(__file__).resolve().parent.parent / "models" / "yolov8n_int8.tflite"
"""The offline default shipped in the package: Ultralytics' YOLOv8n (COCO, 80 classes) as an
int8 TFLite export, AGPL-3.0 like ultralytics itself (see LICENSE). Used when neither
``--model`` nor ``$REAL2SIM_MODEL`` is set and ``yolov8n.pt`` is neither here nor downloadable,
so a machine without network still tags."""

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
    ask would patch Pillow for the whole process (see real2sim.imaging.pillow_open)."""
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


def import_ultralytics() -> None:
    """Import ultralytics with its logger on stderr. It logs to the stdout of the moment it is
    imported, and on a fresh machine its import says "Creating new Ultralytics Settings file":
    on stdout that would come before ``--json``'s result."""
    if "ultralytics" in sys.modules:
        return
    with contextlib.redirect_stdout(sys.stderr):
        import ultralytics  # noqa: F401


def _download(name: str, origin: str) -> str:
    import_ultralytics()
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

    ``name`` (from ``--model``), else ``$REAL2SIM_MODEL``, else ``yolov8n.pt`` (local, or
    downloaded where there is network), else the shipped :data:`SHIPPED_MODEL`. A path must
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
        return _default_model()
    if requested.lower() in NO_MODEL_WORDS:
        raise ModelUnavailable(
            f"no detector ({origin}: {requested!r}), so nothing is tagged and rooms come only "
            "from folder names and the manifest. Leave the option out to use the shipped "
            "offline YOLOv8n, or name a model."
        )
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


def names_a_model(name: str | None) -> bool:
    """Whether the user named a model (``--model``, else ``$REAL2SIM_MODEL``) that is not
    "none": such a model must load, or the run fails with the reason (never a silent skip)."""
    chosen = (name or "").strip() or os.environ.get(MODEL_ENVIRONMENT_VARIABLE, "").strip()
    return bool(chosen) and chosen.lower() not in NO_MODEL_WORDS


def _default_model() -> str:
    """``yolov8n.pt`` where it is local or can be downloaded, else the shipped int8 export."""
    origin = f"the default, as neither --model nor ${MODEL_ENVIRONMENT_VARIABLE} is set"
    weights_dir = _ultralytics_weights_dir()
    for folder in (Path.cwd(), weights_dir):
        if folder is not None and (folder / DEFAULT_MODEL).is_file():
            return str(folder / DEFAULT_MODEL)
    if network_available():
        with contextlib.suppress(ModelUnavailable):
            return _download(DEFAULT_MODEL, origin)
    if SHIPPED_MODEL.is_file():
        return str(SHIPPED_MODEL)
    raise ModelUnavailable(
        f"no local weights for the default model {DEFAULT_MODEL!r} ({origin}), no network to "
        f"download it, and the shipped {SHIPPED_MODEL.name} is missing from {SHIPPED_MODEL.parent}"
        f" (reinstall real2sim). {_FIX}."
    )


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


def _normalise_class(name: str) -> str:
    return re.sub(r"[\s_]+", " ", name.strip().lower())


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
