"""Shared fixtures: the real KITTI snippet in ../shared (tests skip when it is absent)."""

from pathlib import Path

import pytest

# repo/../shared; worktrees one level deeper (work/wt/NAME) find it one level up.
_CANDIDATES = [p / "shared" / "kitti" / "real_snippet" for p in Path(__file__).resolve().parents[1:4]]


@pytest.fixture(scope="session")
def snippet_root() -> Path:
    for root in _CANDIDATES:
        if (root / "sequences" / "06" / "image_0").is_dir():
            return root
    pytest.skip(f"real KITTI snippet not found at {_CANDIDATES[1]}")
