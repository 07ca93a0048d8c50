"""Shared fixtures: the KITTI ground truth the package ships, and paths to the read-only data in
../shared (tests needing those skip, saying why, where the folder is absent)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

# No per-example time limit: the machines are shared, and timing belongs in benchmarks/.
settings.register_profile("vodrnn", deadline=None)
settings.load_profile("vodrnn")

# ../shared beside the repository (helper worktrees one level deeper find it one level up)
SHARED = next((p / "shared" for p in Path(__file__).resolve().parents[1:4] if (p / "shared").is_dir()),
              Path(__file__).resolve().parents[1].parent / "shared")


def shared_path(*parts: str, what: str) -> Path:
    """A path inside ../shared, skipping the test, naming ``what`` it needs, when it is absent."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"needs {what}: {path} is absent (the project's ../shared folder)")
    return path


@pytest.fixture(scope="session")
def kitti_poses_dir() -> Path:
    """Folder of the real KITTI ground-truth poses 00.txt .. 10.txt (full text precision)."""
    return shared_path("kitti", "poses", what="the real KITTI pose files at full text precision")


@pytest.fixture(scope="session")
def shipped_poses_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of 00.txt .. 10.txt written from the KITTI ground truth the package ships.

    For tests that need real KITTI motion but not the text files' last digits (the
    shipped copy is float32, sub-millimetre); they then run without ../shared.
    """
    from vodrnn.datasets.kitti import write_poses
    from vodrnn.datasets.synthetic.trajectories import KITTI_TRAJECTORIES, load_kitti_trajectory

    folder = tmp_path_factory.mktemp("shipped_poses")
    for name in KITTI_TRAJECTORIES:
        write_poses(folder / f"{name}.txt", load_kitti_trajectory(name))
    return folder


@pytest.fixture(scope="session")
def real_snippet() -> Path:
    """Root of the 51 real KITTI frames of sequence 06 (KITTI layout)."""
    return shared_path("kitti", "real_snippet", what="the 51 real KITTI frames of 06")


def _snippet_or_rendered(tmp_path_factory: pytest.TempPathFactory, frames: int) -> Path:
    """The real snippet of ../shared where present, else 06's first ``frames`` frames rendered as
    synthetic KITTI along the shipped ground truth (skipped, saying why, without EGL)."""
    real = SHARED / "kitti" / "real_snippet"
    if real.is_dir():
        return real
    from vodrnn.datasets.kitti import kitti_camera
    from vodrnn.datasets.synthetic import (DEFAULT, RendererUnavailableError, load_kitti_trajectory,
                                           require_renderer, write_sequence)

    try:
        require_renderer()
    except RendererUnavailableError as exc:
        pytest.skip(f"{real} is absent and its synthetic stand-in cannot be rendered: {exc}")
    root = tmp_path_factory.mktemp("synthetic_snippet")
    calibration, size = kitti_camera("06")
    write_sequence(root, "06", load_kitti_trajectory("06"), calibration, size, DEFAULT, seed=0,
                   frames=range(frames))
    return root


@pytest.fixture(scope="session")
def kitti_snippet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A KITTI-layout root holding sequence 06, for tests that need images but not real ones:
    the real snippet (51 frames) or its first 8 frames rendered (:func:`_snippet_or_rendered`)."""
    return _snippet_or_rendered(tmp_path_factory, 8)


@pytest.fixture(scope="session")
def kitti_drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """As :func:`kitti_snippet`, with all 51 frames of the real snippet rendered where it is absent
    (for tests that need a longer drive)."""
    return _snippet_or_rendered(tmp_path_factory, 51)


@pytest.fixture(scope="session")
def published_results() -> Path:
    """Folder of trajectories published by others on KITTI."""
    return shared_path("reference", "published_results", what="the trajectories published by others on KITTI")
