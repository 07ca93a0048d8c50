"""Train/test splits of KITTI sequences, as fractions of each sequence's frames.

A :class:`Part` is the frames ``[round(start * N), round(stop * N))`` of a
sequence of N frames (N = the number of ground-truth poses), halves rounded up.
The paper split trains on the first 60 % of 00, 02, 05, 06, 07, 08, 09 and all of
04 and tests on the last 40 % of those seven and all of 10 (the paper's text says
"1", its Table I and the test lengths use 00).  With ``n_train = round(0.6 N)``
(2725 of the 4541 frames of 00) the training part is frames 0 .. n_train-1 and
the test part frames n_train .. N-1.  Rounding reproduces the test lengths of the
paper's Table I to within 1 m; flooring would add about 1 m to 00, 02, 05, 08
and 09.  A test part starts at the ground-truth pose of its first frame.  A
frame pair (k-1, k) belongs to a part when both frames do, so the pair
straddling the cut is in neither.

A split can also be read from a TOML or JSON file::

    name = "mine"
    [[train]]
    sequence = "00"
    start = 0.0
    stop = 0.6
    [[test]]
    sequence = "00"
    start = 0.6          # start and stop default to 0 and 1
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vodrnn.datasets.kitti import check_sequence_name
from vodrnn.errors import InputError
from vodrnn.tables import check_keys, from_table


@dataclass(frozen=True)
class Part:
    """Frames ``[round(start N), round(stop N))`` of sequence ``sequence`` (N frames), halves up."""

    sequence: str
    start: float = 0.0
    stop: float = 1.0

    def __post_init__(self) -> None:
        check_sequence_name(self.sequence)  # it names files: logs/NN.npz, EST/NN.txt
        if not 0.0 <= self.start < self.stop <= 1.0:
            raise ValueError(f"part {self.sequence} needs 0 <= start < stop <= 1, got {self.start}, {self.stop}")

    def frame_range(self, n_frames: int) -> tuple[int, int]:
        """(first, stop) dataset frame indices of the part, stop exclusive."""
        return math.floor(self.start * n_frames + 0.5), math.floor(self.stop * n_frames + 0.5)

    def pair_mask(self, frames: ArrayLike, n_frames: int) -> NDArray[np.bool_]:
        """(M,) frame pairs of a log with frames (M+1,) that lie inside the part."""
        f = np.asarray(frames)
        first, stop = self.frame_range(n_frames)
        inside = (f >= first) & (f < stop)
        return inside[:-1] & inside[1:]


@dataclass(frozen=True)
class Split:
    """Named training and test parts."""

    name: str
    train: tuple[Part, ...]
    test: tuple[Part, ...]

    def check_lengths(self, n_frames: Callable[[str], int]) -> None:
        """InputError naming the first part that holds fewer than two frames (no frame pair) of
        its sequence, whose length ``n_frames(sequence)`` gives."""
        for kind, parts in (("train", self.train), ("test", self.test)):
            for part in parts:
                n = n_frames(part.sequence)
                first, stop = part.frame_range(n)
                if stop - first < 2:
                    raise InputError(f"split {self.name!r}: {kind} part {part.sequence} {part.start:g}.."
                                     f"{part.stop:g} holds {stop - first} of the {n} frames of sequence "
                                     f"{part.sequence}; a part needs two (one frame pair)")


_PAPER_CUT = 0.6
PAPER_SPLIT = Split(
    name="paper",
    train=tuple(Part(s, 0.0, _PAPER_CUT) for s in ("00", "02", "05", "06", "07", "08", "09"))
    + (Part("04"),),
    test=tuple(Part(s, _PAPER_CUT, 1.0) for s in ("00", "02", "05", "06", "07", "08", "09"))
    + (Part("10"),),
)


def split_table(split: Split) -> dict[str, Any]:
    """The split as JSON-compatible data: ``{"name", "train": [{"sequence", "start", "stop"}, ...],
    "test": [...]}`` (as results.json keeps it)."""
    return {"name": split.name, "train": [vars(p) for p in split.train], "test": [vars(p) for p in split.test]}


def is_paper_split(table: Any) -> bool:
    """Whether ``table`` (:func:`split_table`'s form, e.g. read back from results.json) has the
    parts of :data:`PAPER_SPLIT`, whatever its name."""
    def parts(items: Any) -> list[tuple[str, float, float]]:
        return sorted((str(p["sequence"]), float(p["start"]), float(p["stop"])) for p in items)

    paper = split_table(PAPER_SPLIT)
    try:
        return all(parts(table[kind]) == parts(paper[kind]) for kind in ("train", "test"))
    except (KeyError, TypeError, ValueError):  # not a split table
        return False


def _parts(path: os.PathLike[str] | str, items: Any, key: str) -> tuple[Part, ...]:
    if not isinstance(items, list) or not items:
        raise InputError(f"{path}: split needs a non-empty list of [[{key}]] tables")
    return tuple(from_table(Part, item, str(path), f"{key}[{i}]") for i, item in enumerate(items))


def split_from_table(data: Any, where: str, default_name: str) -> Split:
    """A split from its table (keys ``name``, ``train``, ``test``); errors name ``where``."""
    check_keys(data, ("name", "train", "test"), f"{where}:")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise InputError(f"{where}: name must be a string, got {name!r}")
    split = Split(name, _parts(where, data.get("train"), "train"), _parts(where, data.get("test"), "test"))
    _check_disjoint(split, where)
    tested = [part.sequence for part in split.test]
    twice = sorted({seq for seq in tested if tested.count(seq) > 1})
    if twice:  # Table I, results.json and the figures have one row, entry and name a sequence
        raise InputError(f"{where}: sequence {twice[0]} has {tested.count(twice[0])} test parts; a split tests "
                         "each sequence on one part")
    return split


def _check_disjoint(split: Split, where: str) -> None:
    """No two parts of one sequence may share frames (a test frame trained on, a frame counted twice)."""
    labelled = [(f"{key}[{i}]", part) for key, parts in (("train", split.train), ("test", split.test))
                for i, part in enumerate(parts)]
    for j, (label_b, b) in enumerate(labelled):
        for label_a, a in labelled[:j]:
            if a.sequence == b.sequence and a.start < b.stop and b.start < a.stop:
                why = ("test frames would be trained on" if label_a[:5] != label_b[:5]
                       else "their frames would count twice")
                raise InputError(f"{where}: {label_a} ({a.sequence}, {a.start:g}-{a.stop:g}) and {label_b} "
                                 f"({b.sequence}, {b.start:g}-{b.stop:g}) overlap: {why}")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object whose keys are each given once (TOML refuses a repeated key; JSON would keep
    the last without a word); ValueError otherwise."""
    keys = [key for key, _ in pairs]
    twice = sorted({key for key in keys if keys.count(key) > 1})
    if twice:
        raise ValueError(f"key {twice[0]!r} given twice")
    return dict(pairs)


def load_split(path: str | os.PathLike[str]) -> Split:
    """Read a split from a ``.toml`` or ``.json`` file (format in the module docstring)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        data = json.loads(text, object_pairs_hook=_unique_keys) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except OSError as exc:
        raise InputError(f"{path}: cannot read split file ({exc.strerror})") from None
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError and TOMLDecodeError
        raise InputError(f"{path}: not a valid split file ({exc})") from None
    return split_from_table(data, str(path), p.stem)


def get_split(spec: str) -> Split:
    """``"paper"`` or the path of a split file."""
    return PAPER_SPLIT if spec == "paper" else load_split(spec)
