"""Orientation interpolation (lecture eq. 4-7) against scipy's Rotation and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from solvers.cartesian import orientation as ori
from solvers.cartesian.orientation import EulerZYZ, MatrixDiagnostic, Slerp

Q_START = Rotation.from_euler("xyz", [0.3, -0.2, 0.5]).as_quat()
Q_END = Rotation.from_euler("xyz", [-0.7, 0.9, 2.1]).as_quat()


def _angular_velocity_fd(rotations: np.ndarray, du: float) -> np.ndarray:
    """Base-frame angular velocity from finite differences: log(R_k+1 R_k^T) / du."""
    rel = Rotation.from_matrix(rotations[1:] @ np.transpose(rotations[:-1], (0, 2, 1)))
    return rel.as_rotvec() / du


def test_quaternion_to_matrix_matches_scipy():
    q = Rotation.random(20, random_state=1).as_quat()
    np.testing.assert_allclose(ori.quat_to_matrix(q), Rotation.from_quat(q).as_matrix(),
                               atol=1e-12)


def test_slerp_turns_at_constant_angular_speed_about_one_fixed_axis():
    slerp = Slerp(Q_START, Q_END)
    u = np.linspace(0.0, 1.0, 2001)
    omega = _angular_velocity_fd(slerp.rotations(u), u[1] - u[0])
    theta = (Rotation.from_quat(Q_START).inv() * Rotation.from_quat(Q_END)).magnitude()
    speed = np.linalg.norm(omega, axis=1)
    np.testing.assert_allclose(speed, theta, rtol=1e-6)  # |omega| == theta / T, T = 1
    axes = omega / speed[:, None]
    np.testing.assert_allclose(axes, np.tile(axes[0], (len(axes), 1)), atol=1e-6)


def test_slerp_matches_scipy_slerp_and_hits_both_ends():
    from scipy.spatial.transform import Slerp as ScipySlerp

    u = np.linspace(0.0, 1.0, 37)
    ours = Slerp(Q_START, Q_END).rotations(u)
    theirs = ScipySlerp([0.0, 1.0], Rotation.from_quat([Q_START, Q_END]))(u).as_matrix()
    np.testing.assert_allclose(ours, theirs, atol=1e-10)
    np.testing.assert_allclose(ours[-1], Rotation.from_quat(Q_END).as_matrix(), atol=1e-12)


def test_slerp_takes_the_short_way_for_a_negated_end_quaternion():
    """q and -q are the same rotation: the angle travelled is the short one (<= pi)."""
    end = Rotation.from_rotvec([0.0, 0.0, 0.4]).as_quat()
    for q1 in (end, -end):
        s = Slerp(np.array([0.0, 0.0, 0.0, 1.0]), q1)
        assert s.angle == pytest.approx(0.4, abs=1e-12)
        mid = Rotation.from_matrix(s.rotations(np.array([0.5]))[0]).as_rotvec()
        np.testing.assert_allclose(mid, [0.0, 0.0, 0.2], atol=1e-12)


def test_slerp_angular_velocity_matches_finite_differences():
    slerp = Slerp(Q_START, Q_END)
    u = np.linspace(0.0, 1.0, 501)
    fd = _angular_velocity_fd(slerp.rotations(u), u[1] - u[0])
    np.testing.assert_allclose(slerp.angular_velocity(u[:-1]), fd, atol=1e-6)


def test_euler_zyz_uses_intrinsic_zyz_convention_of_scipy():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.uniform([-3, 0.05, -3], [3, 3.1, 3])
        np.testing.assert_allclose(ori.zyz_to_matrix(a),
                                   Rotation.from_euler("ZYZ", a).as_matrix(), atol=1e-12)
        back = ori.matrix_to_zyz(ori.zyz_to_matrix(a))
        np.testing.assert_allclose(ori.zyz_to_matrix(back), ori.zyz_to_matrix(a), atol=1e-12)


def test_euler_path_interpolates_the_angles_linearly_and_differs_from_slerp():
    euler = EulerZYZ(Q_START, Q_END)
    u = np.linspace(0.0, 1.0, 11)
    a0 = Rotation.from_quat(Q_START).as_euler("ZYZ")
    a1 = Rotation.from_quat(Q_END).as_euler("ZYZ")
    a1 = a0 + np.arctan2(np.sin(a1 - a0), np.cos(a1 - a0))  # the short way for each angle
    expected = Rotation.from_euler("ZYZ", a0[None] + u[:, None] * (a1 - a0)[None]).as_matrix()
    np.testing.assert_allclose(euler.rotations(u), expected, atol=1e-10)
    # same ends, different path: the midpoint orientations differ, and Euler's axis wanders
    slerp = Slerp(Q_START, Q_END)
    mid_gap = ori.rotation_angle(euler.rotations(np.array([0.5])),
                                 slerp.rotations(np.array([0.5])))[0]
    assert mid_gap > 0.05
    dense = np.linspace(0.0, 1.0, 1001)
    omega = _angular_velocity_fd(euler.rotations(dense), dense[1] - dense[0])
    axes = omega / np.linalg.norm(omega, axis=1)[:, None]
    assert np.max(np.linalg.norm(axes - axes[0], axis=1)) > 0.1
    np.testing.assert_allclose(euler.angular_velocity(dense[:-1] + 0.0005), omega, atol=1e-4)


def test_euler_end_at_gimbal_lock_is_reached_exactly():
    down = Rotation.from_euler("ZYZ", [0.0, np.pi, 0.0]).as_quat()  # theta = pi
    e = EulerZYZ(Q_START, down)
    np.testing.assert_allclose(e.rotations(np.array([1.0]))[0],
                               Rotation.from_quat(down).as_matrix(), atol=1e-12)
    e = EulerZYZ(np.array([0, 0, 0, 1.0]), Q_END)  # theta = 0 at the start
    np.testing.assert_allclose(e.rotations(np.array([0.0]))[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(e.rotations(np.array([1.0]))[0],
                               Rotation.from_quat(Q_END).as_matrix(), atol=1e-12)


def test_matrix_interpolation_midpoint_of_a_90_degree_turn_is_not_orthonormal():
    """M = (I + Rz(90)) / 2: M^T M = diag(1/2, 1/2, 1), so ||M^T M - I||_F = sqrt(1/2)."""
    q1 = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_quat()
    diag = MatrixDiagnostic(np.array([0, 0, 0, 1.0]), q1)
    m = diag.rotations(np.array([0.5]))[0]
    np.testing.assert_allclose(m, 0.5 * (np.eye(3) + Rotation.from_quat(q1).as_matrix()),
                               atol=1e-15)
    assert ori.orthonormality_error(m) == pytest.approx(np.sqrt(0.5), rel=1e-12)
    worst, at = diag.max_orthonormality_error()
    assert worst == pytest.approx(np.sqrt(0.5), rel=1e-12) and at == pytest.approx(0.5)
    assert ori.orthonormality_error(diag.rotations(np.array([0.0, 1.0]))) == pytest.approx(
        [0.0, 0.0], abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.05, 3.1))
def test_matrix_interpolation_error_grows_with_the_angle_as_closed_form(angle):
    """For two rotations `a` apart about k, M(1/2) = R0 (I + Rot(k, a)) / 2, so
    M^T M = (2 I + Rot + Rot^T) / 4 = diag(c, c, 1) with c = cos^2(a/2) in a frame whose last
    axis is k: ||M^T M - I||_F = sqrt(2) (1 - c)."""
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    q0 = Q_START
    q1 = (Rotation.from_quat(q0) * Rotation.from_rotvec(angle * axis)).as_quat()
    m = MatrixDiagnostic(q0, q1).rotations(np.array([0.5]))[0]
    c = np.cos(angle / 2.0) ** 2  # eigenvalue of M^T M in the plane normal to k
    assert ori.orthonormality_error(m) == pytest.approx(np.sqrt(2.0) * (1.0 - c), rel=1e-9)


def test_rotation_angle_matches_scipy_magnitude():
    a = Rotation.random(50, random_state=5)
    b = Rotation.random(50, random_state=6)
    np.testing.assert_allclose(ori.rotation_angle(a.as_matrix(), b.as_matrix()),
                               (a.inv() * b).magnitude(), atol=1e-9)
