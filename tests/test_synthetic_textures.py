"""Start-up of the renderer: the fast texture noise and undistortion maps give the reference values bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vodrnn.datasets.synthetic.renderer import undistorted_coordinates
from vodrnn.datasets.synthetic.textures import N, periodic_upsample

#: Every grid size c = cells * 2**octave that the texture functions use.
GRIDS = (4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)


def reference_upsample(grid: np.ndarray) -> np.ndarray:
    """The 3 x 3 tiling resized to 3N x 3N, middle tile kept (the textures' original construction)."""
    big = cv2.resize(np.tile(grid, (3, 3)), (3 * N, 3 * N), interpolation=cv2.INTER_CUBIC)
    return big[N:2 * N, N:2 * N]


@pytest.mark.parametrize("c", GRIDS)
def test_periodic_upsample_is_the_middle_of_the_tiled_resize(c: int) -> None:
    rng = np.random.default_rng(c)
    for _ in range(3):
        grid = rng.standard_normal((c, c)).astype(np.float32)
        fast = periodic_upsample(grid)
        assert fast.shape == (N, N) and fast.dtype == np.float32
        assert np.array_equal(fast, reference_upsample(grid))


def reference_undistorted(K: np.ndarray, width: int, height: int, k1: float, k2: float) -> np.ndarray:
    """Twenty fixed-point steps on the stacked (h, w, 2) grid (the renderer's original construction)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    xd = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]], axis=-1)
    xu = xd.copy()
    for _ in range(20):
        r2 = np.sum(xu ** 2, axis=-1, keepdims=True)
        xu = xd / (1.0 + k1 * r2 + k2 * r2 ** 2)
    return xu.astype(np.float32)


@pytest.mark.parametrize("k1, k2", [(-0.008, 0.002), (-0.3, 0.1), (0.05, 0.0), (0.0, 0.0)])
def test_undistorted_coordinates_are_the_twenty_step_iteration(k1: float, k2: float) -> None:
    K = np.array([[703.6, 0.0, 604.4], [0.0, 703.6, 186.1], [0.0, 0.0, 1.0]])
    fast = undistorted_coordinates(K, 1226, 370, k1, k2)
    assert fast.shape == (370, 1226, 2) and fast.dtype == np.float32
    assert np.array_equal(fast, reference_undistorted(K, 1226, 370, k1, k2))
    # the map inverts the radial model it was made for
    r2 = np.sum(fast.astype(np.float64) ** 2, axis=-1)
    x_distorted = fast[..., 0] * (1 + k1 * r2 + k2 * r2 ** 2)
    np.testing.assert_allclose(x_distorted[:, 100], (100 - K[0, 2]) / K[0, 0], atol=1e-6)
