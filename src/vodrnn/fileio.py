"""Atomic file writing (a temporary file in the target folder, then a rename), and folder locks."""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import secrets
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vodrnn.errors import InputError

#: Mode asked for a new file; the process umask takes its bits away, as for ``open(..., "w")``.
_FILE_MODE = 0o666
#: The lock file of a folder that a run writes into (see :func:`folder_lock`).
LOCK_NAME = ".vodrnn.lock"
_HELD: dict[Path, int] = {}  # folders this process holds, and how deeply nested


def utc_timestamp() -> str:
    """The UTC time now, ISO 8601 to the second (``2026-12-22T15:04:24Z``)."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _create_temporary(target: Path) -> Path:
    """Create an empty, uniquely named file next to ``target`` with the mode the umask gives.

    ``tempfile.mkstemp`` creates 0600, and that mode survives the rename: a report or a
    model would then be readable by its owner alone.  Creating with 0666 lets the kernel
    apply the umask, with no process-wide ``os.umask`` call (not thread-safe).
    """
    while True:
        tmp = target.parent / f".{target.stem}.{secrets.token_hex(6)}{target.suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _FILE_MODE))
        except FileExistsError:
            continue
        return tmp


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    Readers never see a half-written file: an interrupted write leaves the old
    file (or none) in place.  The temporary name keeps the target's suffix so that
    libraries that choose a format by extension (numpy, matplotlib) behave.  The
    file ends with the mode the umask gives (e.g. 0644 under umask 022).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = _create_temporary(target)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float (and numpy scalar) as JSON can hold it: null for NaN and inf."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):  # numpy scalars
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json_atomic(path: str | os.PathLike[str], doc: Any) -> None:
    """Write ``doc`` as indented, standard JSON, atomically; a figure with no value (NaN, inf) is null.

    Python's ``json`` writes NaN as a bare ``NaN``, which JSON does not allow (``jq``, browsers and
    most other readers reject the file).
    """
    write_text_atomic(path, json.dumps(_strict(doc), indent=2, allow_nan=False) + "\n")


def check_writable(path: str | os.PathLike[str], folder: bool = False, label: str = "") -> Path:
    """Fail now, with one line, if ``path`` could not be written later; returns it as a Path.

    Parameters
    ----------
    path : an output file, or with ``folder=True`` an output folder; it and its parents
        need not exist yet.
    label : how the user gave it (e.g. ``"--json"``), put before the path in the message.

    Raises
    ------
    InputError
        When ``path`` is a folder where a file is wanted (or the reverse), or the nearest
        existing parent is not a folder or does not let us create a file (probed with a
        real temporary file: permissions alone do not tell, e.g. for root or read-only mounts).
    """
    target = Path(path)
    where = f"{label} {target}" if label else str(target)
    if target.exists() and target.is_dir() != folder:
        raise InputError(f"{where}: is a {'file' if folder else 'folder'}; give a "
                         f"{'folder' if folder else 'file name'}")
    existing = target if folder else target.parent
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{where}: cannot be written ({existing} is not a folder)")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise InputError(f"{where}: cannot be written in {existing} ({exc.strerror})") from None
    return target


def check_not_input(path: str | os.PathLike[str], inputs: dict[str, str | os.PathLike[str] | None],
                    label: str) -> None:
    """InputError if the output file ``path`` would overwrite one of ``inputs`` (option -> a file,
    or a folder of trajectories ``NN.txt`` / ``NN.tum``, digits before the suffix): that file
    itself, or a trajectory's name in that folder."""
    target = Path(path).resolve()
    for option, given in inputs.items():
        if given is None:
            continue
        source = Path(given).resolve()
        named = target.suffix in (".txt", ".tum") and target.stem.isdigit()
        if target == source or (source.is_dir() and target.parent == source and named):
            what = "file" if target == source else "folder's trajectory name"
            raise InputError(f"{label} {path}: is the {option} {what}; give the output a file of its own")


def require_folder(path: str | os.PathLike[str], label: str, holding: str) -> Path:
    """``path`` as a Path if it is a folder, else an InputError saying whether it is missing or a
    file (``label``: the option, ``holding``: what the folder should hold)."""
    folder = Path(path)
    if folder.is_dir():
        return folder
    state = "is a file; give a folder" if folder.exists() else "folder not found"
    raise InputError(f"{folder}: {label} {state} (it needs a folder of {holding})")


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str], read_only: bool = False) -> Iterator[None]:
    """Hold ``folder`` for this process (all its threads) while the block runs.

    An advisory lock (``flock``) on ``folder/.vodrnn.lock``: a second process that asks for
    the same folder gets an :class:`InputError` at once, naming the holder (its pid, host and
    start, which the file records), instead of both writing into one run folder.  The system
    releases the lock when its process ends, however it ends (after a SIGKILL the file stays,
    and the next run takes it over).  At the end of the block the file is removed, and so are
    the folders this call made if the block left them empty (a run refused for bad input
    leaves nothing).  Nested locks of one folder in one process are one lock (the outermost
    block must end last: it releases the lock).  A folder where no lock file exists or can be
    made (not writable) is an :class:`InputError`, unless ``read_only`` (a block that only
    reads the folder): then it runs unlocked, as it would have to run on a read-only copy.
    """
    path = Path(folder).resolve()
    if path in _HELD:
        _HELD[path] += 1
        try:
            yield
        finally:
            _HELD[path] -= 1
        return
    made = [p for p in (path, *path.parents) if not p.exists()][::-1]  # outermost first
    try:
        fd = _acquire(path, str(folder))
    except _Unlockable:
        if not read_only:
            raise
        yield
        return
    _HELD[path] = 1
    try:
        yield
    finally:
        del _HELD[path]
        with contextlib.suppress(OSError):
            os.unlink(path / LOCK_NAME)  # while still held: _acquire checks it locked the file in place
        os.close(fd)  # releases the lock
        for folder_made in reversed(made):
            try:
                folder_made.rmdir()
            except OSError:  # not empty: the run wrote there (or another run came in)
                break


class _Unlockable(InputError):
    """No lock file could be opened or locked in the folder (not writable, not a file, ...)."""


def _acquire(path: Path, where: str) -> int:
    """An open descriptor of ``path/LOCK_NAME`` that this process holds the flock of."""
    lock = path / LOCK_NAME
    while True:
        cannot = f"{where}: cannot be locked for this run ({lock}: "
        try:
            path.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, _FILE_MODE)
        except FileNotFoundError:
            continue  # the last holder removed its empty folder as we came: make it again
        except PermissionError as exc:
            try:  # another user's lock file, left by a killed run: flock works read-only
                fd = os.open(lock, os.O_RDONLY | os.O_NOFOLLOW)
            except OSError:  # none, and none can be made here: the folder is not ours to write
                raise _Unlockable(f"{cannot}{exc.strerror})") from None
        except OSError as exc:
            raise _Unlockable(f"{cannot}{exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 300, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            if isinstance(exc, BlockingIOError):
                raise InputError(f"{where}: in use by another vodrnn run ({holder}); wait for it to end "
                                 "(a run folder is written by one run at a time)") from None
            raise _Unlockable(f"{cannot}{exc.strerror})") from None
        try:
            in_place = os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            in_place = False
        if in_place:
            since = utc_timestamp()
            text = f"pid {os.getpid()} on {socket.gethostname()}, since {since}\n".encode()
            with contextlib.suppress(OSError):  # a read-only descriptor records nothing
                os.pwrite(fd, text, 0)  # before the truncation: a reader never sees an empty file
                os.ftruncate(fd, len(text))
            return fd
        os.close(fd)  # the holder removed this file as it let go: lock the one now in place
