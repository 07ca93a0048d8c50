"""The one cache rule of a run folder: an artefact is reused when its fingerprint matches.

A fingerprint is the SHA-256 of what an artefact depends on, written as canonical
JSON (sorted keys) plus the bytes of any arrays: the source's identity (the
sequence name, the frame range and a digest of the inputs' content, never an
absolute path), the configuration, the vodrnn version and a digest of vodrnn's source code
(:func:`vodrnn.provenance.source_digest`: the version string does not change with the code).
So a run folder that is copied or moved, or a dataset that is moved, is reused as it is; a
changed configuration, frame range, input file or code is rebuilt.

A VO log keeps its fingerprint in its header; a model keeps it in its record
``models/NAME.json`` together with the SHA-256 of the model file, so that a model
file replaced by another (another corrector's, a truncated one) is noticed.  An
artefact that cannot be read, is of another kind, or has another fingerprint is
rebuilt, and a notice line says so: the library reports notices through a
callback (``notice(text)``) and never prints.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from vodrnn import __version__
from vodrnn.provenance import source_digest

#: ``notice(text)``: one line for people, e.g. "logs/07.npz: ...; running the VO again".
Notice = Callable[[str], None]


def fingerprint(description: dict[str, Any], *arrays: np.ndarray) -> str:
    """SHA-256 (hex) of ``description`` (JSON, the vodrnn version and source digest added) and of ``arrays``."""
    stamped = {"description": description, "vodrnn": __version__, "code": source_digest()}
    h = hashlib.sha256(json.dumps(stamped, sort_keys=True, default=float).encode("utf-8"))
    for arr in arrays:
        a = np.ascontiguousarray(arr)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def stale_reason(saved_code: object, otherwise: str) -> str:
    """Why an artefact's fingerprint differs: made by other code (its stored source digest, or none
    for artefacts from before digests were stored) or ``otherwise``."""
    return "made by another version of vodrnn's code" if saved_code != source_digest() else otherwise


_NONE = "(not set)"  # an entry one of two descriptions lacks (a configuration leaves out its defaults)


def differences(saved: Any, current: Any) -> list[str]:
    """The entries of two JSON-like descriptions that differ, as ``"key old -> new"``, nested keys
    dotted (``"vo.fast_threshold 30 -> 20"``): what a notice of a rebuilt artefact names."""
    def plain(value: Any) -> Any:  # as JSON would store it: tuples as lists, numpy scalars as floats
        return json.loads(json.dumps(value, default=float))

    def walk(old: Any, new: Any, key: str) -> list[str]:
        if isinstance(old, dict) and isinstance(new, dict):
            return [line for k in sorted(old.keys() | new.keys())
                    for line in walk(old.get(k, _NONE), new.get(k, _NONE), f"{key}.{k}" if key else k)]
        return [] if old == new else [f"{key} {_short(old)} -> {_short(new)}"]

    return walk(plain(saved), plain(current), "")


def _short(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return text if len(text) <= 24 else text[:20] + "..."


def changes_text(saved: Any, current: Any, most: int = 3) -> str:
    """The first ``most`` :func:`differences`, joined (with how many more), or "" if there are none."""
    found = differences(saved, current)
    more = f" and {len(found) - most} more" if len(found) > most else ""
    return ", ".join(found[:most]) + more


def file_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def tell(notice: Notice | None, text: str) -> None:
    """Send ``text`` to ``notice`` if there is one."""
    if notice is not None:
        notice(text)


def takes_message(callback: Callable[..., None], n_args: int) -> bool:
    """Whether ``callback`` can be called with ``n_args`` positional arguments, the last a progress
    message (callbacks written before progress had messages take one fewer)."""
    try:
        inspect.signature(callback).bind(*range(n_args))
    except (TypeError, ValueError):  # too many arguments, or no signature to read
        return False
    return True
