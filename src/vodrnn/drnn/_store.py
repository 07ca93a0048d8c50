"""One-file model storage: named numpy arrays plus a JSON header in an ``.npz``, no pickle."""

from __future__ import annotations

import json
import os
import zipfile
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError
from vodrnn.fileio import atomic_path

MODEL_FORMAT = "vodrnn.corrector/1"


def save_model(path: str | os.PathLike[str], header: dict[str, Any],
               arrays: dict[str, NDArray[Any]]) -> None:
    """Write ``header`` (JSON-serialisable) and ``arrays`` to ``path`` atomically."""
    text = json.dumps({**header, "format": MODEL_FORMAT}).encode("utf-8")
    with atomic_path(path) as tmp:
        np.savez(tmp, header=np.frombuffer(text, dtype=np.uint8), **arrays)


def load_model(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a file written by :func:`save_model`; anything else is an :class:`InputError`."""
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(bytes(data["header"]).decode("utf-8"))
            arrays = {name: data[name] for name in data.files if name != "header"}
    except FileNotFoundError:
        raise InputError(f"{path}: model file not found") from None
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a readable model file ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != MODEL_FORMAT:
        found = header.get("format") if isinstance(header, dict) else None
        raise InputError(f"{path}: model format {found!r}, expected {MODEL_FORMAT!r}")
    return header, arrays


def require(path: str | os.PathLike[str], arrays: dict[str, NDArray[Any]],
            shapes: dict[str, tuple[int, ...]]) -> None:
    """Check that ``arrays`` holds finite arrays of the given shapes, else :class:`InputError`."""
    for name, shape in shapes.items():
        arr = arrays.get(name)
        if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
            got = None if arr is None else arr.shape
            raise InputError(f"{path}: model array {name!r} missing, non-finite or of shape {got}, "
                             f"expected {shape}")
