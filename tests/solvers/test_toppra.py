"""TOPPRA method: oracles are direct toppra calls, toppra's own trajectory evaluation, and dense
finite differences of the positions (a difference quotient is a mean of the derivative, so it
can never exceed the true peak)."""

from __future__ import annotations

import numpy as np
import pytest
import toppra
import toppra.algorithm as ta
import toppra.constraint as tc
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers.methods import METHODS
from solvers.plan import plan, run_method
from solvers.problem import Limits, MotionType, Problem, SolverError

METHOD = METHODS["toppra"]


def _problem(q, vmax=1.5, amax=3.0, **kw):
    q = np.asarray(q, dtype=float)
    dof = q.shape[1]
    lim = Limits(np.full(dof, vmax) if np.isscalar(vmax) else np.asarray(vmax, float),
                 np.full(dof, amax) if np.isscalar(amax) else np.asarray(amax, float),
                 np.full(dof, np.inf))
    return Problem(tuple(f"j{i}" for i in range(dof)), q, lim, **kw)


def _run(problem, **options):
    return run_method(METHOD, problem.with_options({**METHOD.option_defaults(), **options}))


def _diag(result, name):
    return next(d for d in result.diagnostics if d.name == name)


def _random(seed, n=6, dof=6, spread=1.5):
    rng = np.random.default_rng(seed)
    vmax = rng.uniform(1.0, 2.5, dof)
    amax = rng.uniform(2.0, 6.0, dof)
    return _problem(rng.uniform(-spread, spread, (n, dof)), vmax, amax)


def _direct(problem, result):
    """toppra called directly: chord-length clamped spline, the reported grid and limits."""
    q = problem.positions
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    path = toppra.SplineInterpolator(ss, q, bc_type="clamped")
    grid = np.asarray(_diag(result, "grid").values)
    scale = np.asarray(_diag(result, "limit_scale").values)
    vel = tc.JointVelocityConstraint(problem.limits.max_velocity * scale[0])
    acc = tc.JointAccelerationConstraint(problem.limits.max_acceleration * scale[1])
    inst = ta.TOPPRA([vel, acc], path, gridpoints=grid, solver_wrapper="seidel",
                     parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    assert traj is not None
    return traj


def _fd_peaks(traj, h=1e-3):
    """Peak |first|, |second| difference quotients of positions sampled every h."""
    t = np.arange(0.0, traj.duration, h)
    q = traj.evaluate(t)
    v = np.abs(np.diff(q, axis=0)) / h
    a = np.abs(np.diff(q, 2, axis=0)) / h**2
    return v.max(axis=0), a.max(axis=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_duration_equals_direct_toppra_call_on_same_path_and_grid(seed):
    problem = _random(seed)
    result = _run(problem, certificate=0)
    assert result.ok, result.message
    direct = _direct(problem, result)
    assert result.trajectory.duration == pytest.approx(direct.duration, rel=1e-9)


def test_direct_call_with_given_grid_count_matches():
    problem = _random(3, n=4)
    result = _run(problem, grid_points=137, certificate=0)
    assert len(_diag(result, "grid").values) == 137
    assert result.trajectory.duration == pytest.approx(_direct(problem, result).duration,
                                                       rel=1e-9)


@pytest.mark.parametrize("seed", [0, 4])
def test_exact_degree6_trajectory_equals_toppra_own_evaluation(seed):
    problem = _random(seed)
    result = _run(problem, certificate=0)
    traj = result.trajectory
    assert traj.poly.shape[1] == 7  # degree 6 in time
    direct = _direct(problem, result)
    t = np.linspace(0.0, traj.duration, 3001)
    # avoid exact break times for the acceleration (it jumps there)
    t_in = 0.5 * (traj.breaks[:-1] + traj.breaks[1:])
    np.testing.assert_allclose(traj.evaluate(t), direct(t), atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(t, 1), direct(t, 1), atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(t_in, 2), direct(t_in, 2), atol=1e-8)


@pytest.mark.parametrize("seed", [0, 1, 5])
def test_output_within_limits_on_dense_sample_and_by_finite_differences(seed):
    problem = _random(seed)
    [result] = plan(problem, ["toppra"], {"toppra": {"certificate": 0}})
    assert result.ok and result.limits_ok, [(c.velocity, c.acceleration)
                                             for c in result.joint_checks]
    v, a = _fd_peaks(result.trajectory)
    assert np.all(v <= problem.limits.max_velocity * (1 + 1e-6))
    assert np.all(a <= problem.limits.max_acceleration * (1 + 1e-6) + 1e-6)
    # time-optimal: some limit is actually reached
    peaks_v = np.array([c.velocity.peak for c in result.joint_checks])
    peaks_a = np.array([c.acceleration.peak for c in result.joint_checks])
    assert np.max(np.maximum(peaks_v / problem.limits.max_velocity,
                             peaks_a / problem.limits.max_acceleration)) > 0.999


def test_limit_tightening_is_small_and_reported():
    result = _run(_random(0), certificate=0)
    scale = np.asarray(_diag(result, "limit_scale").values)
    assert np.all(scale <= 1.0) and np.all(scale > 0.99)
    assert _diag(result, "toppra_duration").values[0] >= \
        _diag(result, "untightened_duration").values[0] - 1e-12


def test_grid_contains_every_waypoint_and_is_strictly_increasing():
    problem = _random(6, n=7)
    result = _run(problem, certificate=0)
    grid = np.asarray(_diag(result, "grid").values)
    q = problem.positions
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    assert np.all(np.diff(grid) > 0)
    for s in ss:
        assert np.min(np.abs(grid - s)) <= 1e-12 * max(1.0, s)
    assert _diag(result, "grid_point_count").values == [len(grid)]


def test_passes_through_waypoints_at_reported_times():
    problem = _random(7, n=5)
    result = _run(problem, certificate=0)
    assert result.passes_through_waypoints
    np.testing.assert_allclose(result.trajectory.evaluate(result.solution.waypoint_times),
                               problem.positions, atol=1e-9)


def test_nonzero_start_and_end_velocity_are_realised():
    q = [[0.0, 0.0, 0.0], [1.0, 0.5, 0.2], [2.0, 1.0, 1.0]]
    v = np.array([[0.5, 0.2, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0, 0.3]])
    problem = _problem(q, 1.0, 2.0, velocities=v)
    result = _run(problem)
    assert result.ok and result.limits_ok, result.message
    traj = result.trajectory
    np.testing.assert_allclose(traj.one_sided(0.0, 1, "right"), v[0], atol=1e-9)
    np.testing.assert_allclose(traj.one_sided(traj.duration, 1, "left"), v[-1], atol=1e-9)


def test_unreachable_end_velocity_fails_saying_where_and_which_joint():
    q = [[0.0, 0.0, 0.0], [1.0, 0.5, 0.2], [2.0, 1.0, 1.0]]
    v = np.array([[0.0] * 3, [0.0] * 3, [1.0, 1.0, 1.0]])
    result = _run(_problem(q, 1.0, 2.0, velocities=v))
    assert result.status == "FAILED" and result.reason == "INFEASIBLE"
    assert "grid point" in result.message and "joint" in result.message
    assert "tried" in result.message


def test_start_velocity_above_limit_is_a_clear_error():
    v = np.array([[2.0, 0.0], [0.0, 0.0]])
    result = _run(_problem([[0.0, 0.0], [1.0, 1.0]], 1.0, 2.0, velocities=v))
    assert result.reason == "INFEASIBLE" and "exceeds its limit" in result.message


def test_duplicate_waypoints_are_dropped_and_still_passed_through():
    q = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [1.0, 0.5], [0.0, 1.0]])
    with_dups = _run(_problem(q, 1.0, 2.0), certificate=0)
    without = _run(_problem(q[[0, 1, 4]], 1.0, 2.0), certificate=0)
    assert with_dups.ok and with_dups.passes_through_waypoints
    assert with_dups.trajectory.duration == pytest.approx(without.trajectory.duration, rel=1e-12)
    wt = with_dups.solution.waypoint_times
    assert wt[1] == wt[2] == wt[3]


@pytest.mark.parametrize("q", [[[0.3, -0.2]], [[0.3, -0.2], [0.3, -0.2], [0.3, -0.2]]])
def test_zero_length_path_is_a_clean_zero_duration_hold(q):
    result = _run(_problem(q, 1.0, 2.0))
    assert result.ok and result.limits_ok
    traj = result.trajectory
    assert traj.duration == 0.0 and np.all(np.isfinite(traj.poly))
    np.testing.assert_array_equal(traj.evaluate(0.0), q[0])


def test_zero_length_path_with_a_start_velocity_is_a_clear_error():
    v = np.array([[0.1, 0.0], [0.0, 0.0]])
    result = _run(_problem([[0.0, 0.0], [0.0, 0.0]], 1.0, 2.0, velocities=v))
    assert result.status == "FAILED" and result.reason == "INFEASIBLE"
    assert "zero-length" in result.message


def test_single_joint_and_one_joint_not_moving():
    q = np.array([[0.0, 1.0], [1.0, 1.0], [3.0, 1.0]])
    result = _run(_problem(q, 1.0, 2.0))
    assert result.ok and result.limits_ok and result.passes_through_waypoints
    assert np.all(result.trajectory.evaluate(np.linspace(0, result.trajectory.duration, 50))
                  [:, 1] == pytest.approx(1.0, abs=1e-12))


def test_not_applicable_to_axis_by_axis_or_simultaneous():
    for motion in (MotionType.AXIS_BY_AXIS, MotionType.SIMULTANEOUS):
        result = _run(_problem([[0.0], [1.0]], 1.0, 2.0, motion=motion))
        assert result.status == "NOT_APPLICABLE"


def test_too_few_grid_points_is_a_clear_error():
    with pytest.raises(SolverError, match="grid_points"):
        METHOD.solve(_random(0, n=6).with_options({"grid_points": 3}))


@pytest.mark.parametrize("vmax, amax", [(0.0, 2.0), (1.0, 0.0), (np.nan, 2.0), (np.inf, 2.0)])
def test_zero_or_non_finite_limits_are_invalid_argument(vmax, amax):
    result = _run(_problem([[0.0, 0.0], [1.0, 1.0]], vmax, amax))
    assert result.status == "FAILED" and result.reason == "INVALID_ARGUMENT"


def test_doubled_grid_duration_equals_direct_toppra_call_on_the_split_grid():
    problem = _random(2, n=4)
    result = _run(problem, certificate=0, grid_points=80, doubling_check=2)
    grid = np.asarray(_diag(result, "grid").values)
    fine = np.sort(np.concatenate([grid, 0.5 * (grid[:-1] + grid[1:])]))
    q = problem.positions
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    inst = ta.TOPPRA([tc.JointVelocityConstraint(problem.limits.max_velocity),
                      tc.JointAccelerationConstraint(problem.limits.max_acceleration)],
                     toppra.SplineInterpolator(ss, q, bc_type="clamped"), gridpoints=fine,
                     solver_wrapper="seidel", parametrizer="ParametrizeConstAccel")
    direct = inst.compute_trajectory(0.0, 0.0).duration
    assert _diag(result, "doubled_grid_duration").values[0] == pytest.approx(direct, rel=1e-9)
    assert direct < _diag(result, "untightened_duration").values[0]


@pytest.mark.parametrize("q1", [[2.0, -1.0, 0.5], [0.2, 0.1, -0.05]])
def test_straight_move_is_never_faster_than_eq13_and_converges_to_it(q1):
    """Two waypoints: the path is the straight segment, so the time-optimal motion along it is
    the trapezoid (triangle) of lecture eq. 13 in the path's speed and acceleration limits
    V = min_j V_j / |d_j|, A = min_j A_j / |d_j| (d the unit direction)."""
    vmax, amax = np.array([1.0, 0.8, 2.0]), np.array([2.0, 3.0, 1.0])
    problem = _problem([[0.0, 0.0, 0.0], q1], vmax, amax)
    length = float(np.linalg.norm(q1))
    d = np.abs(np.asarray(q1)) / length
    V, A = np.min(vmax / d), np.min(amax / d)
    eq13 = length / V + V / A if length >= V * V / A else 2.0 * np.sqrt(length / A)
    default = _run(problem, certificate=0).trajectory.duration
    fine = _run(problem, certificate=0, grid_points=2000).trajectory.duration
    assert eq13 <= fine <= default
    assert default <= 1.01 * eq13
    assert fine <= 1.001 * eq13


@pytest.mark.parametrize("seed", [0, 1])
def test_exact_interval_peaks_match_a_dense_sample_of_each_interval(seed):
    from solvers.optimal.path import build_path
    from solvers.optimal.toppra_method import interval_peaks

    problem = _random(seed, n=4)
    result = _run(problem, certificate=0)
    grid = np.asarray(_diag(result, "grid").values)
    sd = np.asarray(_diag(result, "path_velocity").values)
    path = build_path(problem.positions)
    vp, ap = interval_peaks(path, grid, sd)
    frac = np.linspace(0.0, 1.0, 401)
    for i in range(0, len(grid) - 1, 7):
        s = grid[i] + (grid[i + 1] - grid[i]) * frac
        u = (sd[i + 1] ** 2 - sd[i] ** 2) / (2 * (grid[i + 1] - grid[i]))
        x = sd[i] ** 2 + 2 * u * (s - grid[i])
        vel = np.abs(path(s, 1) * np.sqrt(x)[:, None]).max(axis=0)
        acc = np.abs(path(s, 1) * u + path(s, 2) * x[:, None]).max(axis=0)
        assert np.all(vp[i] >= vel - 1e-12) and np.all(vp[i] <= vel * (1 + 1e-6) + 1e-12)
        assert np.all(ap[i] >= acc - 1e-12) and np.all(ap[i] <= acc * (1 + 1e-6) + 1e-12)


def test_single_joint_cruise_stays_within_its_velocity_limit():
    """Found by the property test: on cruise intervals sd is constant, the acceleration's
    quadratic has a ~0 leading coefficient, and a naive root formula lost the velocity peak."""
    q = np.array([[0.19856613], [-1.79808027], [-1.79808027]])
    [result] = plan(_problem(q, 1.35544224, 0.95010623), ["toppra"])
    assert result.ok and all(c.velocity.ok and c.acceleration.ok for c in result.joint_checks)


def test_a_long_path_gets_a_bounded_grid_and_says_the_error_bound_is_not_met():
    # 40 waypoints swinging 300 rad back and forth: the error-bounding grid would need
    # ~100k points; the automatic grid stops at its cap and the result says so.
    from solvers.optimal.path import MAX_AUTO_GRID_POINTS

    q = np.array([[0.0], [300.0]] * 20)
    [res] = plan(_problem(q, vmax=10.0, amax=20.0), ["toppra"])
    assert res.status == "OK", res.message
    grid = next(d for d in res.diagnostics if d.name == "grid")
    assert MAX_AUTO_GRID_POINTS <= len(grid.values) <= MAX_AUTO_GRID_POINTS * 1.05
    notes = " ".join(d.text for d in res.diagnostics if d.name == "note")
    assert "grid cap" in notes


def test_a_huge_path_answers_cleanly_with_bounded_grids():
    # 5000 rad swings: whether toppra copes with the capped grid or not, the answer is an OK
    # trajectory or a clean INFEASIBLE naming the grids tried, each bounded (no memory blow-up).
    import re

    from solvers.optimal.path import MAX_AUTO_GRID_POINTS

    q = np.array([[0.0], [5000.0]] * 20)
    [res] = plan(_problem(q, vmax=10.0, amax=20.0), ["toppra"])
    if res.status == "OK":
        grid = next(d for d in res.diagnostics if d.name == "grid")
        assert len(grid.values) <= 4 * MAX_AUTO_GRID_POINTS * 1.05
    else:
        assert res.reason == "INFEASIBLE"
        tried = [int(n) for n in re.findall(r"(\d+) grid points, seidel", res.message)]
        assert tried and max(tried) <= 4 * MAX_AUTO_GRID_POINTS * 1.05


def test_doubled_grid_is_skipped_where_the_exact_check_shows_the_limits_hold():
    problem = _random(4, n=5)
    result = _run(problem)
    assert result.limits_ok  # the central exact check: every peak within its limit
    assert not any(d.name == "doubled_grid_duration" for d in result.diagnostics)
    forced = _run(problem, doubling_check=2)
    assert _diag(forced, "doubled_grid_duration").values[0] > 0
    assert forced.trajectory.duration == result.trajectory.duration


def test_toppra_options_are_listed_with_the_certificate_off_by_default():
    options = {o.name: o for o in METHODS["toppra"].options}
    assert options["certificate"].default == 0
    assert options["doubling_check"].default == 1


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("ends", [(0.0, 0.0), (0.4, 0.0), (0.0, 0.7), (0.3, 0.5), (0.0, 60.0)])
def test_own_driver_gives_the_direct_toppra_call_bit_for_bit(seed, ends):
    """solve_toppra against toppra's own compute_parameterization (same path, grid, limits,
    end path velocities): sd and the controllable sets identical, failures alike."""
    from solvers.optimal.path import build_path, make_grid
    from solvers.optimal.toppra_timing import solve_toppra

    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, (int(rng.integers(2, 12)), 6))
    vmax, amax = rng.uniform(1.0, 2.5, 6), rng.uniform(2.0, 6.0, 6)
    path = build_path(q)
    grid = make_grid(path, max_error=5e-3, max_step=0.2, min_points=100)
    tpath = toppra.SplineInterpolator(path.knots, path.points, bc_type=path.bc_type)
    vel, acc = tc.JointVelocityConstraint(vmax), tc.JointAccelerationConstraint(amax)
    inst = ta.TOPPRA([vel, acc], tpath, gridpoints=grid, solver_wrapper="seidel",
                     parametrizer="ParametrizeConstAccel")
    _, sd_ref, _, k_ref = inst.compute_parameterization(*ends, return_data=True)
    sd, k = solve_toppra(tpath, grid, vmax, amax, *ends)
    if sd_ref is None or not np.all(np.isfinite(sd_ref)):
        assert sd is None
    else:
        np.testing.assert_array_equal(sd, np.maximum(sd_ref, 0.0))
    np.testing.assert_array_equal(k, k_ref)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_grid_spacing_is_numpy_linspace_on_every_knot_interval(seed):
    """The grid's equal steps between knots, all intervals at once, are the very numbers
    np.linspace gives interval by interval."""
    from solvers.optimal.path import _spaced

    rng = np.random.default_rng(seed)
    knots = np.unique(np.sort(rng.uniform(-3.0, 40.0, int(rng.integers(2, 60)))
                              * 10.0 ** rng.uniform(-6, 3)))
    if len(knots) < 2:
        return
    counts = rng.integers(1, 40, len(knots) - 1)
    want = np.concatenate([np.linspace(knots[i], knots[i + 1], counts[i] + 1)[:-1]
                           for i in range(len(counts))])
    assert _spaced(knots, counts).tobytes() == want.tobytes()


def test_repeated_waypoints_are_merged_and_the_others_kept():
    from solvers.optimal.path import DUPLICATE_TOL, distinct_waypoints

    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.3 * DUPLICATE_TOL], [1.0, 0.0], [2.0, 1.0],
                  [2.0 + 2.0 * DUPLICATE_TOL, 1.0],
                  [2.0 + 2.0 * DUPLICATE_TOL, 1.0 + 0.5 * DUPLICATE_TOL]])
    keep, index = distinct_waypoints(q)
    np.testing.assert_array_equal(keep, [0, 1, 4, 5])
    np.testing.assert_array_equal(index, [0, 1, 1, 1, 2, 3, 3])
    moving = np.cumsum(np.full((9, 3), 0.1), axis=0)  # no step near the tolerance
    keep, index = distinct_waypoints(moving)
    np.testing.assert_array_equal(keep, np.arange(9))
    np.testing.assert_array_equal(index, np.arange(9))
