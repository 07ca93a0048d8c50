"""What code produced a result: a digest of vodrnn's own source and, in a git checkout, its commit.

The version string alone does not change between releases, so a run folder made by older
code would be reused by newer code with the same version (a changed synthetic world, say,
renders other frames under the same configuration).  The caches' fingerprints therefore
include :func:`source_digest`, and the reports name the code with :func:`describe`.
"""

from __future__ import annotations

import hashlib
import subprocess
from functools import lru_cache
from pathlib import Path

from vodrnn import __version__

#: The package folder whose ``*.py`` files and data files make the source digest.
PACKAGE = Path(__file__).resolve().parent


def _source_files(package: Path = PACKAGE) -> list[Path]:
    """The package's Python files and the files of its ``data/`` folder (the shipped trajectories
    decide what a synthetic source renders), in sorted order."""
    data = [p for p in (package / "data").rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    return sorted({*package.rglob("*.py"), *data})


@lru_cache(maxsize=2)  # the imported package's, and a checkout's that a benchmark compares it with
def source_digest(package: Path = PACKAGE) -> str:
    """SHA-256 (hex) of the package's code and data (:func:`_source_files`): their paths (relative)
    and bytes, in sorted order; ``package``: another copy's folder (e.g. a checkout's
    ``src/vodrnn``), by default the imported one."""
    h = hashlib.sha256()
    for path in _source_files(package):
        h.update(path.relative_to(package).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """Short commit of the git work tree the package is in, with ``+changes`` if its files differ
    from it (an untracked file too: the source digest counts it); None for an installed package
    (or where git is missing)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(PACKAGE), *args], capture_output=True, text=True,
                              check=True, timeout=10).stdout.strip()
    try:
        git("ls-files", "--error-unmatch", "__init__.py")  # not a copy in an ignored folder of a checkout
        commit = git("rev-parse", "--short", "HEAD")
        changed = git("status", "--porcelain", "--untracked-files=normal", "--", ".")
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+changes" if changed else "")


def describe() -> str:
    """``vodrnn VERSION (source DIGEST[, commit COMMIT])``, DIGEST the first 12 hex digits."""
    commit = git_commit()
    return f"vodrnn {__version__} (source {source_digest()[:12]}" + (f", commit {commit})" if commit else ")")
