"""The Trajectory type against analytic derivatives and its own invariants."""

import numpy as np
import pytest

from solvers.trajectory import Trajectory, from_hermite


def test_polynomial_and_harmonic_derivatives_match_analytic():
    # q(t) = 1 + 2t - t^3 + 0.5 sin(3t) + 0.2 cos(3t) on one piece of 2 s
    poly = np.array([[[1.0], [2.0], [0.0], [-1.0]]])
    harm = np.array([[[0.5], [0.2], [3.0]]])
    traj = Trajectory(np.array([0.0, 2.0]), poly, harm)
    t = np.linspace(0, 2, 7)
    q = 1 + 2 * t - t**3 + 0.5 * np.sin(3 * t) + 0.2 * np.cos(3 * t)
    v = 2 - 3 * t**2 + 1.5 * np.cos(3 * t) - 0.6 * np.sin(3 * t)
    a = -6 * t - 4.5 * np.sin(3 * t) - 1.8 * np.cos(3 * t)
    j = -6 - 13.5 * np.cos(3 * t) + 5.4 * np.sin(3 * t)
    for d, ref in enumerate((q, v, a, j)):
        np.testing.assert_allclose(traj.evaluate(t, d)[:, 0], ref, rtol=0, atol=1e-12)


def test_outside_the_span_the_end_points_hold():
    traj = from_hermite(np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), np.zeros((2, 1)))
    np.testing.assert_allclose(traj.evaluate(np.array([-1.0, 5.0])), [[0.0], [1.0]])
    np.testing.assert_allclose(traj.evaluate(np.array([-1.0, 5.0]), 1), 0.0)


def test_sample_times_start_at_zero_and_end_exactly_at_the_end():
    traj = from_hermite(np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), np.zeros((2, 1)))
    times = traj.sample_times(0.3)
    assert times[0] == 0.0 and times[-1] == 1.0
    np.testing.assert_allclose(np.diff(times)[:-1], 0.3)
    assert len(traj.sample_times(0.25)) == 5


def test_stack_and_concatenate_preserve_each_part():
    a = from_hermite(np.array([0.0, 1.0, 3.0]), np.array([[0.0], [1.0], [-1.0]]),
                     np.array([[0.0], [0.3], [0.0]]))
    b = Trajectory(np.array([0.0, 0.5]), np.array([[[2.0], [1.0]]]),
                   np.array([[[0.1], [0.0], [4.0]]]))
    s = Trajectory.stack_joints([a, b])
    t = np.linspace(0, 3, 301)
    for d in range(3):
        np.testing.assert_allclose(s.evaluate(t, d)[:, 0], a.evaluate(t, d)[:, 0], atol=1e-12)
        inside = t < 0.5
        np.testing.assert_allclose(s.evaluate(t, d)[inside, 1], b.evaluate(t, d)[inside, 0],
                                   atol=1e-12)
    c = Trajectory.concatenate([a, a])
    assert c.duration == pytest.approx(6.0)
    np.testing.assert_allclose(c.evaluate(t + 3.0), a.evaluate(t), atol=1e-12)
