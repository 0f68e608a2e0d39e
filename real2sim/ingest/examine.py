"""What becomes of each candidate file: its previous outcome reused, or read, hashed, decoded."""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import threading
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from PIL import Image

from real2sim import documents
from real2sim.ingest.decode import (
    decode_failure_reason,
    decode_photo,
    is_whole_picture,
    may_be_original_bytes,
    photo_formats,
    unidentified_reason,
)
from real2sim.ingest.names import path_key
from real2sim.ingest.rejections import (
    DUPLICATE_PREFIX,
    REUSABLE_REJECTIONS,
    Reason,
    rejection_entry,
)
from real2sim.ingest.walk import Candidate
from real2sim.ingest.working_copy import working_scale, working_size, write_working_copy


@dataclass(frozen=True)
class Outcome:
    """What became of one file."""

    record: dict[str, Any] | None
    """The image record, or None when the file was rejected."""
    rejection: dict[str, Any] | None
    read: bool
    """The file was read this run."""
    reused: bool
    """The record or rejection came from the previous document."""
    warnings: tuple[str, ...] = ()
    """What this run repaired for the file (a working copy made again)."""

    @property
    def path(self) -> str:
        return str((self.record or self.rejection or {}).get("path"))


class _Previous:
    """The previous capture document, indexed for reuse."""

    def __init__(self, document: Mapping[str, Any] | None) -> None:
        self.images: dict[str, Mapping[str, Any]] = {}
        self.rejected: dict[str, Mapping[str, Any]] = {}
        self.by_sha: dict[str, Mapping[str, Any]] = {}
        if not document or document.get("format") != documents.FORMAT_PREFIX + "capture":
            return
        for record in document.get("images") or ():
            if isinstance(record, Mapping) and isinstance(record.get("path"), str):
                self.images[record["path"]] = record
                self.by_sha.setdefault(str(record.get("sha256")), record)
        for entry in document.get("rejected") or ():
            if isinstance(entry, Mapping) and isinstance(entry.get("path"), str):
                self.rejected[entry["path"]] = entry


@dataclass(frozen=True)
class _Context:
    """What every worker shares during one run: where copies go, their size, the last run."""

    working_dir: Path
    max_size: int
    previous: _Previous
    # The first answer for each working copy is kept for the whole run: worker threads
    # re-create missing copies while others ask, and reuse must not depend on that timing.
    _fits: dict[str, bool] = field(default_factory=dict)
    _fits_lock: threading.Lock = field(default_factory=threading.Lock)

    def working_copy_fits(self, record: Mapping[str, Any]) -> bool:
        """The record's working copy was on disk when first asked, at the size this run's
        max_size asks for."""
        key = str(record.get("working_copy"))
        with self._fits_lock:
            if key not in self._fits:
                self._fits[key] = self._working_copy_on_disk(record)
            return self._fits[key]

    def _working_copy_on_disk(self, record: Mapping[str, Any]) -> bool:
        try:
            wanted = working_size(int(record["width"]), int(record["height"]), self.max_size)
            if wanted != (record["working_width"], record["working_height"]):
                return False
            copy = self.working_dir / str(record["working_copy"])
            return copy.is_file() and _still_serves(copy.read_bytes(), record)
        except (KeyError, TypeError, ValueError, OSError):
            return False

    def reuse(self, candidate: Candidate, size: int, mtime_ns: int) -> Outcome | None:
        """The previous run's outcome for an unchanged file, where it still holds."""

        def unchanged(entry: Mapping[str, Any]) -> bool:
            return entry.get("bytes") == size and entry.get("mtime_ns") == mtime_ns

        record = self.previous.images.get(candidate.path)
        if record is not None:
            if unchanged(record) and self.working_copy_fits(record):
                return Outcome({**record, "node": candidate.node}, None, read=False, reused=True)
            return None
        entry = self.previous.rejected.get(candidate.path)
        if entry is None or not unchanged(entry):
            return None
        reason = str(entry.get("reason"))
        if reason.startswith(DUPLICATE_PREFIX):
            # The same bytes as a kept image, hence its record apart from where it lives.
            twin = self.previous.by_sha.get(str(entry.get("sha256")))
            if twin is None or not self.working_copy_fits(twin):
                return None
            moved = {
                **twin,
                "path": candidate.path,
                "node": candidate.node,
                "bytes": size,
                "mtime_ns": mtime_ns,
            }
            return Outcome(moved, None, read=False, reused=True)
        reusable = reason in REUSABLE_REJECTIONS or (
            reason == Reason.UNSUPPORTED_FORMAT and "HEIF" not in photo_formats()
        )
        if reusable:
            return Outcome(None, {**entry, "node": candidate.node}, read=False, reused=True)
        return None


def _still_serves(copy: bytes, record: Mapping[str, Any]) -> bool:
    """The working copy's bytes are still what ingestion made: the original's own bytes (the
    sha256 the capture records), or a whole picture of the recorded size.

    The capture records no hash for a re-encoded copy, so a JPEG changed inside but still
    whole is only found when the photo is read again (``build --force``). A copy that may be
    the original's bytes and does not hash like them is read again too: decoding the photo
    tells whether it was re-encoded after all (a greyscale JPEG) or damaged.
    """
    if may_be_original_bytes(record):
        return hashlib.sha256(copy).hexdigest() == record["sha256"]
    return is_whole_picture(copy, (int(record["working_width"]), int(record["working_height"])))


def _rejected(
    path: str, node: str | None, reason: Reason, detail: str, *, read: bool = False, **facts: Any
) -> Outcome:
    """The outcome of a file rejected this run (``facts``: its size, mtime and hash if known)."""
    return Outcome(
        None, rejection_entry(path, node, reason, detail, **facts), read=read, reused=False
    )


def _examine(candidate: Candidate, context: _Context) -> Outcome:
    """Everything about one file: reuse its previous outcome, or read, hash and decode it."""
    path, node = candidate.path, candidate.node
    try:
        info = os.stat(candidate.absolute)
    except OSError as error:
        detail = f"cannot read it: {error.strerror or error}"
        if os.path.islink(candidate.absolute):
            with contextlib.suppress(OSError):
                detail = f"a broken symbolic link (to {os.readlink(candidate.absolute)})"
        return _rejected(path, node, Reason.UNREADABLE, detail)
    if not stat.S_ISREG(info.st_mode):
        # Never open these: reading a FIFO blocks until something writes to it.
        return _rejected(
            path, node, Reason.UNREADABLE, "not a regular file (a FIFO, socket or device)"
        )
    if info.st_size == 0:
        return _rejected(
            path,
            node,
            Reason.EMPTY_FILE,
            "the file has 0 bytes",
            size=0,
            mtime_ns=info.st_mtime_ns,
        )
    reused = context.reuse(candidate, info.st_size, info.st_mtime_ns)
    if reused is not None:
        return reused
    try:
        with open(candidate.absolute, "rb") as handle:
            info = os.fstat(handle.fileno())  # describe the bytes actually read
            data = handle.read()
    except OSError as error:
        return _rejected(
            path, node, Reason.UNREADABLE, f"cannot read it: {error.strerror or error}"
        )
    return _decode(candidate, data, info.st_mtime_ns, context)


def _decode(candidate: Candidate, data: bytes, mtime_ns: int, context: _Context) -> Outcome:
    """Hash and decode one file's bytes and write its working copy: its record, or why not."""
    path, node = candidate.path, candidate.node
    sha256 = hashlib.sha256(data).hexdigest()
    facts = {"size": len(data), "mtime_ns": mtime_ns, "sha256": sha256}
    try:
        decoded = decode_photo(data, context.max_size)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as error:
        return _rejected(path, node, Reason.DECOMPRESSION_BOMB, str(error), read=True, **facts)
    except Image.UnidentifiedImageError:
        reason, detail = unidentified_reason(data)
        return _rejected(path, node, reason, detail, read=True, **facts)
    except MemoryError:
        raise
    except Exception as error:
        # Pillow reports damaged data with many exception types (OSError, SyntaxError,
        # ValueError, struct.error, ...): whatever goes wrong decoding these bytes is theirs.
        reason, detail = decode_failure_reason(data, error)
        return _rejected(path, node, reason, detail, read=True, **facts)
    orientation = decoded.exif["orientation"]
    width, height = decoded.stored_size
    if orientation in (5, 6, 7, 8):  # the transposing orientations
        width, height = height, width
    working_width, working_height = working_size(width, height, context.max_size)
    relative = f"{sha256[:2]}/{sha256}-{working_width}x{working_height}.{decoded.extension}"
    warnings: tuple[str, ...] = ()
    if write_working_copy(context.working_dir / relative, decoded.working):
        warnings = (
            f"{path}: its working copy {relative} did not hold what the photo gives (it was "
            "changed after it was made, or made by another Pillow version); made it again.",
        )
    record = {
        "path": path,
        "node": node,
        "sha256": sha256,
        "bytes": len(data),
        "mtime_ns": mtime_ns,
        "format": decoded.format,
        "width": width,
        "height": height,
        "exif": decoded.exif,
        "working_copy": relative,
        "working_width": working_width,
        "working_height": working_height,
        "scale": working_scale(width, height, context.max_size),
    }
    return Outcome(record, None, read=True, reused=False, warnings=warnings)


def examine_all(
    candidates: Sequence[Candidate],
    working_dir: Path,
    max_size: int,
    previous: Mapping[str, Any] | None,
    workers: int,
    progress: Callable[[int, int], None] | None,
) -> list[Outcome]:
    """The outcome of every candidate in sorted path order, examined by ``workers`` threads;
    ``previous`` (the last capture document) spares reading files that have not changed."""
    context = _Context(working_dir, max_size, _Previous(previous))
    total = len(candidates)
    if progress:
        progress(0, total)
    photo_formats()  # load Pillow's plugins once, before the threads race to do it
    outcomes: list[Outcome] = []
    # Pillow warns (DecompressionBombWarning) above MAX_IMAGE_PIXELS and raises above twice
    # that. For this run the warning is an error too, so both reject the file before decoding.
    # The filter is set once, around the whole pool, not in each thread: the filter list is
    # global, and catch_warnings entered and left by several threads at once can leave the
    # wrong filters behind for the rest of the program.
    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="ingest") as pool:
            # Submitting inside the try: a Ctrl-C that lands while a job is being submitted
            # must also cancel the others (else shutdown waits on jobs that were never needed).
            try:
                futures = [pool.submit(_examine, candidate, context) for candidate in candidates]
                for done, future in enumerate(as_completed(futures), start=1):
                    outcomes.append(future.result())
                    if progress:
                        progress(done, total)
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    return sorted(outcomes, key=lambda outcome: path_key(outcome.path))
