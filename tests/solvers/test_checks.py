"""The honesty checks against analytic peaks and hand-built discontinuities."""

import numpy as np
import pytest

from solvers import checks
from solvers.problem import Limits
from solvers.trajectory import Trajectory, from_hermite


def test_peak_between_dense_samples_is_found_exactly():
    # v(t) = A w cos(w t) over 100 s: 4001 uniform samples cannot land on every crest;
    # the true peak |v| is A w, |a| is A w^2, |j| is A w^3.
    amp, w = 0.01, 2 * np.pi * 3.37
    traj = Trajectory(np.array([0.0, 100.0]), np.zeros((1, 1, 1)),
                      np.array([[[amp], [0.0], [w]]]))
    found = checks.check_limits(traj, Limits.uniform(1, 10.0, 100.0, 1e5))[0]
    assert found.velocity.peak == pytest.approx(amp * w, rel=1e-9)
    assert found.acceleration.peak == pytest.approx(amp * w**2, rel=1e-9)
    assert found.jerk.peak == pytest.approx(amp * w**3, rel=1e-9)


def test_polynomial_peak_inside_a_piece_equals_the_vertex():
    # Hermite cubic from rest to rest over [0, h]: |v| peaks at h/2 with 1.5 dq/h.
    times = np.linspace(0.0, 30.0, 3001)  # many short pieces: 10 ms each
    q = np.zeros((3001, 1))
    q[1::2, 0] = 0.37  # zig-zag, rest at every knot
    traj = from_hermite(times, q, np.zeros_like(q))
    found = checks.check_limits(traj, Limits.uniform(1, 1e3, 1e6, 1e9))[0]
    h = 0.01
    assert found.velocity.peak == pytest.approx(1.5 * 0.37 / h, rel=1e-9)
    assert found.acceleration.peak == pytest.approx(6 * 0.37 / h**2, rel=1e-9)


def test_a_breach_smaller_than_the_grid_error_is_still_reported():
    amp, w = 0.01, 2 * np.pi * 3.37
    traj = Trajectory(np.array([0.0, 100.0]), np.zeros((1, 1, 1)),
                      np.array([[[amp], [0.0], [w]]]))
    limit = amp * w * (1 - 1e-5)  # the peak exceeds the limit by 0.001 %
    found = checks.check_limits(traj, Limits.uniform(1, limit, 1e3, 1e6))[0]
    assert not found.velocity.ok
    assert found.velocity.worst_excess == pytest.approx(amp * w - limit, rel=1e-6)


def test_a_single_linear_piece_from_rest_is_c0_and_its_acceleration_unbounded():
    traj = Trajectory(np.array([0.0, 2.0]), np.array([[[0.0], [0.5]]]))
    rest = np.zeros(1)
    assert checks.continuity(traj, rest, rest) == "C0"
    found = checks.check_limits(traj, Limits.uniform(1, 1.0, 1.0), rest, rest)[0]
    assert found.acceleration.unbounded and not found.acceleration.ok
    # Without the rest states only the interior counts (a single piece: nothing to jump).
    assert checks.continuity(traj) == "C2"


def test_interior_velocity_jump_makes_c0_and_acceleration_jump_c1():
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0], [1.0], [0.0]])
    linear = Trajectory(t, np.stack([q[:-1], np.diff(q, axis=0)], axis=1))
    assert checks.continuity(linear) == "C0"
    # rest at every knot, unequal steps: the acceleration steps at t = 1 (-6 vs +12)
    cubic = from_hermite(t, np.array([[0.0], [1.0], [3.0]]), np.zeros_like(q))
    assert checks.continuity(cubic) == "C1"
