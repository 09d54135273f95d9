"""topp_jerk: the oracles are the plan's dense check and finite differences of the positions (a
difference quotient is a mean of the derivative, so it never exceeds the true peak), the
projection onto a path built directly with toppra from the waypoints, and direct toppra and
Ruckig calls bounding the duration from below."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import ruckig
import toppra
import toppra.algorithm as ta
import toppra.constraint as tc
from scipy.spatial import cKDTree

from solvers.methods import METHODS
from solvers.plan import run_method
from solvers.problem import Cancelled, Deadline, Limits, MotionType, Problem, SolverError

METHOD = METHODS["topp_jerk"]
VMAX = np.array([2.0, 2.0, 2.5, 3.0, 3.0, 3.5])
AMAX = np.array([4.0, 4.0, 5.0, 8.0, 8.0, 10.0])
JMAX = np.array([20.0, 20.0, 25.0, 40.0, 40.0, 50.0])


def _problem(q, vmax=VMAX, amax=AMAX, jmax=JMAX, **kw):
    q = np.asarray(q, dtype=float)
    dof = q.shape[1]
    lim = Limits(*(np.broadcast_to(np.asarray(x, float), (dof,)).copy()
                   for x in (vmax, amax, jmax)))
    return Problem(tuple(f"j{i}" for i in range(dof)), q, lim, **kw)


def _random(seed):
    """The benchmark's problem: 8 random waypoints of 6 joints."""
    return _problem(np.random.default_rng(seed).uniform(-1.5, 1.5, (8, 6)))


def _run(problem, **options):
    return run_method(METHOD, problem.with_options({**METHOD.option_defaults(), **options}))


def _diag(result, name):
    return next(d for d in result.diagnostics if d.name == name)


def _toppra_direct(problem, points=4000):
    """toppra called directly: chord-length clamped spline through the waypoints, no jerk."""
    q = problem.positions
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    path = toppra.SplineInterpolator(ss, q, bc_type="clamped")
    inst = ta.TOPPRA([tc.JointVelocityConstraint(problem.limits.max_velocity),
                      tc.JointAccelerationConstraint(problem.limits.max_acceleration)], path,
                     gridpoints=np.linspace(0.0, ss[-1], points), solver_wrapper="seidel",
                     parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    assert traj is not None
    return path, traj


def _distance_to_path(path, samples):
    """Joint-space distance of each sample from the path: nearest of 20001 path points, then
    Newton steps on (q(s) - p) . q'(s) = 0."""
    s_tab = np.linspace(path.path_interval[0], path.path_interval[1], 20001)
    _, idx = cKDTree(path(s_tab)).query(samples)
    s = s_tab[idx]
    for _ in range(8):
        d = path(s) - samples
        f = np.sum(d * path(s, 1), axis=1)
        df = np.sum(path(s, 1) ** 2, axis=1) + np.sum(d * path(s, 2), axis=1)
        s = np.clip(s - f / df, *path.path_interval)
    return np.linalg.norm(path(s) - samples, axis=1)


def _fd_peaks(traj, h=1e-3):
    t = np.arange(0.0, traj.duration, h)
    q = traj.evaluate(t)
    return [np.max(np.abs(np.diff(q, k, axis=0)), axis=0) / h**k for k in (1, 2, 3)]


@pytest.mark.parametrize("seed", range(10))
def test_dense_check_and_finite_differences_stay_within_every_limit(seed):
    problem = _random(seed)
    result = _run(problem)
    assert result.ok, result.message
    assert result.limits_ok, [(j, c) for j, c in enumerate(result.joint_checks) if not c.ok]
    assert result.continuity == "C2" and result.passes_through_waypoints
    for peak, cap in zip(_fd_peaks(result.trajectory), (VMAX, AMAX, JMAX), strict=True):
        assert np.all(peak <= cap * (1 + 1e-6)), peak / cap


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stays_on_toppras_path_and_is_never_faster_than_toppra(seed):
    problem = _random(seed)
    result = _run(problem)
    assert result.ok, result.message
    path, direct = _toppra_direct(problem)
    traj = result.trajectory
    samples = traj.evaluate(np.linspace(0.0, traj.duration, 3000))
    assert np.max(_distance_to_path(path, samples)) <= 1e-6
    assert traj.duration > direct.duration  # the jerk limit can only cost time
    assert _diag(result, "duration_over_toppra").values[0] > 1.0
    assert 0.0 < _diag(result, "jerk_binding_fraction").values[0] <= 1.0


def test_duration_within_one_percent_of_a_four_times_finer_grid():
    rng = np.random.default_rng(7)
    problem = _problem(rng.uniform(-1.0, 1.0, (4, 3)), VMAX[:3], AMAX[:3], JMAX[:3])
    coarse = _run(problem)
    assert coarse.ok, coarse.message
    points = int(_diag(coarse, "grid_point_count").values[0])
    fine = _run(problem, grid_points=4 * points, time_cap=60.0)
    assert fine.ok and fine.limits_ok and coarse.limits_ok
    assert coarse.trajectory.duration <= 1.01 * fine.trajectory.duration


@pytest.mark.parametrize(("q1", "v", "a", "j"), [(1.0, 1.0, 2.0, 10.0), (2.0, 1.5, 3.0, 5.0),
                                                 (0.3, 2.0, 2.0, 50.0)])
def test_one_joint_is_at_most_four_percent_slower_than_ruckigs_optimum(q1, v, a, j):
    # one joint: any monotone motion from 0 to q1 follows the path, so Ruckig's time-optimal
    # rest-to-rest motion bounds the duration from below
    result = _run(_problem([[0.0], [q1]], v, a, j))
    assert result.ok and result.limits_ok, result.message
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [q1]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    out = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, out)
    assert out.duration <= result.trajectory.duration <= 1.04 * out.duration


def test_a_huge_jerk_limit_gives_toppras_duration_and_no_binding_jerk():
    problem = _random(0)
    problem = _problem(problem.positions, jmax=1e6)
    result = _run(problem)
    assert result.ok and result.limits_ok, result.message
    _, direct = _toppra_direct(problem)
    assert direct.duration < result.trajectory.duration <= 1.02 * direct.duration
    assert _diag(result, "jerk_binding_fraction").values[0] == 0.0


def test_requested_start_velocity_is_met_and_the_start_acceleration_reported():
    v0 = np.array([0.3, -0.2, 0.1])
    problem = _problem([[0.0, 0.0, 0.0], [0.8, -0.5, 0.4], [1.2, 0.3, -0.2]], VMAX[:3],
                       AMAX[:3], JMAX[:3], velocities=np.stack([v0, np.zeros(3), np.zeros(3)]),
                       pass_through_given=False)
    result = _run(problem)
    assert result.ok, result.message
    np.testing.assert_allclose(result.trajectory.evaluate(0.0, 1), v0, atol=1e-9)
    np.testing.assert_allclose(result.trajectory.evaluate(result.trajectory.duration, 1),
                               np.zeros(3), atol=1e-9)
    assert _diag(result, "end_acceleration").values[0] != 0.0


def test_an_unreachable_jerk_limit_fails_naming_the_constraint_and_joint():
    # a start velocity fixes sd and sdd at s = 0; a tiny jerk limit then cannot hold there
    v0 = np.array([1.0, -0.8, 0.5])
    problem = _problem([[0.0, 0.0, 0.0], [0.8, -0.5, 0.4], [1.2, 0.3, -0.2]], VMAX[:3],
                       AMAX[:3], 1e-4, velocities=np.stack([v0, np.zeros(3), np.zeros(3)]),
                       pass_through_given=False)
    result = _run(problem)
    assert result.status == "FAILED" and result.reason == "INFEASIBLE", result.message
    assert "joint" in result.message and "grid" in result.message


def test_not_applicable_without_a_jerk_limit_or_to_uncoordinated_motion():
    q = _random(0).positions
    assert _run(_problem(q, jmax=np.inf)).status == "NOT_APPLICABLE"
    assert _run(_problem(q, motion=MotionType.SIMULTANEOUS)).status == "NOT_APPLICABLE"


def test_time_cap_and_deadline_stop_the_solve():
    problem = _random(1)
    result = _run(problem, time_cap=1e-6)
    assert result.reason == "INFEASIBLE" and "time cap" in result.message
    calls = iter(range(10**6))
    cancelled = Deadline(None, lambda: next(calls) > 20)  # cancelled inside the first solve
    with pytest.raises(Cancelled):
        METHOD.solve(replace(problem, options=METHOD.option_defaults(), deadline=cancelled))


def test_invalid_jerk_limit_is_rejected():
    with pytest.raises(SolverError) as err:
        METHOD.solve(_problem(_random(0).positions, jmax=-1.0))
    assert err.value.reason == "INVALID_ARGUMENT" and "max_jerk" in err.value.message


def test_listed_with_its_options_and_reusing_the_splines_knots():
    assert METHOD.reuses_knots_of == "cubic_spline"
    names = [o.name for o in METHOD.options]
    assert {"grid_points", "time_cap", "joints_per_point"} <= set(names)
    assert dict((o.name, o.unit) for o in METHOD.options)["time_cap"] == "s"


def test_an_unfinished_remedy_is_slowed_down_in_time_until_within_every_limit(monkeypatch):
    from solvers.optimal import topp_jerk

    monkeypatch.setattr(topp_jerk, "MAX_ROUNDS", 1)  # stop after the first solve
    result = _run(_random(4))
    assert result.ok and result.limits_ok, result.message
    assert _diag(result, "final_time_scale").values[0] > 1.0
    assert "slowed down in time" in _diag(result, "note").text


def test_too_many_waypoints_for_the_automatic_grid_is_not_applicable():
    q = np.cumsum(np.random.default_rng(3).uniform(-0.2, 0.2, (260, 6)), axis=0)
    result = _run(_problem(q))
    assert result.status == "NOT_APPLICABLE" and "grid_points" in result.message


def test_peak_measure_between_the_constrained_points_matches_a_dense_sample():
    # the oracle: the trajectory's own evaluation at 4000 local times per piece, both ends
    # included (one-sided); the measure (samples refined by Newton steps) may only be
    # (slightly) above it, never below
    from solvers.optimal.topp_jerk_pieces import piece_peaks
    from solvers.trajectory import Trajectory

    rng = np.random.default_rng(5)
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.2, 6))])
    traj = Trajectory(breaks, rng.normal(size=(6, 13, 2)))
    measured = piece_peaks(traj)
    for i in range(traj.pieces):
        tau = np.linspace(0.0, breaks[i + 1] - breaks[i], 4000)
        for d, peak in zip((1, 2, 3), measured, strict=True):
            dense = np.max(np.abs(traj.piece_values(np.full(len(tau), i), tau, d)), axis=0)
            assert np.all(peak[i] >= dense * (1 - 1e-9))
            np.testing.assert_allclose(peak[i], dense, rtol=1e-5)
