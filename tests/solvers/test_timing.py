"""Times from the limits (solvers.timing) against closed forms and dense sampling.

Oracles: eq. 13 and the cycloid peaks of eq. 16 worked by hand; numpy.polynomial derivatives
sampled densely for the exact per-piece peaks; a dense re-check of the fitted trajectory.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from solvers import timing
from solvers.interpolants import linear, sinusoidal, trapezoid
from solvers.problem import Limits
from solvers.trajectory import Trajectory, from_hermite


def test_eq13_and_cycloid_minimum_times_by_hand():
    d = np.array([2.0, 0.2, 0.0, -2.0])
    # V = 1, a = 2: full profile 2/1 + 1/2 = 2.5 s; triangular (a d = 0.4 < 1) 2 sqrt(0.1)
    np.testing.assert_allclose(trapezoid.trapezoid_time(d, 1.0, 2.0),
                               [2.5, 2 * np.sqrt(0.1), 0.0, 2.5], rtol=1e-15)
    # cycloid: peak speed 2|d|/T, peak acceleration 2 pi |d|/T^2, peak jerk 4 pi^2 |d|/T^3
    T = sinusoidal.cycloid_time(np.array([0.5, 10.0, 1.0]), 1.0, 1.0,
                                np.array([np.inf, np.inf, 2.0]))
    np.testing.assert_allclose(T, [np.sqrt(np.pi), 20.0, np.cbrt(2 * np.pi**2)], rtol=1e-15)
    np.testing.assert_allclose(linear.linear_time(d, 0.5, 1.0), [4.0, 0.4, 0.0, 4.0])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_exact_piece_peaks_equal_a_dense_sample_of_the_derivatives(seed):
    rng = np.random.default_rng(seed)
    n, dof = int(rng.integers(1, 6)), int(rng.integers(1, 4))
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 2.0, n))])
    poly = rng.normal(size=(n, 4, dof))
    traj = Trajectory(breaks, poly)
    v_peak, a_peak = timing.piece_peaks(traj)
    for i in range(n):
        tau = np.linspace(0.0, breaks[i + 1] - breaks[i], 20001)
        for j in range(dof):
            c = poly[i, :, j]
            v = np.abs(P.polyval(tau, P.polyder(c)))
            a = np.abs(P.polyval(tau, P.polyder(c, 2)))
            assert v_peak[i, j] == pytest.approx(v.max(), rel=1e-6, abs=1e-9)
            assert a_peak[i, j] == pytest.approx(a.max(), rel=1e-12, abs=1e-12)


def test_fitted_times_meet_the_limits_tightly_on_a_dense_recheck():
    q = np.array([[0.0, 0.0], [2.0, 1.0], [4.0, -1.0], [4.5, 0.0]])
    lim = Limits(np.array([1.0, 0.8]), np.array([1.0, 2.0]), np.full(2, np.inf))
    times = np.array([0.0, 0.5, 1.0, 1.5])  # far too fast

    def build(t):
        return from_hermite(t, q, np.zeros_like(q))

    traj, used, ratio = timing.fit_times(build, times, lim)
    t = np.linspace(0.0, traj.duration, 200001)
    v = np.max(np.abs(traj.evaluate(t, 1)), axis=0)
    a = np.max(np.abs(traj.evaluate(t, 2)), axis=0)
    assert np.all(v <= lim.max_velocity * (1 + 1e-6))
    assert np.all(a <= lim.max_acceleration * (1 + 1e-6))
    # tight: some joint is at a limit (velocity, or acceleration)
    assert max(np.max(v / lim.max_velocity), np.max(a / lim.max_acceleration)) > 0.999
    assert ratio <= 1.0 + 1e-9 and np.all(np.diff(used) > np.diff(times))


def test_a_piece_across_a_knot_counts_for_the_shorter_segment():
    times = np.array([0.0, 1.0, 1.5, 4.0])
    # inside segment 0; across knot 1 (segments 0 and 1: 1 s and 0.5 s); inside segment 2,
    # its start an ulp below knot 2; across knot 2 (segments 1 and 2: 0.5 s and 2.5 s)
    breaks = np.array([0.0, 0.8, 1.2, np.nextafter(1.5, 0.0), 3.0, 4.0])
    seg = timing._segment_of_pieces(breaks, times)
    np.testing.assert_array_equal(seg, [0, 1, 1, 2, 2])
    across = np.array([0.0, 0.2, 1.6, 4.0])  # piece 1 spans segment 1 whole: the shortest
    np.testing.assert_array_equal(timing._segment_of_pieces(across, times), [0, 1, 2])
    # a repeated waypoint (segment 1 of zero length) is never the one lengthened
    twin = np.array([0.0, 1.0, 1.0, 1.2])
    np.testing.assert_array_equal(
        timing._segment_of_pieces(np.array([0.0, 0.9, 1.05, 1.2]), twin), [0, 2, 2])


def test_a_near_duplicate_first_waypoint_does_not_slow_the_blend_by_orders():
    """Hypothesis found this one: waypoints 0, 1.6e-18 and 1 rad, starting at 0.5 rad/s
    (V = A = 1). The via blend just after the start exceeded the acceleration limit, was
    counted for the long second segment, and every round stretched that one: the fitted
    blend lasted 1e7 s, and its end blend grew too short against that duration to be kept
    (the end velocity was 1e-7 rad/s, not 0)."""
    from solvers.plan import plan
    from solvers.problem import Problem

    lim = Limits(np.array([1.0]), np.array([1.0]), np.array([np.inf]))
    p = Problem(("j0",), np.array([[0.0], [1.60093214e-18], [1.0]]), lim,
                velocities=np.array([[0.5], [0.0], [0.0]]), pass_through_given=True)
    [res] = plan(p, ["parabolic_blend"])
    assert res.limits_ok
    tr = res.trajectory
    assert tr.one_sided(tr.breaks[0], 1, "right")[0] == pytest.approx(0.5, abs=1e-12)
    assert tr.one_sided(tr.breaks[-1], 1, "left")[0] == pytest.approx(0.0, abs=1e-9)
    t = np.linspace(0.0, tr.duration, 200_001)
    assert np.max(np.abs(tr.evaluate(t, 1))) <= 1.0 + 1e-9
    assert np.max(np.abs(tr.evaluate(t, 2))) <= 1.0 + 1e-9
    # the 1 rad segment keeps its eq.-13 time (1/V + V/A = 2 s); only the first is lengthened
    seg = next(d for d in res.diagnostics if d.name == "segment_times").values
    assert seg[1] == pytest.approx(trapezoid.trapezoid_time(1.0, 1.0, 1.0), rel=1e-6)
    assert seg[1] == pytest.approx(2.0, rel=1e-6)


def test_a_near_duplicate_last_waypoint_does_not_slow_the_blend_by_orders():
    """Hypothesis found this one too: joint 0 moves 1 rad, then the waypoint repeats and the
    last one moves joint 1 by 3e-23 rad. The blend at the repeated waypoint exceeded the
    acceleration limit; counted for the zero-length segment between the twins, it made no
    progress there, and the uniform stretch that followed made the move last 5e5 s."""
    from solvers.plan import plan
    from solvers.problem import Problem

    lim = Limits(np.array([0.25, 1.0]), np.array([1.0, 1.0]), np.array([np.inf, np.inf]))
    q = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 3.23279841e-23]])
    p = Problem(("j0", "j1"), q, lim, velocities=np.zeros((4, 2)), pass_through_given=True)
    [res] = plan(p, ["parabolic_blend"])
    assert res.limits_ok
    tr = res.trajectory
    np.testing.assert_allclose(tr.one_sided(tr.breaks[-1], 1, "left"), [0.0, 0.0], atol=1e-9)
    # joint 0's own eq.-13 time for its 1 rad: 1 / 0.25 + 0.25 / 1 = 4.25 s
    solo = float(trapezoid.trapezoid_time(1.0, 0.25, 1.0))
    assert solo == pytest.approx(4.25)
    assert solo <= tr.duration <= 1.1 * solo


def test_a_hermite_cubic_with_a_given_end_velocity_is_stretched_to_its_shortest_time():
    """A 2-waypoint cubic from rest to v1 over d: its end acceleration (4 v1 - 6 d / T) / T
    first grows with T, then falls, so stretching by the ratio barely helped and the fit
    gave up above the limit. The shortest T with |a| <= A is the larger root of
    A T^2 - 4 v1 T + 6 d = 0 (the start acceleration (6 d / T - 2 v1) / T stays within A
    there); the fit must find it."""
    from solvers.plan import plan
    from solvers.problem import Problem

    d, v1, a, v = 0.875, 0.98, 0.7, 1.7
    p = Problem(("j0",), np.array([[0.0], [d]]), Limits(np.array([v]), np.array([a]),
                                                        np.array([np.inf])),
                velocities=np.array([[0.0], [v1]]), pass_through_given=False)
    shortest = (4 * v1 + np.sqrt(16 * v1**2 - 24 * d * a)) / (2 * a)
    assert abs(6 * d / shortest - 2 * v1) / shortest <= a
    for res in plan(p, ["cubic_spline", "cubic_heuristic"]):
        assert res.limits_ok, res.method
        assert res.trajectory.duration == pytest.approx(shortest, rel=1e-8), res.method
        assert not [x for x in res.diagnostics if x.name == "time_fit_incomplete"]
