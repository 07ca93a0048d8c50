"""Image sources: where a run's sequences come from, opened and checked once.

A source answers, for each of its sequences: how many frames there are, the
ground truth (or None), its identity for the cache (content, never an absolute
path) and a *VO job*, a small picklable description of the work that turns its
frames into a :class:`~vodrnn.vo.log.VOLog` in any worker process (or on a Ray
node).  Stages ask a source what it offers instead of assuming it:
``has_moments`` says whether its logs carry the feature moments (a source of
another VO's trajectories has rotation increments only, so correctors that read
moments cannot train on it).

Sources here:

:class:`KittiSource`
    A KITTI odometry folder (``sequences/NN/image_0``, ``calib.txt``, ``poses/NN.txt``):
    every sequence is opened and checked when the source is made (missing folders,
    counts, image sizes), and what was checked is what the jobs use.
:class:`SyntheticSource`
    Stretches of the shipped KITTI trajectories rendered on the fly and streamed
    straight into the VO: no image is written or read back.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets.kitti import (Calibration, Sequence as KittiSequence, principal_point_inside, read_image,
                                   read_poses)
from vodrnn.errors import InputError
from vodrnn.run.cache import file_digest, fingerprint
from vodrnn.vo.log import VOLog

PathLike = str | os.PathLike[str]
FloatArray = NDArray[np.float64]
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The last chunk of every complete PNG file (length 0, "IEND", its CRC).
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"
#: How far from a PNG file's end its IEND chunk is looked for [bytes] (some writers append bytes).
_PNG_END_WITHIN = 1024


class VOJob(Protocol):
    """A picklable description of one sequence's VO work (what a worker process receives).

    ``run(report)`` does the work and returns the log; for image sources it runs the
    images through :class:`~vodrnn.vo.pipeline.MonocularVO` (:func:`run_images`).
    """

    name: str
    frames: range
    config: dict[str, Any]

    def run(self, report: Callable[[int, int], None] | None) -> VOLog:
        """Do the work: the log of the frame pairs of ``frames`` (len(frames) - 1 rows);
        ``report(done, total)`` counts frames."""

    def calibration(self) -> Calibration:
        """The sequence's calibration (K of camera 0 [px])."""

    def images(self) -> Iterator[NDArray[np.uint8]]:
        """The (H, W) uint8 grayscale images of ``frames``, one at a time."""

    def poses(self) -> FloatArray | None:
        """Ground-truth T_wc (N, 4, 4) [m] of every frame of the sequence, indexed by dataset frame
        (not only ``frames``: the step lengths of the ground-truth scale), or None."""

    def source(self) -> dict[str, Any]:
        """The source's identity of these frames, for the log's header (:meth:`Source.identity`)."""


class GroundTruth(Protocol):
    """Ground-truth poses by sequence (every source is one; so is a folder of pose files)."""

    def ground_truth(self, seq: str) -> FloatArray | None:
        """Ground-truth poses (N, 4, 4) T_wc [m] (camera 0 to world) of every frame 0..N-1 of ``seq``,
        or None where there is none.  World is the first camera frame: KITTI's pose 0 is the
        identity to rounding (a pose file is taken as it is, not rebased); a synthetic stretch's
        is rebased to the identity."""


class Source(GroundTruth, Protocol):
    """What the stages need from a source of sequences."""

    #: One line for the report (e.g. "KITTI folder data/kitti").
    description: str
    #: Whether its VO logs carry the feature moments (inputs 4-11 of the DRNN).
    has_moments: bool
    #: Whether its logs come from vodrnn's own VO (False: another VO's trajectories).
    runs_vo: bool

    def sequences(self) -> tuple[str, ...]:
        """Names of the sequences the source offers (e.g. ``("00", "05")``), in its order."""

    def n_frames(self, seq: str) -> int:
        """Number N of frames of ``seq`` (dataset frames 0..N-1); an unknown ``seq`` is an InputError."""

    def follows_kitti(self) -> bool:
        """Whether its data are KITTI's or follow KITTI's trajectories (the report then carries
        :data:`~vodrnn.datasets.synthetic.trajectories.KITTI_ATTRIBUTION`); optional (see
        :func:`follows_kitti`)."""

    def identity(self, seq: str, frames: range) -> dict[str, Any]:
        """What the VO log of ``frames`` of ``seq`` depends on, for the cache key: JSON-serialisable
        content (digests, names, parameters), never an absolute path."""

    def vo_job(self, seq: str, frames: range, config: dict[str, Any]) -> VOJob:
        """The picklable VO work on dataset frames ``frames`` (consecutive) of ``seq`` with the VO
        configuration ``config`` (:meth:`vodrnn.vo.config.VOConfig.to_dict`)."""

    def frames_origin(self, seq: str, first: int, last: int) -> str:
        """Where frames ``first..last`` of ``seq`` come from, for the report ("" = the dataset's own)."""
        ...


@dataclass(frozen=True)
class PoseFolder:
    """Ground truth from a folder of KITTI pose files ``DIR/NN.txt``."""

    folder: Path

    def ground_truth(self, seq: str) -> FloatArray:
        """Poses (N, 4, 4) T_wc of ``DIR/seq.txt`` (:func:`~vodrnn.datasets.kitti.read_poses`)."""
        return read_poses(Path(self.folder) / f"{seq}.txt")


def _synth_record(folder: Path) -> dict[str, Any] | None:
    """The ``synth.json`` that ``vodrnn synth`` left in a sequence folder, None where there is
    none (real frames) or it is not one of its records."""
    try:
        meta = json.loads((folder / "synth.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return meta if isinstance(meta, dict) and meta.get("generator") == "vodrnn synth" else None


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) [px] of a complete PNG file of at most 8 bits a channel, from its header and
    its end (no decoding); InputError naming the file if it is unreadable, not a PNG, of 16 bits
    a channel or cut short (no IEND chunk near its end)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(26)
            fh.seek(0, os.SEEK_END)
            fh.seek(max(fh.tell() - _PNG_END_WITHIN, 0))
            tail = fh.read()
    except OSError as exc:  # e.g. a symbolic link to a file that is gone
        raise InputError(f"{path}: cannot read image ({exc.strerror})") from None
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise InputError(f"{path}: not a PNG image (a KITTI sequence's image_0 holds PNG files)")
    if head[24] > 8:  # OpenCV would keep the top 8 bits of 16: a 12-bit camera's images lose 4
        raise InputError(f"{path}: a {head[24]}-bit PNG; the VO reads images of up to 8 bits (KITTI's are 8)")
    if _PNG_END not in tail:
        raise InputError(f"{path}: truncated PNG (no IEND chunk at its end)")
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _check_images(seq: KittiSequence) -> None:
    """Every image of ``seq`` is a complete 8-bit PNG of one size, with the calibration's principal
    point inside it (read from the files' headers and ends: no decoding)."""
    paths = seq.image_paths
    w, h = png_size(paths[0])
    for k, path in enumerate(paths[1:], start=1):
        size = png_size(path)
        if size != (w, h):
            raise InputError(f"{path}: image of {size[0]}x{size[1]} px, but {paths[0].name} to {paths[k - 1].name} "
                             f"are {w}x{h} px (all images of a sequence must have one size)")
    if not principal_point_inside(seq.calibration.K, w, h):
        cx, cy = seq.calibration.K[:2, 2]
        raise InputError(f"{seq.path / 'calib.txt'}: principal point ({cx:g}, {cy:g}) px is outside the "
                         f"{w}x{h} px images of {seq.image_dir}")


def run_images(job: "KittiVOJob | SyntheticVOJob", report: Callable[[int, int], None] | None) -> VOLog:
    """The VO on a job's images (in whichever process runs the job)."""
    from vodrnn.vo.config import VOConfig
    from vodrnn.vo.pipeline import MonocularVO

    vo = MonocularVO(job.calibration(), VOConfig.from_dict(job.config))
    return vo.run_stream(job.images(), job.frames, job.name, job.source(), job.poses(), report)


@dataclass(frozen=True)
class KittiVOJob:
    """VO work on frames of a checked KITTI sequence (image paths already listed)."""

    name: str
    frames: range
    config: dict[str, Any]
    image_paths: tuple[str, ...]
    camera: Calibration
    gt: FloatArray | None
    identity: dict[str, Any]

    def calibration(self) -> Calibration:
        """See :meth:`VOJob.calibration`: the sequence's ``calib.txt``."""
        return self.camera

    def run(self, report: Callable[[int, int], None] | None) -> VOLog:
        """See :meth:`VOJob.run` (:func:`run_images`)."""
        return run_images(self, report)

    def images(self) -> Iterator[NDArray[np.uint8]]:
        """See :meth:`VOJob.images`: decoded from the listed paths, one at a time."""
        for path in self.image_paths:
            yield read_image(path)

    def poses(self) -> FloatArray | None:
        """See :meth:`VOJob.poses`: the sequence's ``poses/NN.txt`` (all its frames), or None."""
        return self.gt

    def source(self) -> dict[str, Any]:
        """See :meth:`VOJob.source`."""
        return self.identity


class KittiSource:
    """A KITTI odometry folder, each wanted sequence opened and checked once.

    Parameters
    ----------
    root : the dataset root (``sequences/``, ``poses/``).
    sequences : the sequences to open (default: every folder under ``sequences/``).
    need_poses : ground truth required for every sequence (the paper protocol).

    Raises
    ------
    InputError
        One line naming everything that is missing or inconsistent.
    """

    has_moments = True
    runs_vo = True

    def __init__(self, root: PathLike, sequences: Iterable[str] | None = None, need_poses: bool = True) -> None:
        # absolute: a job may run in another working directory (a Ray worker started elsewhere)
        self.root = Path(root).absolute()
        self.description = f"KITTI folder {root}"
        if sequences is None:
            from vodrnn.datasets.kitti import list_sequences

            sequences = list_sequences(self.root)
        self._seqs: dict[str, KittiSequence] = {}
        self._identities: dict[tuple[str, int, int], dict[str, Any]] = {}
        problems = []
        for name in sequences:
            try:
                seq = KittiSequence(self.root, name)
                _check_images(seq)
            except InputError as exc:
                problems.append(str(exc))
                continue
            if need_poses and seq.poses is None:
                problems.append(f"{self.root / 'poses' / f'{name}.txt'}: ground truth not found (the "
                                "step lengths come from it; without it, use the camera-height scale)")
            self._seqs[name] = seq
        if problems:
            raise InputError(f"dataset {root}: " + "; ".join(problems))
        self._synth = {name: meta for name in self._seqs if (meta := _synth_record(self._seqs[name].path))}
        if self._synth:
            seeds = sorted({meta.get("seed") for meta in self._synth.values()}, key=str)
            self.description += (f" (rendered by vodrnn synth, world seed {', '.join(map(str, seeds))}: "
                                 f"{', '.join(self._synth)})")

    def sequences(self) -> tuple[str, ...]:
        """See :meth:`Source.sequences`: the opened ones."""
        return tuple(self._seqs)

    def sequence(self, seq: str) -> KittiSequence:
        """The opened sequence ``seq``."""
        try:
            return self._seqs[seq]
        except KeyError:
            raise InputError(f"dataset {self.root}: sequence {seq!r} was not opened "
                             f"(opened: {', '.join(self._seqs)})") from None

    def n_frames(self, seq: str) -> int:
        """See :meth:`Source.n_frames`: the sequence's images."""
        return len(self.sequence(seq))

    def ground_truth(self, seq: str) -> FloatArray | None:
        """See :meth:`GroundTruth.ground_truth`: ``poses/NN.txt``, None where there is none."""
        return self.sequence(seq).poses

    def follows_kitti(self) -> bool:
        """See :meth:`Source.follows_kitti`: a sequence rendered along a shipped KITTI trajectory, or
        a ground truth that is KITTI's."""
        from vodrnn.datasets.synthetic.trajectories import is_kitti_ground_truth

        return any(str(meta.get("source", "")).startswith("KITTI ground truth") for meta in self._synth.values()) \
            or any(s.poses is not None and is_kitti_ground_truth(name, s.poses) for name, s in self._seqs.items())

    def identity(self, seq: str, frames: range) -> dict[str, Any]:
        """Sequence name, frames and digests of calib.txt, the pose file and the images (names and
        contents: an image edited in place, even to the same size, is a new input; a copied
        dataset is the same one).  Computed once a sequence and range (the images are read)."""
        key = (seq, frames.start, frames.stop)
        if key not in self._identities:
            s = self.sequence(seq)
            listing = [(p.name, file_digest(p)) for p in s.image_paths[frames.start:frames.stop]]
            self._identities[key] = {
                "kind": "kitti", "sequence": seq, "frames": [frames.start, frames.stop],
                "calib": file_digest(s.path / "calib.txt"),
                "poses": None if s.pose_path is None else file_digest(s.pose_path),
                "images": fingerprint({"listing": listing})}
        return self._identities[key]

    def frames_origin(self, seq: str, first: int, last: int) -> str:
        """See :meth:`Source.frames_origin`: a sequence rendered by ``vodrnn synth`` names its origin."""
        meta = self._synth.get(seq)
        if meta is None:
            return ""
        start = (meta.get("frames") or {}).get("start", 0)
        origin = meta.get("source") or "a trajectory"
        return f"synthetic (vodrnn synth: {origin}), frames {start + first}-{start + last}"

    def vo_job(self, seq: str, frames: range, config: dict[str, Any]) -> KittiVOJob:
        """See :meth:`Source.vo_job`."""
        s = self.sequence(seq)
        return KittiVOJob(seq, frames, config, tuple(os.fspath(p) for p in s.image_paths[frames.start:frames.stop]),
                          s.calibration, s.poses, self.identity(seq, frames))


@dataclass(frozen=True)
class SyntheticVOJob:
    """VO work on frames of a synthetic stretch, rendered beside the worker and streamed into the VO."""

    name: str
    frames: range
    config: dict[str, Any]
    stretch: range
    seed: int
    nuisances: Any  # vodrnn.datasets.synthetic.Nuisances
    identity: dict[str, Any]

    def calibration(self) -> Calibration:
        """See :meth:`VOJob.calibration`: KITTI's for the sequence ``name``."""
        from vodrnn.datasets.kitti import kitti_camera

        return kitti_camera(self.name)[0]

    def run(self, report: Callable[[int, int], None] | None) -> VOLog:
        """See :meth:`VOJob.run` (:func:`run_images`)."""
        return run_images(self, report)

    def images(self) -> Iterator[NDArray[np.uint8]]:
        """See :meth:`VOJob.images`: rendered as they are consumed."""
        from vodrnn.datasets.kitti import kitti_camera
        from vodrnn.datasets.synthetic import load_kitti_trajectory, render_sequence

        calibration, size = kitti_camera(self.name)
        first = self.stretch.start + self.frames.start
        wanted = range(first, first + len(self.frames))
        # Rendered in a child process: beside the VO, on another core when one is free.
        for image, _ in render_sequence(load_kitti_trajectory(self.name), calibration, size,
                                        self.nuisances, self.seed, wanted, processes=1):
            yield image

    def poses(self) -> FloatArray:
        """See :meth:`VOJob.poses`: the measured ground truth of the whole stretch, first frame the identity."""
        return _stretch_poses(self.name, self.stretch, self.nuisances, self.seed)

    def source(self) -> dict[str, Any]:
        """See :meth:`VOJob.source`."""
        return self.identity


def _stretch_poses(trajectory: str, stretch: range, nuisances: Any, seed: int) -> FloatArray:
    """The ground truth of a stretch as the synthetic dataset hands it out: measured (with the GPS/IMU
    unit's noise of ``nuisances``), first frame the identity, the same as the rendered stream's."""
    from vodrnn.datasets.synthetic import load_kitti_trajectory
    from vodrnn.geometry import rebase

    measured = nuisances.measured_poses(load_kitti_trajectory(trajectory), seed)
    return rebase(measured[stretch.start:stretch.stop])


class SyntheticSource:
    """Stretches of the shipped KITTI trajectories, rendered on the fly (synthetic KITTI).

    Each stretch is the sequence named after its trajectory (so it gets that
    sequence's KITTI calibration and image size); its frames are numbered from 0
    and its ground truth starts at the identity, as :func:`~vodrnn.datasets.synthetic.write_sequence`
    writes them.

    Parameters
    ----------
    stretches : trajectory name -> frames of that trajectory.
    seed : world and noise seed.
    nuisances : imaging nuisances (:class:`~vodrnn.datasets.synthetic.Nuisances`).
    """

    has_moments = True
    runs_vo = True

    def __init__(self, stretches: dict[str, range], seed: int, nuisances: Any) -> None:
        from vodrnn.datasets.synthetic import require_renderer

        require_renderer()
        self.stretches, self.seed, self.nuisances = dict(stretches), seed, nuisances
        self.description = f"synthetic KITTI (world seed {seed}, rendered on the fly): " + ", ".join(
            f"{name} = KITTI {name} frames {r.start}-{r.stop - 1}" for name, r in self.stretches.items())

    def sequences(self) -> tuple[str, ...]:
        """See :meth:`Source.sequences`: one a stretch, named after its trajectory."""
        return tuple(self.stretches)

    def _stretch(self, seq: str) -> range:
        try:
            return self.stretches[seq]
        except KeyError:
            raise InputError(f"synthetic source has no sequence {seq!r} (it has {', '.join(self.stretches)})") from None

    def n_frames(self, seq: str) -> int:
        """See :meth:`Source.n_frames`: the stretch's length."""
        return len(self._stretch(seq))

    def ground_truth(self, seq: str) -> FloatArray:
        """See :meth:`GroundTruth.ground_truth`: the stretch's measured ground truth, first frame the identity."""
        return _stretch_poses(seq, self._stretch(seq), self.nuisances, self.seed)

    def follows_kitti(self) -> bool:
        """See :meth:`Source.follows_kitti`: always (it renders along KITTI's trajectories)."""
        return True

    def identity(self, seq: str, frames: range) -> dict[str, Any]:
        """See :meth:`Source.identity`: trajectory, stretch, frames, seed, nuisances and world parameters."""
        from vodrnn.datasets.synthetic.world import world_parameters

        stretch = self._stretch(seq)
        return {"kind": "synthetic", "trajectory": seq, "stretch": [stretch.start, stretch.stop],
                "frames": [frames.start, frames.stop], "seed": self.seed,
                "nuisances": self.nuisances.to_dict(), "world": world_parameters()}

    def frames_origin(self, seq: str, first: int, last: int) -> str:
        """See :meth:`Source.frames_origin`: the KITTI frames the stretch follows."""
        start = self._stretch(seq).start
        return f"synthetic, along KITTI {seq} frames {start + first}-{start + last}"

    def vo_job(self, seq: str, frames: range, config: dict[str, Any]) -> SyntheticVOJob:
        """See :meth:`Source.vo_job`."""
        return SyntheticVOJob(seq, frames, config, self._stretch(seq), self.seed, self.nuisances,
                              self.identity(seq, frames))


def follows_kitti(source: Source) -> bool:
    """``source.follows_kitti()``; False for a source written before the method was part of the
    protocol (not known to hold KITTI's data)."""
    method = getattr(source, "follows_kitti", None)
    return bool(method()) if callable(method) else False


def input_digests(source: Source, names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per sequence, what its VO log was made from (:meth:`Source.identity` of all its frames:
    digests of the images or the trajectory file, or the synthetic stretch) and the SHA-256 of
    its ground-truth poses as read (float64 bytes), for the report's provenance."""
    out = {}
    for seq in names:
        gt = source.ground_truth(seq)
        out[seq] = {"input": source.identity(seq, range(source.n_frames(seq))),
                    "ground_truth_sha256": None if gt is None else
                    hashlib.sha256(np.ascontiguousarray(gt, dtype=np.float64).tobytes()).hexdigest()}
    return out


def require_sequences(source: Source, names: Sequence[str]) -> None:
    """Fail (one line) when ``source`` lacks one of the sequences ``names``."""
    missing = [s for s in names if s not in source.sequences()]
    if missing:
        raise InputError(f"{source.description} lacks sequence(s) {', '.join(missing)} that the split needs")
