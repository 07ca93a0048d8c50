"""Test helpers (no tests): synthetic VO logs built on a ground truth."""

import numpy as np

from vodrnn.geometry import matrix_to_rotvec, relative_poses
from vodrnn.vo.log import FrameStatus, VOLog


def synthetic_log(gt, rng, gain=1.016, pitch=2e-4, noise=2e-4, sequence="00", first_frame=0,
                  failed=()):
    """A VOLog whose increments are the GT ones with a gain, a pitch offset and noise.

    The rotation-vector components are scaled by ``gain``, ``pitch`` [rad] is added about
    the camera x axis, and Gaussian noise of std ``noise`` [rad]; the moments are fake but
    correlated with the motion; the directions (in camera k) and scales are those of the GT.
    """
    rel = relative_poses(gt)
    xi_gt = matrix_to_rotvec(rel[:, :3, :3])
    m = len(rel)
    xi = gain * xi_gt + np.array([pitch, 0.0, 0.0]) + rng.normal(0, noise, (m, 3))
    t = rel[:, :3, 3]  # displacement in camera k-1; the log holds it in camera k
    scale = np.linalg.norm(t, axis=1)
    direction = np.einsum("kji,kj->ki", rel[:, :3, :3], t) / np.maximum(scale, 1e-12)[:, None]
    moments = np.column_stack([600 * xi_gt[:, 1], 50 * t[:, 2], rng.gamma(2, 3, (m, 2)),
                               rng.standard_t(3, (m, 2)), rng.gamma(3, 2, (m, 2))])
    status = np.full(m, FrameStatus.OK)
    status[list(failed)] = FrameStatus.DEGENERATE
    header = {"sequence": sequence, "source": "synthetic test", "config": {}, "versions": {},
              "start_pose": gt[0].tolist(), "stages": []}
    n = np.full(m, 500)
    return VOLog(header=header, frames=np.arange(first_frame, first_frame + m + 1), rotvec=xi,
                 direction=direction, scale=scale, moments=moments, n_keypoints=n, n_matches=n,
                 n_inliers=n, status=status)
