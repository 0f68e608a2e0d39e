"""Safe writing: one writer per workspace, temporary files that name their writer, one-line errors.

- :func:`exclusive` holds a folder's lock file (``.lock``, through ``filelock``) for as long as
  a command writes there; a second run waits, saying for whom, or fails at once when asked not
  to wait (``$REAL2SIM_NO_WAIT=1``). Who holds it is told by an empty marker file,
  ``.real2sim-<pid>-owner.tmp``, made after the lock is taken and removed before it is let go.
- Every temporary file real2sim writes is named ``.real2sim-<pid>-<random>.tmp``: short (a
  255-character target name still fits), never a user's own ``.*.tmp``, and telling whether the
  run that wrote it is still alive, so only a dead run's leftovers are ever swept.
- :func:`cannot_write` turns the OSError of a failed write into a WorkspaceError of one line
  that names the path (cut to :data:`SHOWN_LENGTH` characters) and what to do;
  :func:`write_document` is :func:`documents.write_document` with that error.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import WorkspaceError

if TYPE_CHECKING:
    from filelock import BaseFileLock

TEMPORARY_PREFIX = ".real2sim-"
TEMPORARY_SUFFIX = ".tmp"
_TEMPORARY_NAME = re.compile(r"\.real2sim-(\d+)-[0-9A-Za-z_]+\.tmp")
LOCK_NAME = ".lock"
NO_WAIT_VARIABLE = "REAL2SIM_NO_WAIT"
"""Set to 1 to make a command fail at once, instead of waiting, while another one writes."""
SHOWN_LENGTH = 200
"""How much of a user's path a message shows."""

_held: dict[str, int] = {}
"""How many times this process holds each lock (by the lock file's real path)."""


# --------------------------------------------------------------------------- temporary files


def temporary_prefix() -> str:
    """The start of this process's temporary file names: ``.real2sim-<pid>-``."""
    return f"{TEMPORARY_PREFIX}{os.getpid()}-"


def writer_of(name: str) -> int | None:
    """The pid in a real2sim temporary file's name; None for any other name."""
    match = _TEMPORARY_NAME.fullmatch(name)
    return int(match.group(1)) if match else None


def is_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (on this machine); True when that cannot be told."""
    if pid == os.getpid():
        return True
    if os.name == "nt":  # os.kill(pid, 0) would end the process there: never sweep
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process (EPERM): alive
        return True
    return True


def dead_temporaries(folder: Path, recursive: bool = True) -> list[Path]:
    """real2sim's own temporary files below ``folder`` whose writer is no longer alive."""
    found: list[Path] = []
    if not folder.is_dir():
        return found
    for current, folders, files in os.walk(folder):
        for name in files:
            pid = writer_of(name)
            if pid is not None and not is_alive(pid):
                found.append(Path(current) / name)
        if not recursive:
            folders.clear()
    return found


# --------------------------------------------------------------------------- errors


def shown(path: str | os.PathLike[str]) -> str:
    """``path`` as a message shows it: cut to SHOWN_LENGTH characters."""
    text = os.fspath(path)
    return text if len(text) <= SHOWN_LENGTH else text[:SHOWN_LENGTH] + "..."


def cannot_write(
    path: str | os.PathLike[str], error: OSError, what: str = "write"
) -> WorkspaceError:
    """The one-line WorkspaceError for ``error`` raised while trying to ``what`` ``path``."""
    reason = error.strerror or type(error).__name__
    if error.errno == errno.ENAMETOOLONG:
        advice = "Use a shorter name (at most 255 characters per file or folder name)."
    elif error.errno == errno.ENOSPC:
        advice = "Free some space on that disk, or pass --workspace DIR on another one."
    elif error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        advice = "The folder is read-only for you: pass --workspace DIR somewhere writable."
    else:
        advice = "Check that the folder exists, is writable and has free space."
    return WorkspaceError(f"{shown(path)}: cannot {what} ({reason}). {advice}")


def write_document(document: Mapping[str, Any], path: Path) -> Path:
    """:func:`documents.write_document`, a failed write one WorkspaceError naming ``path``."""
    try:
        return documents.write_document(document, path)
    except OSError as error:
        raise cannot_write(path, error) from None


# --------------------------------------------------------------------------- the lock


def _no_wait_asked() -> bool:
    return os.environ.get(NO_WAIT_VARIABLE, "").strip().lower() in ("1", "true", "yes")


def holders(folder: Path) -> list[int]:
    """The live pids whose owner marker is in ``folder`` (the run holding its lock)."""
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    pids = []
    for name in names:
        if name.endswith("-owner" + TEMPORARY_SUFFIX):
            pid = writer_of(name)
            if pid is not None and is_alive(pid):
                pids.append(pid)
    return sorted(pids)


def _marker(folder: Path) -> Path:
    return folder / f"{temporary_prefix()}owner{TEMPORARY_SUFFIX}"


def _busy_message(folder: Path) -> str:
    pids = holders(folder)
    who = f"the run in PID {pids[0]}" if pids else "another real2sim run"
    return f"waiting for {who} to finish with {shown(folder)}..."


@contextlib.contextmanager
def exclusive(
    folder: Path,
    *,
    wait: bool | None = None,
    on_wait: Callable[[str], None] | None = None,
) -> Iterator[bool]:
    """Hold ``folder``'s lock (re-entrant in one process); yields whether this call made
    ``folder``, which it then removes again on the way out if nothing else was left in it.

    ``wait`` (default: unless ``$REAL2SIM_NO_WAIT`` is set) waits for another run to finish,
    after telling ``on_wait`` whom it waits for; otherwise a WorkspaceError says who writes.
    A folder that cannot be written at all is not locked: nothing can be written there.
    """
    lock_path = folder.absolute() / LOCK_NAME
    # By the real path: two spellings of one folder are one lock (a second flock of it from
    # this process would wait for itself).
    key = os.path.join(os.path.realpath(folder), LOCK_NAME)
    if _held.get(key):
        _held[key] += 1
        try:
            yield False
        finally:
            _held[key] -= 1
        return
    made = _make_folder(folder)
    fail_at_once = _no_wait_asked() if wait is None else not wait
    try:
        lock, remade = _acquire(folder, lock_path, fail_at_once, on_wait)
    except BaseException:  # refused, or interrupted while waiting: leave no folder behind
        if made:
            _remove_if_unused(folder, lock_path)
        raise
    made = made or remade
    _held[key] = 1
    marker = _marker(folder)
    if lock is not None:
        with contextlib.suppress(OSError):
            marker.touch()
    try:
        yield made
    finally:
        del _held[key]
        with contextlib.suppress(OSError):
            marker.unlink()
        if made:
            _remove_if_unused(folder, lock_path)
        if lock is not None:
            lock.release()


def _make_folder(folder: Path) -> bool:
    """Make ``folder`` (and its parents) unless it exists; True when it was made here."""
    if os.path.isdir(folder):
        return False
    try:
        folder.mkdir(parents=True)
    except FileExistsError:
        if not os.path.isdir(folder):
            raise WorkspaceError(
                f"{shown(folder)}: not a folder, so it cannot be a workspace. "
                "Pass --workspace DIR for a folder."
            ) from None
        return False
    except OSError as error:
        raise cannot_write(folder, error, "create the workspace") from None
    return True


def _acquire(
    folder: Path, lock_path: Path, fail_at_once: bool, on_wait: Callable[[str], None] | None
) -> tuple[BaseFileLock | None, bool]:
    """The held ``filelock`` lock on ``lock_path`` (None for a folder that cannot be written),
    and whether ``folder`` had to be made again meanwhile."""
    from filelock import FileLock, Timeout

    lock = FileLock(lock_path)
    told = remade = False
    while True:
        try:
            lock.acquire(timeout=0 if fail_at_once or not told else -1)
            return lock, remade
        except Timeout:
            if fail_at_once:
                pids = holders(folder)
                who = f"the run in PID {pids[0]}" if pids else "another real2sim run"
                raise WorkspaceError(
                    f"{shown(folder)}: {who} is writing this workspace and you asked not to "
                    f"wait ({NO_WAIT_VARIABLE}). Run again when it has finished."
                ) from None
            if on_wait is not None:
                on_wait(_busy_message(folder))
            told = True
        except FileNotFoundError:
            # The run we waited for made the folder and removed it again (its ingest failed).
            remade = _make_folder(folder) or remade
        except OSError as error:
            if error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
                return None, remade
            raise cannot_write(lock_path, error, "lock the workspace") from None


def _remove_if_unused(folder: Path, lock_path: Path) -> None:
    """Remove a folder this run made when only its lock file is left in it."""
    with contextlib.suppress(OSError):
        if set(os.listdir(folder)) <= {LOCK_NAME}:
            with contextlib.suppress(FileNotFoundError):
                lock_path.unlink()
            folder.rmdir()
