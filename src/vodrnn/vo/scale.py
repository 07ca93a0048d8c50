"""Scale providers: the length [m] of each VO step, which monocular VO cannot observe.

The paper's protocol uses the ground truth: the step length of pair (k-1, k) is
the norm of the translation of the ground-truth relative pose T_{k-1}^-1 T_k.
"""

from __future__ import annotations

import abc

import numpy as np
from numpy.typing import NDArray

from vodrnn.geometry import relative_poses


class ScaleProvider(abc.ABC):
    """Gives the step length [m] between two dataset frames."""

    @abc.abstractmethod
    def scale(self, prev_frame: int, frame: int) -> float:
        """Length [m] of the camera displacement from ``prev_frame`` to ``frame``."""

    def scales(self, frames: NDArray[np.int64]) -> NDArray[np.float64]:
        """(N-1,) step lengths [m] of consecutive pairs of ``frames`` (N,)."""
        return np.array([self.scale(int(a), int(b)) for a, b in zip(frames[:-1], frames[1:])],
                        dtype=np.float64)


class GroundTruthScale(ScaleProvider):
    """Step length from ground-truth poses (N, 4, 4) T_wc indexed by dataset frame."""

    name = "ground_truth"

    def __init__(self, poses: NDArray[np.float64]) -> None:
        self.poses = np.asarray(poses, dtype=np.float64)

    def scale(self, prev_frame: int, frame: int) -> float:
        rel = relative_poses(self.poses[[prev_frame, frame]])[0]
        return float(np.linalg.norm(rel[:3, 3]))


class ConstantScale(ScaleProvider):
    """The same step length [m] for every pair (for sequences without ground truth)."""

    name = "constant"

    def __init__(self, step: float = 1.0) -> None:
        self.step = float(step)

    def scale(self, prev_frame: int, frame: int) -> float:
        return self.step
