"""The one file store of vodrnn: named numpy arrays plus a JSON header in one ``.npz``, no pickle.

VO logs (:mod:`vodrnn.vo.log`) and trained correctors (:mod:`vodrnn.drnn.correctors`)
are both written here.  The header is stored as a UTF-8 byte array named ``header``
and carries a ``format`` string (e.g. ``"vodrnn.volog/1"``), so a file is loaded with
``allow_pickle=False`` (safe to open from strangers) and a file of another kind is
recognised as such.  Every failure to read is one :class:`~vodrnn.errors.InputError`
naming the file and what is wrong with it (missing, not an archive, truncated,
another format), never numpy's own message (which suggests ``allow_pickle``).
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError
from vodrnn.fileio import atomic_path

PathLike = str | os.PathLike[str]


def save_npz(path: PathLike, format: str, header: dict[str, Any], arrays: dict[str, NDArray[Any]],
             compress: bool = False) -> None:
    """Write ``header`` (JSON-serialisable, ``format`` added) and ``arrays`` to ``path`` atomically.

    The file is written through a handle, so numpy never appends ``.npz`` to a name
    that lacks it: the file is exactly ``path``.
    """
    text = json.dumps({**header, "format": format}).encode("utf-8")
    save = np.savez_compressed if compress else np.savez
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        save(fh, header=np.frombuffer(text, dtype=np.uint8), **arrays)


def load_npz(path: PathLike, format: str, what: str) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a file written by :func:`save_npz` with this ``format``; returns (header, arrays).

    ``what`` names the kind of file in error messages (e.g. ``"VO log"``, ``"model file"``).
    """
    if os.path.isdir(path):
        raise InputError(f"{path}: is a folder, expected a {what}")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise InputError(f"{path}: not a {what} (a single numpy array, not an .npz archive)")
        with data:
            if "header" not in data.files:
                raise InputError(f"{path}: not a {what} (an .npz archive without a vodrnn header)")
            header = json.loads(bytes(data["header"]).decode("utf-8"))
            arrays = {name: data[name] for name in data.files if name != "header"}
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except PermissionError:
        raise InputError(f"{path}: {what} not readable (permission denied)") from None
    except (zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise InputError(f"{path}: truncated or corrupt {what} ({exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise InputError(f"{path}: not a {what} (its header is not JSON)") from None
    except (OSError, ValueError):
        # numpy's ValueError here is "pickled data": the file is not an archive of arrays
        raise InputError(f"{path}: not a {what} (not an .npz archive)") from None
    found = header.get("format") if isinstance(header, dict) else None
    if found != format:
        raise InputError(f"{path}: not a {what} (format {found!r}, expected {format!r})")
    return header, arrays
