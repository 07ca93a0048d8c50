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
            shapes: dict[str, tuple[int, ...]], nonzero: tuple[str, ...] = ()) -> None:
    """Check that ``arrays`` holds finite real arrays of the given shapes, with no zero in the
    arrays named in ``nonzero`` (gains a prediction divides by), else :class:`InputError`."""
    for name, shape in shapes.items():
        arr = arrays.get(name)
        real = arr is not None and arr.dtype.kind in "biuf"
        if not real or arr.shape != shape or not np.all(np.isfinite(arr)) or (name in nonzero and np.any(arr == 0)):
            got = None if arr is None else f"{arr.dtype} {arr.shape}"
            zero = " or zero" if name in nonzero else ""
            raise InputError(f"{path}: model array {name!r} missing, not numbers, non-finite{zero} or of shape "
                             f"{got}, expected {shape}")


def shrink(value: Any) -> float:
    """A model header's shrink towards the VO as a float in [0, 1]; ValueError otherwise (a NaN
    shrink would make every prediction NaN)."""
    s = float(value)
    if not 0.0 <= s <= 1.0:
        raise ValueError(f"shrink {value!r} is not a number in [0, 1]")
    return s
