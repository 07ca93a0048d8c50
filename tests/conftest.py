"""Shared fixtures: paths to the read-only data in ../shared (skipped where absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

# ../shared beside the repository (helper worktrees one level deeper find it one level up)
SHARED = next((p / "shared" for p in Path(__file__).resolve().parents[1:4] if (p / "shared").is_dir()),
              Path(__file__).resolve().parents[1].parent / "shared")


def shared_path(*parts: str) -> Path:
    """A path inside ../shared, skipping the test with a clear reason when it is absent."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (the project's ../shared folder is needed for this test)")
    return path


@pytest.fixture(scope="session")
def kitti_poses_dir() -> Path:
    """Folder of the real KITTI ground-truth poses 00.txt .. 10.txt."""
    return shared_path("kitti", "poses")


@pytest.fixture(scope="session")
def real_snippet() -> Path:
    """Root of the 51 real KITTI frames of sequence 06 (KITTI layout)."""
    return shared_path("kitti", "real_snippet")


@pytest.fixture(scope="session")
def published_results() -> Path:
    """Folder of trajectories published by others on KITTI."""
    return shared_path("reference", "published_results")


@pytest.fixture(scope="session")
def snippet_root(real_snippet: Path) -> Path:
    return real_snippet
