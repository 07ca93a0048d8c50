"""The run folder: every path a run reads or writes, in one place.

::

    OUT/logs/NN.npz             VO log of sequence NN (:class:`~vodrnn.vo.log.VOLog`), its
                                fingerprint in the header (:mod:`vodrnn.run.cache`)
    OUT/vo_poses/NN.txt         the VO trajectory, KITTI format, one pose per log frame
    OUT/models/NAME.npz         a trained corrector (:mod:`vodrnn.drnn.correctors`)
    OUT/models/NAME.json        its training record, fingerprint and file checksum
    OUT/NAME_poses/NN.txt       the trajectory corrected by corrector NAME
    OUT/results.json, OUT/report.md, OUT/index.html, OUT/figures/   the report
    OUT/dataset/                a rendered dataset, when the demo is asked to keep it

All paths inside a run folder are relative to it, and nothing in it records the
folder's own location, so a run folder can be copied or moved and reused.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from vodrnn.errors import InputError

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class RunFolder:
    """The paths of one run folder rooted at ``root``."""

    root: Path

    def __init__(self, root: PathLike) -> None:
        object.__setattr__(self, "root", Path(root))

    def check_writable(self) -> None:
        """Fail early (one line) when the folder cannot be made or written."""
        if self.root.exists() and not self.root.is_dir():
            raise InputError(f"{self.root}: exists and is not a folder")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{self.root}: cannot create the run folder ({exc.strerror})") from None
        if not os.access(self.root, os.W_OK):
            raise InputError(f"{self.root}: run folder not writable")

    def log(self, seq: str) -> Path:
        return self.root / "logs" / f"{seq}.npz"

    def logged_sequences(self) -> list[str]:
        """Names of the sequences with a VO log, sorted."""
        return sorted(p.stem for p in (self.root / "logs").glob("*.npz"))

    def vo_poses(self, seq: str) -> Path:
        return self.root / "vo_poses" / f"{seq}.txt"

    def model(self, name: str) -> Path:
        return self.root / "models" / f"{name}.npz"

    def model_record(self, name: str) -> Path:
        return self.root / "models" / f"{name}.json"

    def corrected_poses(self, name: str, seq: str) -> Path:
        return self.root / f"{name}_poses" / f"{seq}.txt"

    @property
    def dataset(self) -> Path:
        return self.root / "dataset"

    @property
    def results(self) -> Path:
        return self.root / "results.json"

    @property
    def report(self) -> Path:
        return self.root / "index.html"
