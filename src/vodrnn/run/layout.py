"""The run folder: every path a run reads or writes, in one place.

::

    OUT/logs/NN.npz             VO log of sequence NN (:class:`~vodrnn.vo.log.VOLog`), its
                                fingerprint in the header (:mod:`vodrnn.run.cache`)
    OUT/vo_poses/NN.txt         the VO trajectory, KITTI format, one pose per log frame (13 columns,
                                frame index first, when the frames do not start at 0)
    OUT/models/NAME.npz         a trained corrector (:mod:`vodrnn.drnn.correctors`)
    OUT/models/NAME.json        its training record, fingerprint and file checksum
    OUT/NAME_poses/NN.txt       the trajectory corrected by corrector NAME
    OUT/results.json, OUT/report.md, OUT/index.html, OUT/figures/   the report
    OUT/dataset/                a rendered dataset, when the demo is asked to keep it
    OUT/.vodrnn.lock            while a run uses the folder: its pid, host and start (:meth:`RunFolder.lock`)

All paths inside a run folder are relative to it, and nothing in it records the
folder's own location, so a run folder can be copied or moved and reused.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from vodrnn.fileio import check_writable, folder_lock

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class RunFolder:
    """The paths of one run folder rooted at ``root``."""

    root: Path

    def __init__(self, root: PathLike) -> None:
        object.__setattr__(self, "root", Path(root))

    def check_writable(self, sequences: Iterable[str] = ()) -> None:
        """Fail early (one line) when the folder, its subfolders and report files, or the log and
        trajectory files of ``sequences`` could not be made or written (a read-only subfolder, a
        file where a folder belongs or the reverse); makes nothing (the folder is made when its
        first file is written, so a run stopped by bad input leaves none)."""
        check_writable(self.root, folder=True)
        for sub in ("logs", "vo_poses", "models", "figures"):
            check_writable(self.root / sub, folder=True)
        for name in ("results.json", "report.md", "index.html"):
            check_writable(self.root / name)
        for seq in sequences:
            check_writable(self.log(seq))
            check_writable(self.vo_poses(seq))

    @contextlib.contextmanager
    def lock(self, read_only: bool = False) -> Iterator[None]:
        """Hold the folder while the block reads and writes it: another run's lock is an InputError
        (:func:`vodrnn.fileio.folder_lock`; nested locks in one process are one; a block that
        writes nothing leaves no folder behind; ``read_only``: a folder that cannot hold a lock
        file is read unlocked)."""
        with folder_lock(self.root, read_only):
            yield

    def log(self, seq: str) -> Path:
        """``logs/SEQ.npz``: the VO log of sequence ``seq`` (:class:`~vodrnn.vo.log.VOLog`)."""
        return self.root / "logs" / f"{seq}.npz"

    def logged_sequences(self) -> list[str]:
        """Names of the sequences with a VO log, sorted."""
        return sorted(p.stem for p in (self.root / "logs").glob("*.npz"))

    def vo_poses(self, seq: str) -> Path:
        """``vo_poses/SEQ.txt``: the VO trajectory of ``seq`` (KITTI poses T_wc [m])."""
        return self.root / "vo_poses" / f"{seq}.txt"

    def model(self, name: str) -> Path:
        """``models/NAME.npz``: the trained corrector ``name``."""
        return self.root / "models" / f"{name}.npz"

    def model_record(self, name: str) -> Path:
        """``models/NAME.json``: the training record of corrector ``name``."""
        return self.root / "models" / f"{name}.json"

    def corrected_folder(self, name: str) -> Path:
        """``NAME_poses/``: the trajectories corrected by corrector ``name``."""
        return self.root / f"{name}_poses"

    def corrected_poses(self, name: str, seq: str) -> Path:
        """``NAME_poses/SEQ.txt``: the trajectory of ``seq`` corrected by ``name`` (KITTI poses T_wc [m])."""
        return self.corrected_folder(name) / f"{seq}.txt"

    @property
    def dataset(self) -> Path:
        """``dataset/``: a rendered dataset, when the demo keeps it."""
        return self.root / "dataset"

    @property
    def results(self) -> Path:
        """``results.json``: the report's figures."""
        return self.root / "results.json"

    @property
    def report(self) -> Path:
        """``index.html``: the HTML report (``report.md`` beside it)."""
        return self.root / "index.html"
