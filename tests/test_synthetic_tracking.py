"""Trackability of synthetic frames along KITTI 07 (nuisances off), at the full KITTI size."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vodrnn.datasets.kitti import kitti_camera
from vodrnn.datasets.synthetic import NONE, StreetRenderer, load_kitti_trajectory
from vodrnn.geometry import relative_poses, rotation_angle


def _pairs_07() -> tuple[list[int], list[int]]:
    """Frames k (pairs k-1, k) of 07: 6 on straight road at speed, the 6 sharpest turns."""
    rel = relative_poses(load_kitti_trajectory("07"))
    angle = np.degrees(rotation_angle(rel[:, :3, :3]))
    speed = np.linalg.norm(rel[:, :3, 3], axis=1)
    straight = np.flatnonzero((angle < 0.05) & (speed > 0.5))
    straight = straight[np.linspace(0, len(straight) - 1, 6).astype(int)] + 1
    turns = np.argsort(angle)[-6:] + 1
    return straight.tolist(), turns.tolist()


@pytest.mark.slow
def test_orb_matches_and_essential_rotation_on_07() -> None:
    T = load_kitti_trajectory("07")
    cal, size = kitti_camera("07")
    straight, turns = _pairs_07()
    orb = cv2.ORB_create(nfeatures=3000)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    cv2.setRNGSeed(0)
    counts, errors = {}, []
    with StreetRenderer(T, cal, size, NONE, seed=3) as street:
        for k in straight + turns:
            ka, da = orb.detectAndCompute(street.frame(k - 1), None)
            kb, db = orb.detectAndCompute(street.frame(k), None)
            matches = matcher.match(da, db)
            counts[k] = len(matches)
            p1 = np.float64([ka[m.queryIdx].pt for m in matches])
            p2 = np.float64([kb[m.trainIdx].pt for m in matches])
            E, mask = cv2.findEssentialMat(p1, p2, cal.K, cv2.USAC_MAGSAC, 0.999, 1.0)
            _, R, _, _ = cv2.recoverPose(E, p1, p2, cal.K, mask=mask)
            # recoverPose: x_k = R x_{k-1} + t, so the rotation increment is R^T.
            true = np.linalg.inv(T[k - 1])[:3, :3] @ T[k, :3, :3]
            errors.append(np.degrees(rotation_angle(R @ true)))
    assert min(counts[k] for k in straight) >= 500, counts
    assert min(counts[k] for k in turns) >= 300, counts
    assert np.median(errors) < 0.1, np.round(errors, 3)
