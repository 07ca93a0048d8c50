"""Atomic file writing: a temporary file in the target folder, then a rename."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

#: Mode asked for a new file; the process umask takes its bits away, as for ``open(..., "w")``.
_FILE_MODE = 0o666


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
