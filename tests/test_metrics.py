"""The evaluator against published figures and against a plain re-statement of the devkit."""

import bisect
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vodrnn.datasets.kitti import read_pose_file, read_poses
from vodrnn.evaluation.metrics import Alignment, evaluate
from vodrnn.geometry import umeyama


def plain_segments(gt, pred):
    """``calcSequenceErrors`` of the devkit with loops: (length, speed, t_err, r_err) per segment
    of ground truth ``gt`` (indexable by frame) and estimate ``pred`` (dict frame -> pose)."""
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + np.linalg.norm(gt[i][:3, 3] - gt[i - 1][:3, 3]))
    segs = []
    for first in range(0, len(gt), 10):
        for length in range(100, 900, 100):
            last = bisect.bisect_right(dist, dist[first] + length)
            if last >= len(dist) or first not in pred or last not in pred:
                continue
            E = np.linalg.inv(np.linalg.inv(pred[first]) @ pred[last]) @ (np.linalg.inv(gt[first]) @ gt[last])
            r = np.arccos(max(min(0.5 * (np.trace(E[:3, :3]) - 1), 1.0), -1.0))
            segs.append((length, length / (0.1 * (last - first + 1)), np.linalg.norm(E[:3, 3]) / length, r / length))
    return segs


def oracle(gt_all, est_poses, est_frames, alignment):
    """The kitti-odom-eval semantics written out frame by frame with dicts (slow and plain)."""
    pred = {int(f): T for f, T in zip(est_frames, est_poses)}
    f0 = int(est_frames[0])
    inv_p0, inv_g0 = np.linalg.inv(pred[f0]), np.linalg.inv(gt_all[f0])
    pred = {f: inv_p0 @ T for f, T in pred.items()}
    gt = {f: inv_g0 @ T for f, T in enumerate(gt_all)}
    keys = sorted(pred)
    if alignment == "scale":
        x = np.array([pred[f][:3, 3] for f in keys])
        y = np.array([gt[f][:3, 3] for f in keys])
        s = np.sum(x * y) / np.sum(x * x)
        for f in keys:
            pred[f] = pred[f].copy()
            pred[f][:3, 3] *= s
    elif alignment != "none":
        x = np.array([pred[f][:3, 3] for f in keys])
        y = np.array([gt[f][:3, 3] for f in keys])
        R, t, s = umeyama(x, y, alignment != "6dof")
        A = np.eye(4)
        A[:3, :3], A[:3, 3] = R, t
        for f in keys:
            T = pred[f].copy()
            T[:3, 3] *= s
            pred[f] = A @ T if alignment in ("6dof", "7dof") else T
    segs = plain_segments(gt, pred)
    t_errs, r_errs = [e[2] for e in segs], [e[3] for e in segs]
    ate = np.sqrt(np.mean([np.sum((gt[f][:3, 3] - pred[f][:3, 3]) ** 2) for f in keys]))
    rpe_t, rpe_r = [], []
    for f in keys:
        if f + 1 in pred:
            E = np.linalg.inv(np.linalg.inv(gt[f]) @ gt[f + 1]) @ (np.linalg.inv(pred[f]) @ pred[f + 1])
            rpe_t.append(np.linalg.norm(E[:3, 3]))
            rpe_r.append(Rotation.from_matrix(E[:3, :3]).magnitude())  # evo's RPE angle (the log map)
    return {"t_rel_percent": 100 * np.mean(t_errs), "r_rel_deg_per_100m": np.degrees(np.mean(r_errs)) * 100,
            "ate_m": ate, "rpe_trans_m": np.mean(rpe_t), "rpe_rot_deg": np.degrees(np.mean(rpe_r)),
            "segments": len(t_errs)}


@pytest.mark.parametrize("folder, t_rel, r_rel, ate", [
    ("orb_kitti00", 0.6997, 0.2533, 7.790),  # figures in ../shared/README.md (devkit definitions)
    ("sptam_kitti00", 1.487, 0.558, None),
])
def test_published_slam_results_on_00(published_results, kitti_poses_dir, folder, t_rel, r_rel, ate):
    gt = read_poses(kitti_poses_dir / "00.txt")
    est = read_pose_file(published_results / folder / "00.txt")
    m = evaluate(gt, est.poses, est.frames).metrics
    tol = 0.5 * 10.0 ** -(len(str(t_rel).split(".")[1]))  # half a unit of the last published digit
    assert m["t_rel_percent"] == pytest.approx(t_rel, abs=tol)
    assert m["r_rel_deg_per_100m"] == pytest.approx(r_rel, abs=tol)
    if ate is not None:
        assert m["ate_m"] == pytest.approx(ate, abs=5e-4)
    assert m["rmse_trans_m"] == m["ate_m"]
    assert m["frames"] == 4541
    assert m["distance_m"] == pytest.approx(3724.19, abs=0.01)


def test_agrees_with_plain_devkit_statement(published_results, kitti_poses_dir):
    """Every DF-VO file x alignment in one test (one skip without ../shared); lists each mismatch."""
    mismatches = []
    for folder, seq, alignment in itertools.product(("dfvo_example_0", "dfvo_example_1"), ("09", "10"),
                                                    [a.value for a in Alignment]):
        gt = read_poses(kitti_poses_dir / f"{seq}.txt")
        est = read_pose_file(published_results / folder / f"{seq}.txt")
        ours = evaluate(gt, est.poses, est.frames, alignment).metrics
        ref = oracle(gt, est.poses, est.frames, alignment)
        mismatches += [f"{folder}/{seq}.txt, alignment {alignment}: {key} = {float(ours[key])!r}, "
                       f"devkit {float(value)!r}" for key, value in ref.items()
                       if key in ours and ours[key] != pytest.approx(value, rel=1e-9)]
    assert not mismatches, "\n".join(mismatches)


def test_agrees_with_plain_devkit_statement_without_shared(shipped_poses_dir):
    """The same check on the shipped ground truth and a drifting estimate that starts late and
    skips frames (so that a clean clone checks the evaluator too)."""
    from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses

    gt = read_poses(shipped_poses_dir / "07.txt")
    rel = relative_poses(gt)
    steps = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    xi = matrix_to_rotvec(rel[:, :3, :3]) * 1.01 + [2e-4, -3e-4, 1e-4]
    drifting = integrate(xi, steps, 1.02 * np.linalg.norm(steps, axis=1), gt[0])
    frames = np.setdiff1d(np.arange(3, len(gt)), np.arange(200, 260))  # late start, a gap of 60 frames
    mismatches = []
    for alignment in [a.value for a in Alignment]:
        ours = evaluate(gt, drifting[frames], frames, alignment).metrics
        ref = oracle(gt, drifting[frames], frames, alignment)
        mismatches += [f"alignment {alignment}: {key} = {float(ours[key])!r}, devkit {float(value)!r}"
                       for key, value in ref.items() if key in ours and ours[key] != pytest.approx(value, rel=1e-9)]
    assert not mismatches, "\n".join(mismatches)
    m = evaluate(gt, drifting[frames], frames).metrics
    assert 1 < m["t_rel_percent"] < 50  # it does drift
    # The distance is the path driven from the first to the last evaluated frame, the gap included.
    driven = np.sum(np.linalg.norm(np.diff(gt[3:, :3, 3], axis=0), axis=1))
    assert m["distance_m"] == pytest.approx(driven, rel=1e-9) and m["frames"] == len(frames)


def devkit_curves(gt_all, est_poses, est_frames):
    """``saveErrorPlots`` of the devkit with loops: the (centre, mean t_err [%], mean r_err
    [deg/100 m], count) rows of its tl/rl and ts/rs files."""
    errs = plain_segments(gt_all, {int(f): T for f, T in zip(est_frames, est_poses)})
    curves = {}
    for by, centres, half, col in (("length", range(100, 900, 100), 1.0, 0), ("speed", range(2, 25, 2), 2.0, 1)):
        rows = []
        for c in centres:
            inside = [e for e in errs if abs(e[col] - c) < half]
            if len(inside) > 2.5:
                rows.append((c, 100 * np.mean([e[2] for e in inside]),
                             100 * np.degrees(np.mean([e[3] for e in inside])), len(inside)))
        curves[by] = np.array(rows)
    return curves


def test_error_curves_by_length_and_speed_follow_the_devkit(shipped_poses_dir):
    """The devkit's plotted curves (its speed per segment, overlapping 4 m/s bins, at least 3
    segments a point) on a drifting estimate with a gap, on a sequence whose speed varies."""
    from vodrnn.evaluation.metrics import binned_errors
    from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses

    gt = read_poses(shipped_poses_dir / "05.txt")
    rel = relative_poses(gt)
    steps = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    drifting = integrate(matrix_to_rotvec(rel[:, :3, :3]) * 1.01 + [2e-4, -3e-4, 1e-4], steps,
                         1.02 * np.linalg.norm(steps, axis=1), gt[0])
    frames = np.setdiff1d(np.arange(len(gt)), np.arange(700, 900))
    segments = evaluate(gt, drifting[frames], frames).segments
    ref = devkit_curves(gt, drifting[frames], frames)
    for by in ("length", "speed"):
        b = binned_errors(segments, by)
        ours = np.column_stack([b.centre, b.t_rel_percent, b.r_rel_deg_per_100m, b.count])
        assert ours.shape == ref[by].shape and ours == pytest.approx(ref[by], rel=1e-9), by
    assert len(ref["speed"]) >= 4  # several speeds: the bins are really exercised
    # The speed bins overlap: a segment counts in one or two of them, so the counts add up to more.
    assert binned_errors(segments, "speed").count.sum() > len(segments.t_err)
    with pytest.raises(ValueError, match="length' or 'speed"):
        binned_errors(segments, "time")


@pytest.mark.parametrize("folder", ["dfvo_example_0", "dfvo_example_1"])
def test_published_dfvo_results_are_plausible(published_results, kitti_poses_dir, folder):
    """A learned mono VO with Sim(3) alignment: a few percent drift, a fraction of a degree per 100 m."""
    for seq in ("09", "10"):
        gt = read_poses(kitti_poses_dir / f"{seq}.txt")
        est = read_pose_file(published_results / folder / f"{seq}.txt")
        m = evaluate(gt, est.poses, est.frames, "7dof").metrics
        assert 0.5 < m["t_rel_percent"] < 10
        assert 0.05 < m["r_rel_deg_per_100m"] < 2
        assert m["ate_m"] < 30
        assert m["frames"] == len(est.frames)


def test_indexed_file_skips_frames(published_results, kitti_poses_dir):
    est = read_pose_file(published_results / "dfvo_example_0" / "10.txt")
    assert est.frames[0] == 4  # frames 0-3 missing: the evaluation starts at frame 4
    gt = read_poses(kitti_poses_dir / "10.txt")
    ev = evaluate(gt, est.poses, est.frames)
    assert ev.frames[0] == 4 and np.allclose(ev.gt[0], np.eye(4), atol=1e-9)


def test_perfect_estimate_has_zero_error(shipped_poses_dir):
    gt = read_poses(shipped_poses_dir / "07.txt")
    for alignment in Alignment:
        m = evaluate(gt, gt, alignment=alignment).metrics
        for key in ("t_rel_percent", "r_rel_deg_per_100m", "ate_m", "rpe_trans_m", "rmse_rot_deg"):
            assert m[key] < 1e-6, (alignment, key)


def test_scale_alignment_removes_a_global_scale(shipped_poses_dir):
    gt = read_poses(shipped_poses_dir / "07.txt")
    est = gt.copy()
    est[:, :3, 3] *= 0.37
    assert evaluate(gt, est).metrics["ate_m"] > 10
    for alignment in ("scale", "scale_7dof", "7dof"):
        assert evaluate(gt, est, alignment=alignment).metrics["ate_m"] < 1e-6


def test_all_segments_pool_the_sequences_as_the_devkit_does(tmp_path, shipped_poses_dir):
    """The devkit's overall t_rel and r_rel weigh every segment alike: a long sequence counts more
    than a short one, unlike the mean of the sequences' figures."""
    from vodrnn.datasets.kitti import write_poses
    from vodrnn.evaluation.files import evaluate_files
    from vodrnn.geometry import integrate, matrix_to_rotvec, relative_poses

    refs = {}
    for seq, bias in (("04", 1e-3), ("07", 1e-5)):  # the short 04 drifts much more than the long 07
        gt = read_poses(shipped_poses_dir / f"{seq}.txt")
        rel = relative_poses(gt)
        steps = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
        est = integrate(matrix_to_rotvec(rel[:, :3, :3]) + [bias, 0, 0], steps,
                        np.linalg.norm(steps, axis=1), gt[0])
        write_poses(tmp_path / "gt" / f"{seq}.txt", gt)
        write_poses(tmp_path / "est" / f"{seq}.txt", est)
        refs[seq] = oracle(read_poses(tmp_path / "gt" / f"{seq}.txt"), read_poses(tmp_path / "est" / f"{seq}.txt"),
                           np.arange(len(est)), "none")  # as written: 10 significant digits
    table = evaluate_files(tmp_path / "gt", tmp_path / "est").to_dict()
    n = np.array([r["segments"] for r in refs.values()])
    for key in ("t_rel_percent", "r_rel_deg_per_100m"):
        per_seq = np.array([r[key] for r in refs.values()])
        pooled = float(np.sum(per_seq * n) / n.sum())
        assert table["all_segments"][key] == pytest.approx(pooled, rel=1e-9)
        assert table["mean"][key] == pytest.approx(per_seq.mean(), rel=1e-9)
        assert abs(pooled - per_seq.mean()) > 0.05 * pooled  # the two differ here: the test can tell them apart
    assert table["all_segments"]["segments"] == n.sum() == sum(s["segments"] for s in table["sequences"].values())
