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


def _hand_built():
    """Trajectories whose classes and impulse times are known by construction (2 joints)."""
    # C0 at t = 1: joint 1's velocity jumps from 1 to -1 there (joint 0 holds still)
    tent = Trajectory(np.array([0.0, 1.0, 2.0]),
                      np.array([[[0.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, -1.0]]]))
    # C1 at t = 1: the rest-to-rest cubics of unequal steps step their acceleration there
    step = from_hermite(np.array([0.0, 1.0, 2.0]), np.array([[0.0, 0.0], [1.0, 0.5],
                                                              [3.0, 0.5]]), np.zeros((3, 2)))
    # C2 inside, one piece; from rest to rest its acceleration jumps at both ends
    single = from_hermite(np.array([0.0, 3.0]), np.array([[0.0, 0.0], [1.0, -2.0]]),
                          np.zeros((2, 2)))
    # DISCONTINUOUS at t = 0.5: the position of joint 0 steps by 0.25; starts moving
    jump = Trajectory(np.array([0.0, 0.5, 1.5]),
                      np.array([[[0.0, 0.0], [1.0, 0.0]], [[0.75, 0.0], [1.0, 0.0]]]))
    return {"tent": tent, "step": step, "single": single, "jump": jump}


@pytest.mark.parametrize("order", [("tent", "step", "single", "jump"),
                                   ("jump", "single", "step", "tent"),
                                   ("single", "jump", "tent", "step")])
def test_many_trajectories_checked_together_keep_their_own_boundaries(order):
    # check_many checks all in one pass over their pieces: the answer of each must be its
    # own, known by construction (the row between two trajectories is no boundary), in any
    # order, with and without the rest states at the ends
    built = _hand_built()
    trajs = [built[name] for name in order]
    lim = Limits.uniform(2, 10.0, 100.0, 1e3)
    rest = np.zeros(2)
    alone = {"tent": ("C0", None), "step": ("C1", None), "single": ("C2", None),
             "jump": ("DISCONTINUOUS", None)}
    at_rest = {"tent": "C0", "step": "C1", "single": "C2", "jump": "DISCONTINUOUS"}
    for found, name in zip(checks.check_many(trajs, lim), order, strict=True):
        assert found.continuity == alone[name][0], name
    for found, name in zip(checks.check_many(trajs, lim, rest, rest), order, strict=True):
        assert found.continuity == at_rest[name], name
        acc = [j.acceleration for j in found.joint_checks]
        jerk = [j.jerk for j in found.joint_checks]
        # an impulse is reported at the first interior boundary that has one, else at the
        # start, else at the end
        if name == "tent":  # joint 1: at t = 1, and at the start (velocity 1 against rest)
            assert acc[1].unbounded and acc[1].time_of_peak == 1.0
            assert not acc[0].unbounded and jerk[1].unbounded
        if name == "step":  # from rest, so only acceleration steps: at t = 1 and the ends
            assert not acc[0].unbounded and not acc[1].unbounded
            assert jerk[0].unbounded and jerk[0].time_of_peak == 1.0
        if name == "single":  # no interior boundary; acceleration 6 dq / T^2 at both ends
            assert jerk[0].unbounded and jerk[0].time_of_peak == 0.0
            assert jerk[1].unbounded and not acc[1].unbounded
            assert acc[0].peak == pytest.approx(6 * 1.0 / 9.0, rel=1e-12)
        if name == "jump":  # velocity 1 from rest at t = 0, ends moving at 1.5
            assert acc[0].unbounded and acc[0].time_of_peak == 0.0
            assert not acc[1].unbounded and not jerk[1].unbounded
    # without rest states only the interior boundaries count
    for found, name in zip(checks.check_many(trajs, lim), order, strict=True):
        jerk = [j.jerk for j in found.joint_checks]
        if name == "single":
            assert not any(j.unbounded for j in jerk)
        if name == "tent":
            assert jerk[1].unbounded and jerk[1].time_of_peak == 1.0
            assert not jerk[0].unbounded
        if name == "step":
            assert jerk[0].unbounded and jerk[0].time_of_peak == 1.0
