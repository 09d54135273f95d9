"""Ruckig method: oracles are direct ``ruckig`` calls (durations, ``at_time``), dense finite
differences of the positions (a difference quotient is a weighted mean of the derivative, so it
cannot exceed the true peak), and the waypoints themselves."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig

from solvers.methods import METHODS
from solvers.plan import plan, run_method
from solvers.problem import Limits, MotionType, Problem

METHOD = METHODS["ruckig"]


def _problem(q, vmax=1.5, amax=3.0, jmax=20.0, **kw):
    q = np.asarray(q, dtype=float)
    dof = q.shape[1]

    def arr(x):
        return np.full(dof, float(x)) if np.isscalar(x) else np.asarray(x, dtype=float)

    return Problem(tuple(f"j{i}" for i in range(dof)), q, Limits(arr(vmax), arr(amax), arr(jmax)),
                   **kw)


def _random(seed, n=6, dof=6):
    rng = np.random.default_rng(200 + seed)
    return _problem(rng.uniform(-1.5, 1.5, (n, dof)), rng.uniform(1.0, 2.5, dof),
                    rng.uniform(2.0, 6.0, dof), rng.uniform(10.0, 40.0, dof))


def _run(problem, **options):
    return run_method(METHOD, problem.with_options({**METHOD.option_defaults(), **options}))


def _diag(result, name):
    return next(d for d in result.diagnostics if d.name == name).values


def _direct(p0, p1, lim, v0=None, v1=None, sync=ruckig.Synchronization.Time):
    dof = len(p0)
    otg = ruckig.Ruckig(dof)
    inp = ruckig.InputParameter(dof)
    inp.current_position = list(p0)
    inp.target_position = list(p1)
    if v0 is not None:
        inp.current_velocity = list(v0)
    if v1 is not None:
        inp.target_velocity = list(v1)
    inp.max_velocity = list(lim.max_velocity)
    inp.max_acceleration = list(lim.max_acceleration)
    inp.max_jerk = list(lim.max_jerk)
    inp.synchronization = sync
    traj = ruckig.Trajectory(dof)
    assert otg.calculate(inp, traj) in (ruckig.Result.Working, ruckig.Result.Finished)
    return traj


@pytest.mark.parametrize("seed", range(4))
def test_single_segment_duration_equals_direct_ruckig_call(seed):
    problem = _random(seed, n=2)
    result = _run(problem)
    assert result.ok, result.message
    direct = _direct(problem.positions[0], problem.positions[1], problem.limits)
    assert result.trajectory.duration == pytest.approx(direct.duration, rel=1e-12)


def test_single_segment_with_start_and_end_velocity_equals_direct_call():
    problem = _random(9, n=2)
    v = np.zeros((2, 6))
    v[0] = 0.4 * problem.limits.max_velocity
    v[1] = -0.3 * problem.limits.max_velocity
    problem.velocities = v
    result = _run(problem)
    assert result.ok and result.limits_ok, result.message
    direct = _direct(problem.positions[0], problem.positions[1], problem.limits, v[0], v[1])
    assert result.trajectory.duration == pytest.approx(direct.duration, rel=1e-12)


@pytest.mark.parametrize("seed", [0, 5])
def test_exact_cubic_pieces_equal_ruckig_at_time_densely(seed):
    problem = _random(seed, n=2)
    traj = _run(problem).trajectory
    direct = _direct(problem.positions[0], problem.positions[1], problem.limits)
    t = np.linspace(0.0, direct.duration, 2001)
    want = np.array([direct.at_time(float(x)) for x in t])  # (m, 3, dof)
    for d in range(3):
        np.testing.assert_allclose(traj.evaluate(t, d), want[:, d, :], atol=1e-9)
    assert traj.poly.shape[1] == 4  # cubic pieces


@pytest.mark.parametrize("motion", list(MotionType))
@pytest.mark.parametrize("seed", [0, 1])
def test_chained_trajectory_passes_through_every_waypoint_exactly(seed, motion):
    problem = _random(seed, n=7)
    problem.motion = motion
    result = _run(problem)
    assert result.ok, result.message
    assert result.passes_through_waypoints
    q = result.trajectory.evaluate(result.solution.waypoint_times)
    np.testing.assert_allclose(q, problem.positions, atol=1e-10)


@pytest.mark.parametrize("motion", list(MotionType))
@pytest.mark.parametrize("seed", [2, 3])
def test_within_limits_jerk_included_dense_and_finite_differences(seed, motion):
    problem = _random(seed, n=6)
    problem.motion = motion
    [result] = plan(problem, ["ruckig"])
    assert result.ok and result.limits_ok, [(c.velocity, c.acceleration, c.jerk)
                                             for c in result.joint_checks]
    assert result.continuity == "C2"
    traj = result.trajectory
    h = 2e-3
    q = traj.evaluate(np.arange(0.0, traj.duration, h))
    lim = problem.limits
    for k, cap in ((1, lim.max_velocity), (2, lim.max_acceleration), (3, lim.max_jerk)):
        peak = np.max(np.abs(np.diff(q, k, axis=0)), axis=0) / h**k
        assert np.all(peak <= cap * (1 + 1e-6) + 1e-5), (k, peak, cap)


def test_interior_pass_through_state_is_toppra_velocity_and_acceleration():
    problem = _random(4, n=5)
    result = _run(problem)
    assert _diag(result, "velocity_scale_applied") == [1.0]
    toppra = run_method(METHODS["toppra"], problem.with_options(
        {**METHODS["toppra"].option_defaults(), "certificate": 0}))
    v_toppra = toppra.trajectory.evaluate(toppra.solution.waypoint_times, 1)
    v_ruckig = result.trajectory.evaluate(result.solution.waypoint_times, 1)
    np.testing.assert_allclose(v_ruckig[1:-1], v_toppra[1:-1], atol=1e-9)
    # accelerations: the mean of TOPPRA's two sides, shrunk to a valid Ruckig state
    tt, lim = toppra.trajectory, problem.limits
    want = np.array([0.5 * (tt.one_sided(t, 2, "left") + tt.one_sided(t, 2, "right"))
                     for t in toppra.solution.waypoint_times[1:-1]])
    room = np.maximum(lim.max_velocity - np.abs(v_toppra[1:-1]), 0.0)
    cap = np.minimum(lim.max_acceleration, np.sqrt(2 * lim.max_jerk * room))
    want = np.clip(want, -cap, cap)
    a = result.trajectory.evaluate(result.solution.waypoint_times[1:-1], 2)
    np.testing.assert_allclose(a, want, atol=1e-6 * np.max(lim.max_acceleration))
    zero = _run(problem, pass_through_acceleration=0)
    a0 = zero.trajectory.evaluate(zero.solution.waypoint_times[1:-1], 2)
    np.testing.assert_allclose(a0, 0.0, atol=1e-9)
    assert result.trajectory.duration < zero.trajectory.duration


def test_simultaneous_segment_lasts_as_long_as_the_slowest_joint_alone():
    problem = _random(6, n=3)
    problem.motion = MotionType.SIMULTANEOUS
    result = _run(problem)
    q, lim = problem.positions, problem.limits
    for i, dur in enumerate(_diag(result, "segment_durations")):
        alone = [_direct([q[i, d]], [q[i + 1, d]], Limits(lim.max_velocity[d:d + 1],
                 lim.max_acceleration[d:d + 1], lim.max_jerk[d:d + 1])).duration
                 for d in range(problem.dof)]
        assert dur == pytest.approx(max(alone), rel=1e-12)


def test_axis_by_axis_lasts_the_sum_of_single_joint_moves():
    problem = _random(7, n=3, dof=3)
    problem.motion = MotionType.AXIS_BY_AXIS
    result = _run(problem)
    q, lim = problem.positions, problem.limits
    total = sum(_direct([q[i, d]], [q[i + 1, d]], Limits(lim.max_velocity[d:d + 1],
                lim.max_acceleration[d:d + 1], lim.max_jerk[d:d + 1])).duration
                for i in range(2) for d in range(3))
    assert result.trajectory.duration == pytest.approx(total, rel=1e-12)


def test_path_deviation_is_reported_and_matches_an_independent_dense_measure():
    problem = _random(8, n=4)
    result = _run(problem)
    reported = _diag(result, "deviation_from_polyline")[0]
    traj, wt, q = result.trajectory, result.solution.waypoint_times, problem.positions
    worst = 0.0
    for i in range(len(q) - 1):
        p = traj.evaluate(np.linspace(wt[i], wt[i + 1], 5000))
        a, ab = q[i], q[i + 1] - q[i]
        w = np.clip((p - a) @ ab / (ab @ ab), 0, 1)
        worst = max(worst, float(np.max(np.linalg.norm(p - a - w[:, None] * ab, axis=1))))
    assert worst > 0.0
    assert reported == pytest.approx(worst, rel=1e-2)
    assert _diag(result, "deviation_from_spline_path")[0] > 0.0


def test_missing_jerk_limit_is_not_applicable_and_says_give_max_jerk():
    result = _run(_problem([[0.0, 0.0], [1.0, 1.0]], jmax=np.inf))
    assert result.status == "NOT_APPLICABLE" and "max_jerk" in result.message


def test_duplicate_waypoints_are_passed_through_at_one_time():
    q = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [0.0, 1.0]])
    result = _run(_problem(q))
    without = _run(_problem(q[[0, 1, 3]]))
    assert result.ok and result.passes_through_waypoints
    assert result.trajectory.duration == pytest.approx(without.trajectory.duration, rel=1e-12)
    wt = result.solution.waypoint_times
    assert wt[1] == wt[2]


@pytest.mark.parametrize("q", [[[0.3, -0.2]], [[0.3, -0.2], [0.3, -0.2]]])
def test_zero_length_path_and_all_zero_motion_are_a_clean_hold(q):
    result = _run(_problem(q))
    assert result.ok and result.limits_ok
    assert result.trajectory.duration == 0.0 and np.all(np.isfinite(result.trajectory.poly))


def test_zero_length_path_with_start_velocity_brakes_and_returns():
    v = np.array([[0.5, 0.0], [0.0, 0.0]])
    result = _run(_problem([[0.0, 0.0], [0.0, 0.0]], velocities=v))
    assert result.ok and result.limits_ok, result.message
    traj = result.trajectory
    np.testing.assert_allclose(traj.evaluate(0.0, 1), v[0], atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(traj.duration), [0.0, 0.0], atol=1e-10)


@pytest.mark.parametrize("vmax, amax, jmax", [(0.0, 2.0, 5.0), (1.0, 0.0, 5.0),
                                              (1.0, 2.0, 0.0), (np.nan, 2.0, 5.0)])
def test_zero_or_non_finite_limits_are_invalid_argument(vmax, amax, jmax):
    result = _run(_problem([[0.0, 0.0], [1.0, 1.0], [0.0, 2.0]], vmax, amax, jmax))
    assert result.status == "FAILED" and result.reason == "INVALID_ARGUMENT"


def test_feasible_requested_times_are_met_and_short_ones_are_listed():
    problem = _random(10, n=4)
    free = _run(problem)
    slow = np.concatenate([[0.0], np.cumsum(2.0 * np.diff(free.solution.waypoint_times))])
    problem.times = slow
    result = _run(problem)
    assert result.ok and result.limits_ok and result.passes_through_waypoints
    np.testing.assert_allclose(result.solution.waypoint_times, slow, rtol=1e-9, atol=1e-12)
    assert _diag(result, "requested_times") == []
    problem.times = 0.5 * slow / 2.0  # half the time-optimal durations: impossible
    short = _run(problem)
    assert short.ok and short.limits_ok
    assert len(_diag(short, "requested_times")) == 3
    ignored = _run(problem, use_times=0)
    assert ignored.trajectory.duration == pytest.approx(free.trajectory.duration, rel=1e-12)


def test_with_requested_times_waypoint_states_are_the_c2_spline_states():
    from scipy.interpolate import CubicSpline

    problem = _random(11, n=5)
    free = _run(problem)
    times = np.concatenate([[0.0], np.cumsum(3.0 * np.diff(free.solution.waypoint_times))])
    problem.times = times
    result = _run(problem)
    assert result.ok and result.limits_ok
    cs = CubicSpline(times, problem.positions, bc_type="clamped")
    wt = result.solution.waypoint_times
    np.testing.assert_allclose(wt, times, rtol=1e-9)
    traj = result.trajectory
    np.testing.assert_allclose(traj.evaluate(wt[1:-1], 1), cs(times[1:-1], 1), atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(wt[1:-1], 2), cs(times[1:-1], 2), atol=1e-9)


def test_exact_piece_extrema_match_a_dense_sample_of_each_piece():
    from solvers.optimal.ruckig_method import piece_extrema

    result = _run(_random(12, n=5))
    traj = result.trajectory
    vp, ap, jp = piece_extrema(traj)
    want = np.zeros((3, traj.dof))
    for i in range(traj.pieces):
        a, b = traj.breaks[i], traj.breaks[i + 1]
        t = a + (b - a) * np.linspace(0.0, 1.0, 201)[:-1]
        t = np.append(t, b - 1e-12 * max(1.0, b))
        for d in range(3):
            want[d] = np.maximum(want[d], np.abs(traj.evaluate(t, d + 1)).max(axis=0))
    np.testing.assert_allclose([vp, ap, jp], want, rtol=1e-6, atol=1e-9)
