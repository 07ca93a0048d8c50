import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from vodrnn import geometry as g

rotvecs = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0))


@given(rotvecs)
def test_rotvec_matrix_round_trip(xi):
    R = g.rotvec_to_matrix(xi)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.allclose(g.rotvec_to_matrix(g.matrix_to_rotvec(R)), R, atol=1e-9)


@given(arrays(np.float64, 3, elements=st.floats(-1.7, 1.7)))  # norm < pi: no wrap-around
def test_rotation_angle_is_rotvec_norm(xi):
    assert g.rotation_angle(g.rotvec_to_matrix(xi)) == pytest.approx(np.linalg.norm(xi), abs=1e-6)


def test_batched_shapes():
    xi = np.random.default_rng(0).normal(size=(5, 7, 3)) * 0.3
    R = g.rotvec_to_matrix(xi)
    assert R.shape == (5, 7, 3, 3)
    assert np.allclose(g.matrix_to_rotvec(R), xi)


def random_trajectory(n, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.normal(size=(n, 3)) * 0.5).as_matrix()
    return g.make_pose(R, rng.normal(size=(n, 3)) * 10)


def test_inverse_and_relative_poses():
    T = random_trajectory(6)
    assert np.allclose(g.inverse_pose(T) @ T, np.eye(4), atol=1e-12)
    rel = g.relative_poses(T)
    assert rel.shape == (5, 4, 4)
    assert np.allclose(T[:-1] @ rel, T[1:], atol=1e-12)


def test_integrate_inverts_relative_poses():
    """Integrating the true increments (rotation, unit direction in camera k, length) gives T back."""
    T = random_trajectory(20, seed=1)
    rel = g.relative_poses(T)
    # displacement of camera k seen in camera k: R_rel^T t_rel
    d = np.einsum("kji,kj->ki", rel[:, :3, :3], rel[:, :3, 3])
    scales = np.linalg.norm(rel[:, :3, 3], axis=1)
    out = g.integrate(g.matrix_to_rotvec(rel[:, :3, :3]), d, scales, start=T[0])
    assert np.allclose(out, T, atol=1e-9)


def test_integrate_checks_shapes():
    with pytest.raises(ValueError):
        g.integrate(np.zeros((3, 3)), np.zeros((2, 3)), np.ones(3))


def test_integrate_takes_a_3x4_start_as_its_4x4_pose():
    T = g.integrate(np.zeros((2, 3)), [[0, 0, 1]] * 2, [1.0, 1.0], np.eye(4)[:3] + [[0, 0, 0, 5]] * 3)
    np.testing.assert_allclose(T[-1, :3, 3], [5.0, 5.0, 7.0])  # a KITTI pose-file row, reshaped


@pytest.mark.parametrize("arguments, message", [
    ((np.zeros((1, 3)), [[0, 0, 1]], [1.0], np.eye(3)), r"start must be a 4x4 \(or 3x4\) pose, got shape \(3, 3\)"),
    ((np.zeros((1, 3)), [[0, 0, 1]], [1.0], np.ones((4, 4))), "start: pose 0 has a last row other than"),
    ((np.zeros((1, 3)), [[0, 0, 1]], [1.0], np.diag([1.0, 2.0, 1.0, 1.0])), "start: pose 0 has a rotation block"),
    ((np.zeros(3), [[0, 0, 1]], [1.0]), r"rot_increments must be \(N, 3\) rotation vectors .* shape \(3,\)"),
    ((np.zeros((1, 4)), [[0, 0, 1]], [1.0]), r"rot_increments must be .* shape \(1, 4\)"),
    ((np.zeros((1, 3)), [0, 0, 1], [1.0]), r"directions of shape \(1, 3\) .* got \(3,\)"),
])
def test_integrate_names_the_argument_that_is_wrong(arguments, message):
    # was: an IndexError, an AxisError, or a non-rigid "pose" returned for start=np.ones((4, 4))
    with pytest.raises(ValueError, match=message):
        g.integrate(*arguments)


def test_integrate_refuses_a_step_length_that_is_not_a_number():
    # a VO run with scale="gt" reports its step length as None; it used to make every later pose NaN
    for scales in ([None], [np.nan]):
        with pytest.raises(ValueError, match="step lengths must be finite numbers"):
            g.integrate(np.zeros((1, 3)), [[0.0, 0.0, 1.0]], scales)


@settings(deadline=None)
@given(st.integers(0, 1000), st.booleans())
def test_umeyama_recovers_similarity(seed, with_scale):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(30, 3)) * 5
    R = Rotation.random(random_state=seed).as_matrix()
    s = 2.5 if with_scale else 1.0
    t = rng.normal(size=3)
    y = s * x @ R.T + t
    R_hat, t_hat, s_hat = g.umeyama(x, y, with_scale)
    assert np.allclose(R_hat, R, atol=1e-8)
    assert np.allclose(t_hat, t, atol=1e-7)
    assert s_hat == pytest.approx(s)


def test_rebase_starts_at_identity():
    T = random_trajectory(4, seed=3)
    assert np.allclose(g.rebase(T)[0], np.eye(4), atol=1e-12)


def test_check_poses_names_the_first_bad_pose():
    from vodrnn.evaluation.metrics import evaluate
    from vodrnn.geometry import check_poses

    T = np.tile(np.eye(4), (5, 1, 1))
    T[:, 2, 3] = np.arange(5)
    np.testing.assert_array_equal(check_poses(T), T)
    for k, change, message in [(3, lambda P: P.__setitem__((3, 0, 3), np.nan), "pose 3 has a non-finite value"),
                               (2, lambda P: P.__setitem__((2, slice(0, 3), slice(0, 3)), 1.1 * np.eye(3)),
                                "pose 2 has a rotation block that is not a rotation"),
                               (1, lambda P: P.__setitem__((1, 3, 0), 1.0), "pose 1 has a last row other than"),
                               (4, lambda P: P.__setitem__((4, 0, 0), -1.0), r"det = -1")]:
        bad = T.copy()
        change(bad)
        with pytest.raises(ValueError, match=message):
            check_poses(bad, "est")
    with pytest.raises(ValueError, match=r"expected \(N, 4, 4\) poses, got shape \(5, 3, 4\)"):
        check_poses(T[:, :3])
    nan = T.copy()
    nan[3, 1, 3] = np.nan
    with pytest.raises(ValueError, match="est_poses: pose 3 has a non-finite value"):
        evaluate(T, nan)  # was: NaN ATE beside a finite t_rel
