"""The alignments of an estimate to the ground truth (an enum of its own: no numpy, for the CLI)."""

from __future__ import annotations

import enum


class Alignment(str, enum.Enum):
    """How the estimate is aligned to the ground truth before the metrics.

    NONE: no alignment (after expressing both relative to the first estimated frame).
    SCALE: one least-squares scale on the positions, ``s = sum(p_est . p_gt) / sum(|p_est|^2)``.
    SCALE_7DOF: the scale of an Umeyama Sim(3) fit of the positions, applied alone.
    SE3 ("6dof"): Umeyama SE(3) alignment of the positions, applied to the poses.
    SIM3 ("7dof"): Umeyama Sim(3) alignment of the positions, applied to the poses.
    """

    NONE = "none"
    SCALE = "scale"
    SCALE_7DOF = "scale_7dof"
    SE3 = "6dof"
    SIM3 = "7dof"

    @property
    def scales(self) -> bool:
        """Whether the alignment scales the estimate."""
        return self in (Alignment.SCALE, Alignment.SCALE_7DOF, Alignment.SIM3)
