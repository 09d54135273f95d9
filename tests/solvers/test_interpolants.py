"""The lecture's joint-space interpolants (§4) against independent oracles.

Oracles: scipy's clamped CubicSpline (eq. 11-12), the closed forms of eq. 13 (trapezoid),
eq. 15 (blend error), the cycloid of eq. 16 and its derivatives, the sign rule worked by
hand, and numerical continuity measured by solvers.checks.
"""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from solvers import checks
from solvers.interpolants import (
    cubic_given_velocities,
    cubic_heuristic,
    cubic_spline,
    linear,
    parabolic_blend,
    sinusoidal,
    trapezoid,
)
from solvers.interpolants.cubic_given_velocities import cubic_through
from solvers.plan import plan
from solvers.problem import Cancelled, Deadline, Limits, Problem


def problem(q, times=None, v=1.0, a=2.0, velocities=None, options=None, **kw):
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    dof = q.shape[1]
    lim = Limits(np.broadcast_to(np.asarray(v, float), (dof,)).copy(),
                 np.broadcast_to(np.asarray(a, float), (dof,)).copy(), np.full(dof, np.inf))
    return Problem(tuple(f"j{i}" for i in range(dof)), q, lim,
                   times=None if times is None else np.asarray(times, float),
                   velocities=None if velocities is None else np.asarray(velocities, float),
                   options=options or {}, **kw)


def eq13(t, q0, q1, V, a):
    """Lecture eq. 13 (with the triangular case), rest to rest, position at times t."""
    d = abs(q1 - q0)
    s = np.sign(q1 - q0)
    if a * d < V * V:  # triangular: the peak speed sqrt(a d) replaces V
        V = np.sqrt(a * d)
    tau = V / a if V > 0 else 0.0
    T = d / V + V / a if V > 0 else 0.0
    t = np.clip(t, 0.0, T)
    return np.where(
        t <= tau, q0 + s * a / 2 * t**2,
        np.where(t <= T - tau, q0 - s * V**2 / (2 * a) + s * V * t,
                 q1 + s * (-a * T**2 / 2 + a * T * t - a / 2 * t**2)))


# ------------------------------------------------------------------ linear (eq. 8-9)
def test_linear_equals_numpy_interp_with_the_segment_slopes_as_velocity():
    times = np.array([0.0, 0.7, 2.0, 2.5, 4.0])
    q = np.array([[0.0, 1.0], [1.0, 0.5], [0.2, 2.0], [1.4, 1.0], [0.0, 0.0]])
    tr = linear.solve(problem(q, times, v=50, a=500)).trajectory
    t = np.linspace(0.0, 4.0, 1601)
    for j in range(2):
        np.testing.assert_allclose(tr.evaluate(t)[:, j], np.interp(t, times, q[:, j]),
                                   rtol=0, atol=1e-12)
    mids = 0.5 * (times[:-1] + times[1:])
    np.testing.assert_allclose(tr.evaluate(mids, 1), np.diff(q, axis=0) / np.diff(times)[:, None],
                               rtol=0, atol=1e-12)


# ------------------------------------------------------------------ cubic spline (eq. 11-12)
def test_clamped_spline_equals_scipy_clamped_cubic_spline():
    rng = np.random.default_rng(1)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 2.0, 9))])
    q = rng.uniform(-2, 2, (10, 3))
    sol = cubic_spline.solve(problem(q, times, v=100.0, a=100.0))
    ref = CubicSpline(times, q, bc_type="clamped")
    t = np.linspace(0, times[-1], 2001)
    for d in range(4):
        np.testing.assert_allclose(sol.trajectory.evaluate(t, d), ref(t, d), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(sol.waypoint_times, times)


def test_clamped_spline_with_given_end_velocities_equals_scipy():
    rng = np.random.default_rng(2)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 1.5, 6))])
    q = rng.uniform(-1, 1, (7, 2))
    v0, vn = np.array([0.4, -0.7]), np.array([-0.2, 1.1])
    vel = np.zeros_like(q)
    vel[0], vel[-1] = v0, vn
    sol = cubic_spline.solve(problem(q, times, v=100.0, a=100.0, velocities=vel))
    t = np.linspace(0, times[-1], 1001)
    for j in range(2):
        ref = CubicSpline(times, q[:, j], bc_type=((1, v0[j]), (1, vn[j])))
        for d in range(3):
            np.testing.assert_allclose(sol.trajectory.evaluate(t, d)[:, j], ref(t, d),
                                       rtol=0, atol=1e-9)


def test_clamped_spline_on_derived_times_equals_scipy_on_the_reported_times():
    rng = np.random.default_rng(4)
    q = rng.uniform(-2, 2, (12, 6))
    sol = cubic_spline.solve(problem(q, v=1.5, a=3.0, options={"fit_derived_times": 1}))
    times = sol.waypoint_times
    assert np.all(np.diff(times) > 0)
    ref = CubicSpline(times, q, bc_type="clamped")
    t = np.linspace(0, times[-1], 3001)
    for d in range(3):
        np.testing.assert_allclose(sol.trajectory.evaluate(t, d), ref(t, d), rtol=0, atol=1e-9)


def test_spline_with_two_waypoints_is_the_hermite_cubic():
    sol = cubic_spline.solve(problem([0.0, 1.0], [0.0, 2.0], v=10, a=10))
    t = np.linspace(0, 2, 11)
    np.testing.assert_allclose(sol.trajectory.evaluate(t)[:, 0],
                               3 * (t / 2) ** 2 - 2 * (t / 2) ** 3, atol=1e-12)


# ------------------------------------------------------------------ heuristic velocities
def test_heuristic_velocities_follow_the_sign_rule_worked_by_hand():
    # slopes 1, 2, -0.5, 0, 2: same sign -> mean (1.5); reversal -> 0; a pause (0) -> 0
    times = [0.0, 1.0, 2.0, 4.0, 5.0, 6.0]
    q = [0.0, 1.0, 3.0, 2.0, 2.0, 4.0]
    sol = cubic_heuristic.solve(problem(q, times, v=10, a=10))
    v = sol.trajectory.evaluate(np.array(times[1:-1]), 1)[:, 0]
    np.testing.assert_allclose(v, [1.5, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sol.trajectory.evaluate(np.array(times)), np.array(q)[:, None],
                               atol=1e-12)


def test_heuristic_end_velocities_come_from_the_problem():
    vel = np.zeros((3, 1))
    vel[0], vel[-1] = 0.5, -0.25
    sol = cubic_heuristic.solve(problem([0.0, 1.0, 3.0], [0.0, 1.0, 2.0], v=10, a=10,
                                        velocities=vel))
    tr = sol.trajectory
    # one-sided at the ends (outside the span the velocity reads 0 by convention)
    assert tr.one_sided(0.0, 1, "right")[0] == pytest.approx(0.5)
    assert tr.one_sided(2.0, 1, "left")[0] == pytest.approx(-0.25)
    assert tr.evaluate(1.0, 1)[0] == pytest.approx(1.5)  # mean of slopes 1 and 2


# ------------------------------------------------------------------ given velocities
def test_cubic_through_given_velocities_hits_positions_and_velocities():
    times = np.array([0.0, 1.0, 2.5])
    q = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 2.0]])
    v = np.array([[0.0, 0.0], [0.3, -1.0], [0.0, 0.5]])
    tr = cubic_through(times, q, v)
    np.testing.assert_allclose(tr.evaluate(times), q, atol=1e-12)
    np.testing.assert_allclose(tr.evaluate(times[1:2], 1), v[1:2], atol=1e-12)
    # eq. 10 coefficients by hand on the first segment of joint 0 (T = 1)
    c = 3 * (1.0 - 0.0) - 2 * 0.0 - 0.3
    d = -2 * (1.0 - 0.0) + (0.0 + 0.3)
    t = np.linspace(0, 1, 7)
    np.testing.assert_allclose(tr.evaluate(t)[:, 0], c * t**2 + d * t**3, atol=1e-12)
    sol = cubic_given_velocities.solve(problem(q, times, v=10, a=10, velocities=v))
    assert checks.passes_through(sol.trajectory, sol.waypoint_times, q)


def test_cubic_given_velocities_is_not_applicable_without_velocities():
    [res] = plan(problem([0.0, 1.0, 2.0]), ["cubic_given_velocities"])
    assert res.status == "NOT_APPLICABLE"


# ------------------------------------------------------------------ trapezoid (eq. 13)
@pytest.mark.parametrize("q0,q1", [(0.0, 2.0), (1.0, -1.5)])
def test_trapezoid_matches_eq13_closed_form(q0, q1):
    V, a = 1.0, 2.0
    sol = trapezoid.solve(problem([q0, q1], v=V, a=a))
    tr = sol.trajectory
    d = abs(q1 - q0)
    assert tr.duration == pytest.approx(d / V + V / a, abs=1e-12)  # T of eq. 13
    t = np.linspace(0, tr.duration, 2001)
    np.testing.assert_allclose(tr.evaluate(t)[:, 0], eq13(t, q0, q1, V, a), atol=1e-12)
    vel = np.abs(tr.evaluate(t, 1)[:, 0])
    assert vel.max() == pytest.approx(V, abs=1e-12)
    acc = np.abs(tr.evaluate(t, 2)[:, 0])
    # tau = V/a: accelerating exactly on [0, tau)
    tau = V / a
    assert np.all(acc[t < tau - 1e-9] == pytest.approx(a))
    assert np.all(acc[(t > tau + 1e-9) & (t < tr.duration - tau - 1e-9)] == 0.0)
    assert sol.diagnostics  # figures reported
    tau_diag = next(dg for dg in sol.diagnostics if dg.name == "acceleration_time")
    assert tau_diag.array()[0, 0] == pytest.approx(tau)


def test_trapezoid_triangular_case_peaks_at_sqrt_a_d():
    V, a, d = 1.0, 2.0, 0.2  # a d = 0.4 < V^2
    tr = trapezoid.solve(problem([0.0, d], v=V, a=a)).trajectory
    assert tr.duration == pytest.approx(2 * np.sqrt(d / a), abs=1e-12)
    t = np.linspace(0, tr.duration, 2001)
    assert np.abs(tr.evaluate(t, 1)).max() == pytest.approx(np.sqrt(a * d), rel=1e-6)
    np.testing.assert_allclose(tr.evaluate(t)[:, 0], eq13(t, 0.0, d, V, a), atol=1e-12)


def test_trapezoid_zero_distance_is_zero_duration_without_nan():
    sol = trapezoid.solve(problem([0.5, 0.5], v=1.0, a=2.0))
    assert sol.trajectory.duration == 0.0
    assert np.all(np.isfinite(sol.trajectory.poly))
    # a repeated waypoint in a path: that segment takes no time
    sol = trapezoid.solve(problem([0.0, 1.0, 1.0, 0.0], v=1.0, a=2.0))
    wt = sol.waypoint_times
    assert wt[2] == wt[1]
    assert checks.passes_through(sol.trajectory, wt, np.array([[0.0], [1.0], [1.0], [0.0]]))
    assert np.all(np.isfinite(sol.trajectory.evaluate(np.linspace(0, wt[-1], 101), 2)))


def test_trapezoid_velocity_fraction_lowers_the_cruise_speed():
    tr = trapezoid.solve(problem([0.0, 4.0], v=2.0, a=2.0,
                                 options={"velocity_fraction": 0.5})).trajectory
    assert tr.duration == pytest.approx(4.0 / 1.0 + 1.0 / 2.0)
    t = np.linspace(0, tr.duration, 1001)
    assert np.abs(tr.evaluate(t, 1)).max() == pytest.approx(1.0)


def test_trapezoid_stops_at_every_via_point():
    q = [0.0, 1.0, 3.0]
    sol = trapezoid.solve(problem(q, v=1.0, a=2.0))
    tr = sol.trajectory
    assert np.allclose(tr.evaluate(sol.waypoint_times[1:2], 1), 0.0)
    # the second segment is its own eq.-13 profile, starting at the first arrival
    t1 = sol.waypoint_times[1]
    t = np.linspace(0, 2.5, 501)
    np.testing.assert_allclose(tr.evaluate(t + t1)[:, 0], eq13(t, 1.0, 3.0, 1.0, 2.0),
                               atol=1e-12)


def test_given_times_too_short_are_reported_not_hidden():
    p = problem([0.0, 2.0], [0.0, 1.0], v=1.0, a=2.0)
    sol = trapezoid.solve(p)
    assert sol.trajectory.duration == pytest.approx(1.0)
    assert any(d.name == "limits_not_met" for d in sol.diagnostics)
    [res] = plan(p, ["trapezoid"])
    assert res.ok and not res.limits_ok
    excess = max(c.velocity.worst_excess + c.acceleration.worst_excess
                 for c in res.joint_checks)
    assert excess > 0.1


# ------------------------------------------------------------------ parabolic blend (eq. 14-15)
def test_parabolic_blend_deviation_at_each_via_point_equals_eq15():
    times = np.array([0.0, 2.0, 3.5, 6.0, 7.0, 9.0])
    q = np.array([0.0, 1.0, -0.5, 0.8, 2.0, 1.0])
    tau = 0.2
    sol = parabolic_blend.solve(problem(q, times, v=10, a=100,
                                        options={"blend_time": tau}))
    assert sol.waypoint_times is None
    tr = sol.trajectory
    measured = tr.evaluate(times[1:-1])[:, 0] - q[1:-1]
    # the lines of the end segments go through the virtual points (tau, q0), (t_n - tau, qn)
    tl = times.copy()
    tl[0], tl[-1] = tau, times[-1] - tau
    for i in range(1, len(q) - 1):
        T1, T2 = tl[i] - tl[i - 1], tl[i + 1] - tl[i]
        e15 = (T1 * (q[i + 1] - q[i]) - T2 * (q[i] - q[i - 1])) / (4 * T1 * T2) * tau
        assert measured[i - 1] == pytest.approx(e15, abs=1e-12)
    reported = next(d for d in sol.diagnostics if d.name == "blend_errors").array()[:, 0]
    np.testing.assert_allclose(reported, measured, atol=1e-12)
    # the ends are reached exactly, at rest
    np.testing.assert_allclose(tr.evaluate(np.array([0.0, 9.0]))[:, 0], [0.0, 1.0], atol=1e-12)
    assert tr.duration == pytest.approx(9.0)


def test_parabolic_blend_acceleration_is_eq14_and_within_the_limit_by_default():
    times = np.array([0.0, 2.0, 4.0, 6.0, 8.0])
    q = np.array([[0.0, 0.0], [1.0, -1.0], [1.5, 1.0], [3.0, 1.0], [3.0, 0.0]])
    sol = parabolic_blend.solve(problem(q, times, v=5.0, a=[1.0, 3.0]))
    tr = sol.trajectory
    tau = next(d for d in sol.diagnostics if d.name == "blend_half_widths").array()
    acc = tr.evaluate(np.array([times[2]]), 2)[0]
    T1 = T2 = 2.0
    a14 = (T1 * (q[3] - q[2]) - T2 * (q[2] - q[1])) / (2 * tau[2] * T1 * T2)
    np.testing.assert_allclose(acc, a14, atol=1e-12)
    # the default tau is the smallest that keeps the most demanding joint at its limit
    assert np.max(np.abs(a14) / [1.0, 3.0]) == pytest.approx(1.0)
    [res] = plan(problem(q, times, v=5.0, a=[1.0, 3.0]), ["parabolic_blend"])
    assert res.limits_ok and res.continuity == "C1" and not res.passes_through_waypoints


def test_parabolic_blend_bounds_the_error_when_asked():
    times = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    q = np.array([0.0, 1.0, 0.0, 1.0, 0.0])
    free = parabolic_blend.solve(problem(q, times, v=5, a=4.0))
    e_free = np.abs(free.trajectory.evaluate(times[1:-1])[:, 0] - q[1:-1]).max()
    bound = e_free / 3
    sol = parabolic_blend.solve(problem(q, times, v=5, a=4.0,
                                        options={"max_blend_error": bound}))
    e = np.abs(sol.trajectory.evaluate(times[1:-1])[:, 0] - q[1:-1])
    assert e.max() <= bound * (1 + 1e-9)
    assert e.max() == pytest.approx(bound, rel=1e-9)  # tight: tau as long as allowed
    assert any(d.name == "limits_not_met" for d in sol.diagnostics)  # costs acceleration


def test_parabolic_blend_between_two_points_is_the_eq13_trapezoid():
    # rest to rest over eq. 13's time, the end blends are the acceleration phases
    V, a = 1.0, 2.0
    sol = parabolic_blend.solve(problem([0.0, 2.0], v=V, a=a))
    tr = sol.trajectory
    assert tr.duration == pytest.approx(2.0 / V + V / a)
    t = np.linspace(0, tr.duration, 1001)
    np.testing.assert_allclose(tr.evaluate(t)[:, 0], eq13(t, 0.0, 2.0, V, a), atol=1e-9)
    np.testing.assert_array_equal(sol.waypoint_times, [0.0, tr.duration])


# ------------------------------------------------------------------ sinusoidal (eq. 16)
def test_sinusoidal_equals_the_cycloid_formula_and_its_derivatives():
    times = np.array([0.0, 2.0, 5.0])
    q = np.array([[0.0, 1.0], [1.0, -1.0], [-0.5, 2.0]])
    tr = sinusoidal.solve(problem(q, times, v=10, a=10)).trajectory
    assert tr.harmonic is not None  # exact, not sampled
    for i in range(2):
        T = times[i + 1] - times[i]
        t = np.linspace(0, T, 301)
        dq = q[i + 1] - q[i]
        w = 2 * np.pi / T
        ref = [q[i] + dq * (t / T - np.sin(w * t) / (2 * np.pi))[:, None],
               dq / T * (1 - np.cos(w * t))[:, None],
               dq / T * w * np.sin(w * t)[:, None],
               dq / T * w * w * np.cos(w * t)[:, None]]
        tt = t + times[i]
        tt[-1] -= 1e-12  # stay on this segment at its end
        for d in range(4):
            np.testing.assert_allclose(tr.evaluate(tt, d), ref[d], atol=1e-9)


def test_sinusoidal_solo_time_meets_both_limits():
    V, a, d = 1.0, 1.0, 0.5  # acceleration-bound: T = sqrt(2 pi d / a)
    tr = sinusoidal.solve(problem([0.0, d], v=V, a=a)).trajectory
    assert tr.duration == pytest.approx(np.sqrt(2 * np.pi * d / a))
    t = np.linspace(0, tr.duration, 4001)
    assert np.abs(tr.evaluate(t, 2)).max() == pytest.approx(a, rel=1e-6)
    tr = sinusoidal.solve(problem([0.0, 10.0], v=V, a=a)).trajectory  # velocity-bound
    assert tr.duration == pytest.approx(20.0)


def test_sinusoidal_respects_a_finite_jerk_limit():
    d, J = 1.0, 2.0  # jerk-bound: T = cbrt(4 pi^2 d / J)
    p = problem([0.0, d], v=10.0, a=10.0)
    p = Problem(p.joint_names, p.positions, Limits(p.limits.max_velocity,
                                                   p.limits.max_acceleration, np.array([J])))
    [res] = plan(p, ["sinusoidal"])
    assert res.trajectory.duration == pytest.approx(np.cbrt(4 * np.pi**2 * d / J))
    assert res.limits_ok
    assert res.joint_checks[0].jerk.peak == pytest.approx(J, rel=1e-6)


# ------------------------------------------------------------------ continuity, measured
def test_continuity_classes_measured_numerically():
    times = np.array([0.0, 1.0, 2.5, 3.0, 4.5])
    q = np.array([[0.0, 1.0], [1.0, 0.5], [0.2, 2.0], [1.4, 1.0], [0.0, 0.0]])
    p = problem(q, times, v=50, a=500)
    lin = linear.solve(p).trajectory
    assert checks.continuity(lin) == "C0"
    assert np.all(checks.jumps(lin, 1).max(axis=1) > 0.1)  # velocity jumps at every knot
    lc = checks.check_limits(lin, p.limits)
    assert all(c.acceleration.unbounded for c in lc)  # reported, not hidden
    heur = cubic_heuristic.solve(p).trajectory
    assert checks.continuity(heur) == "C1"
    assert checks.jumps(heur, 2).max() > 0.1  # acceleration steps at the knots
    spl = cubic_spline.solve(p).trajectory
    assert checks.continuity(spl) == "C2"
    assert checks.jumps(spl, 2).max() < 1e-9
    assert checks.continuity(trapezoid.solve(p).trajectory) == "C1"
    assert checks.continuity(sinusoidal.solve(p).trajectory) == "C2"
    assert checks.continuity(parabolic_blend.solve(p).trajectory) == "C1"


# ------------------------------------------------------------------ times, edge cases
def test_derived_times_are_stretched_to_the_limits_and_reported():
    q = np.array([[0.0, 0.0], [2.0, 1.0], [4.0, -1.0], [4.5, 0.0]])
    p = problem(q, v=1.0, a=1.0)
    for mod in (cubic_spline, cubic_heuristic, parabolic_blend):
        [res] = plan(p, [mod.METHOD.name])
        assert res.limits_ok, mod.METHOD.name
        peaks = [max(c.velocity.peak / c.velocity.limit,
                     c.acceleration.peak / c.acceleration.limit) for c in res.joint_checks]
        assert max(peaks) > 0.999  # stretched no more than needed
    sol = cubic_spline.solve(p)
    assert any(d.name == "time_scale" for d in sol.diagnostics)
    off = cubic_spline.solve(problem(q, v=1.0, a=1.0, options={"fit_derived_times": 0}))
    assert off.trajectory.duration < sol.trajectory.duration


def test_given_times_are_kept_unless_fitting_is_asked():
    q = np.array([0.0, 3.0, 0.0])
    times = np.array([0.0, 1.0, 2.0])
    [res] = plan(problem(q, times, v=1.0, a=1.0), ["cubic_spline"])
    assert res.trajectory.duration == 2.0 and not res.limits_ok
    [res] = plan(problem(q, times, v=1.0, a=1.0), ["cubic_spline"],
                 {"cubic_spline": {"fit_given_times": 1}})
    assert res.trajectory.duration > 2.0 and res.limits_ok
    assert any(d.name == "time_scale" for d in res.diagnostics)


def test_fitting_lengthens_only_the_demanding_segment():
    # the last move is tiny but must end at 0.5 rad/s: only that segment needs more time
    q = np.array([0.0, 2.0, 4.0, 4.0 + 1e-6])
    vel = np.zeros((4, 1))
    vel[-1] = 0.5
    p = problem(q, v=1.0, a=1.0, velocities=vel)
    for name in ("cubic_heuristic", "cubic_spline", "parabolic_blend"):
        [res] = plan(p, [name])
        assert res.limits_ok, name
        assert res.trajectory.duration < 20.0, name  # eq. 13 alone gives 6 s
        stretch = next(d for d in res.diagnostics if d.name == "segment_stretch").array()
        assert stretch[-1] > 100 * stretch[0], name


def test_fitting_stops_when_a_given_velocity_exceeds_the_limit():
    q = np.array([0.0, 1.0, 2.0])
    vel = np.array([[0.0], [3.0], [0.0]])  # 3 rad/s through the middle, limit 1 rad/s
    [res] = plan(problem(q, v=1.0, a=2.0, velocities=vel), ["cubic_given_velocities"])
    assert res.ok and res.trajectory.duration < 100.0  # not stretched without bound
    assert any(d.name == "time_fit_incomplete" for d in res.diagnostics)
    assert res.joint_checks[0].velocity.peak >= 3.0 and not res.joint_checks[0].velocity.ok


def test_invalid_blend_options_are_refused():
    [res] = plan(problem([0.0, 1.0, 0.0]), ["parabolic_blend"],
                 {"parabolic_blend": {"blend_time": -1.0}})
    assert res.status == "FAILED" and res.reason == "INVALID_OPTION"


@pytest.mark.parametrize("name", ["linear", "cubic_heuristic", "cubic_spline", "trapezoid",
                                  "parabolic_blend", "sinusoidal"])
def test_single_waypoint_and_all_equal_waypoints_hold_cleanly(name):
    for q in ([[0.3, -0.2]], [[0.3, -0.2]] * 4):
        [res] = plan(problem(q), [name])
        assert res.ok, res.message
        assert res.trajectory.duration == 0.0
        assert np.all(np.isfinite(res.trajectory.evaluate(np.linspace(0, 1, 5))))


def test_zero_length_segment_between_different_points_is_refused():
    [res] = plan(problem([0.0, 1.0], [0.0, 0.0]), ["cubic_spline"])
    assert res.status == "FAILED" and res.reason == "INVALID_TIMES"


@pytest.mark.parametrize("name", ["linear", "cubic_heuristic", "cubic_spline", "trapezoid",
                                  "parabolic_blend", "sinusoidal"])
def test_an_expired_deadline_stops_a_long_solve(name):
    rng = np.random.default_rng(3)
    p = problem(rng.uniform(-1, 1, (512, 6)), deadline=Deadline.after(-1.0))
    with pytest.raises(Cancelled):
        plan(p, [name])


def test_plan_runs_every_interpolant_with_the_expected_classes():
    q = np.array([[0.0, 0.5], [1.0, -0.5], [0.5, 1.0], [1.5, 0.0]])
    results = {r.method: r for r in plan(problem(q, v=1.0, a=2.0),
                                         ["linear", "cubic_heuristic", "cubic_spline",
                                          "cubic_given_velocities", "trapezoid",
                                          "parabolic_blend", "sinusoidal"])}
    expected = {"linear": "C0", "cubic_heuristic": "C1", "cubic_spline": "C2",
                "trapezoid": "C1", "parabolic_blend": "C1", "sinusoidal": "C2"}
    for name, cls in expected.items():
        r = results[name]
        assert r.ok and r.continuity == cls, (name, r.continuity, r.message)
        assert r.passes_through_waypoints == (name != "parabolic_blend"), name
    assert results["cubic_given_velocities"].status == "NOT_APPLICABLE"
    for name in ("cubic_heuristic", "cubic_spline", "trapezoid", "parabolic_blend",
                 "sinusoidal"):
        assert results[name].limits_ok, name
    lin = results["linear"]
    assert all(c.velocity.ok and c.acceleration.unbounded for c in lin.joint_checks)


# ------------------------------------------------------------------ honesty: which limit, how much
def test_squeezed_linear_and_trapezoid_report_the_closed_form_excess():
    """Given 1 s for 2 rad at V = 1 rad/s, a = 2 rad/s^2. Linear (eq. 8): speed 2 rad/s, so the
    velocity limit is exceeded by exactly 1 rad/s and the acceleration is unbounded at the
    ends. Trapezoid squeezed to T = 1 s: triangular with a = 4 d / T^2 = 8 rad/s^2 and peak
    speed a T / 2 = 4 rad/s (eq. 13 solved for a): excesses 3 rad/s and 6 rad/s^2."""
    p = problem([0.0, 2.0], [0.0, 1.0], v=1.0, a=2.0)
    [lin] = plan(p, ["linear"])
    [vc] = [c.velocity for c in lin.joint_checks]
    assert vc.peak == pytest.approx(2.0, abs=1e-12) and vc.worst_excess == pytest.approx(1.0)
    assert lin.joint_checks[0].acceleration.unbounded and not lin.limits_ok
    [trap] = plan(p, ["trapezoid"])
    c = trap.joint_checks[0]
    assert c.velocity.worst_excess == pytest.approx(3.0, rel=1e-6)
    assert c.acceleration.worst_excess == pytest.approx(6.0, rel=1e-9)
    assert c.velocity.time_of_peak == pytest.approx(0.5, abs=1e-3)  # the triangle's apex


@pytest.mark.parametrize("name", ["linear", "cubic_heuristic", "cubic_spline",
                                  "cubic_given_velocities", "trapezoid", "parabolic_blend",
                                  "sinusoidal"])
@pytest.mark.parametrize("times", [[0.0, 2.0, 1.0], [0.0, np.nan, 2.0], [0.0, 1.0, np.inf]])
def test_given_times_that_decrease_or_are_not_finite_are_refused(name, times):
    vel = np.zeros((3, 1))
    [res] = plan(problem([0.0, 1.0, 2.0], times, velocities=vel), [name])
    assert res.status == "FAILED" and res.reason == "INVALID_TIMES", (res.status, res.message)


@pytest.mark.parametrize("mod", [cubic_heuristic, cubic_spline, parabolic_blend],
                         ids=lambda m: m.METHOD.name)
def test_derived_times_are_the_slowest_joints_eq13_time_per_segment(mod):
    """Without fitting, segment i lasts max_j T_ij with T of eq. 13 (triangular when
    a |dq| < V^2), written out here."""
    q = np.array([[0.0, 0.0], [2.0, 0.1], [1.5, -1.0], [1.5, -1.0], [4.0, 0.0]])
    V, A = np.array([1.0, 0.5]), np.array([2.0, 1.0])

    def eq13_time(d, v, a):
        d = abs(d)
        return d / v + v / a if a * d >= v * v else 2 * np.sqrt(d / a)

    h = [max(eq13_time(q[i + 1, j] - q[i, j], V[j], A[j]) for j in range(2))
         for i in range(len(q) - 1)]
    sol = mod.solve(problem(q, v=V, a=A, options={"fit_derived_times": 0}))
    times = next(d for d in sol.diagnostics if d.name == "waypoint_times").array()
    np.testing.assert_allclose(times, np.concatenate([[0.0], np.cumsum(h)]), rtol=1e-12)
    assert sol.trajectory.duration == pytest.approx(sum(h), rel=1e-12)
