"""Running the model: worker threads fed by an image-reading thread, ultralytics kept quiet."""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import threading
from collections.abc import Generator, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.errors import InputError, ModelUnavailable
from real2sim.tag.config import TagConfig, _requested_classes
from real2sim.tag.images import _Image
from real2sim.tag.model import _FIX, class_ids, import_ultralytics, model_format

if TYPE_CHECKING:
    import numpy as np

# Tasks whose results carry boxes (Results.boxes); classification and OBB models do not.
_BOX_TASKS = frozenset({"detect", "segment", "pose"})


class _Detector:
    """One copy of the model with the run's settings; ``detect`` takes decoded BGR images.

    Constructing it only opens the model file; ultralytics builds its predictor (and the
    interpreter or network) on the first prediction, so copies load in their own threads.
    """

    def __init__(self, model_path: str, config: TagConfig) -> None:
        import_ultralytics()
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
