"""Model files: the corrector format of the one npz+JSON store (:mod:`vodrnn.store`)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError
from vodrnn.store import load_npz, save_npz

MODEL_FORMAT = "vodrnn.corrector/1"


def save_model(path: str | os.PathLike[str], header: dict[str, Any],
               arrays: dict[str, NDArray[Any]]) -> None:
    """Write a model's ``header`` and ``arrays`` to ``path`` atomically."""
    save_npz(path, MODEL_FORMAT, header, arrays)


def load_model(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a file written by :func:`save_model`; anything else is an :class:`InputError`."""
    return load_npz(path, MODEL_FORMAT, "model file")


def require(path: str | os.PathLike[str], arrays: dict[str, NDArray[Any]],
            shapes: dict[str, tuple[int, ...]]) -> None:
    """Check that ``arrays`` holds finite arrays of the given shapes, else :class:`InputError`."""
    for name, shape in shapes.items():
        arr = arrays.get(name)
        if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
            got = None if arr is None else arr.shape
            raise InputError(f"{path}: model array {name!r} missing, non-finite or of shape {got}, "
                             f"expected {shape}")
