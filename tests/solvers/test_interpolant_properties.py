"""Property tests of the interpolants on random waypoints, times and limits (hypothesis).

Run through solvers.plan (the central dense limit check is the oracle): no NaN, passes
through the waypoints exactly where the method claims to, limits respected wherever the
method claims them (derived times: trapezoid, sinusoidal and the fitted cubics and blends;
linear: velocity only).
"""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solvers import checks
from solvers.plan import plan
from solvers.problem import Limits, MotionType, Problem

METHODS = ["linear", "cubic_heuristic", "cubic_spline", "trapezoid", "parabolic_blend",
           "sinusoidal"]
COORDINATED_ONLY = {"cubic_heuristic", "cubic_spline", "parabolic_blend"}


@st.composite
def problems(draw, with_times=False):
    dof = draw(st.integers(1, 4))
    n = draw(st.integers(1, 7))
    value = st.floats(-3.0, 3.0, allow_nan=False)
    rows = []
    for _ in range(n):
        if rows and draw(st.booleans()) and draw(st.booleans()):
            rows.append(list(rows[-1]))  # a repeated waypoint now and then
        else:
            rows.append([draw(value) for _ in range(dof)])
    q = np.array(rows, dtype=float)
    v = np.array([draw(st.floats(0.2, 5.0)) for _ in range(dof)])
    a = np.array([draw(st.floats(0.2, 10.0)) for _ in range(dof)])
    times = None
    if with_times:
        h = [draw(st.floats(0.05, 3.0)) for _ in range(n - 1)]
        times = np.concatenate([[0.0], np.cumsum(h)])
    motion = draw(st.sampled_from(list(MotionType)))
    return Problem(tuple(f"j{i}" for i in range(dof)), q, Limits(v, a, np.full(dof, np.inf)),
                   times=times, motion=motion)


def finite(traj):
    t = checks.dense_times(traj, 257)
    return all(np.all(np.isfinite(traj.evaluate(t, d))) for d in range(4))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_derived_times_no_nan_pass_through_and_limits_where_claimed(p):
    for res in plan(p, METHODS):
        if res.method in COORDINATED_ONLY and p.motion != MotionType.COORDINATED:
            assert res.status == "NOT_APPLICABLE"
            continue
        assert res.ok, (res.method, res.reason, res.message)
        assert finite(res.trajectory), res.method
        claims = res.solution.waypoint_times is not None
        assert res.passes_through_waypoints == claims, res.method
        if res.method != "parabolic_blend" or len(p.positions) <= 2:
            assert claims, res.method
        if claims:  # evaluated directly, not only through checks.passes_through
            np.testing.assert_allclose(res.trajectory.evaluate(res.solution.waypoint_times),
                                       p.positions, rtol=0, atol=1e-9)
        for c in res.joint_checks:
            assert c.velocity.ok, (res.method, c.velocity)
            if res.method != "linear":
                capped = any(d.name == "limits_not_met" for d in res.diagnostics)
                assert c.acceleration.ok or capped, (res.method, c.acceleration)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(with_times=True))
def test_given_times_no_nan_and_waypoints_hit_at_the_given_times(p):
    for res in plan(p, METHODS):
        if res.method in COORDINATED_ONLY and p.motion != MotionType.COORDINATED:
            continue
        assert res.ok, (res.method, res.reason, res.message)
        assert finite(res.trajectory), res.method
        if res.solution.waypoint_times is not None:
            assert res.passes_through_waypoints, res.method
            np.testing.assert_allclose(res.solution.waypoint_times, p.times)
            np.testing.assert_allclose(res.trajectory.evaluate(p.times), p.positions,
                                       rtol=0, atol=1e-9)
        assert res.trajectory.duration == np.float64(p.times[-1]) or len(p.positions) == 1 \
            or np.all(p.positions == p.positions[0])
        # the check never hides an excess: a violation shows up as a failed limit
        short = any(d.name == "limits_not_met" for d in res.diagnostics)
        if res.method in ("trapezoid", "sinusoidal") and not short:
            assert all(c.velocity.ok and c.acceleration.ok for c in res.joint_checks)


@settings(max_examples=25, deadline=None)
@given(problems())
def test_trapezoid_never_exceeds_its_limits_under_derived_times(p):
    [res] = plan(p, ["trapezoid"])
    assert res.limits_ok  # jerk unlimited here; velocity and acceleration within limits
    assert all(c.velocity.ok and c.acceleration.ok for c in res.joint_checks)


@st.composite
def problems_with_end_velocities(draw):
    p = draw(problems())
    n, dof = p.positions.shape
    vel = np.zeros((n, dof))
    if n >= 2:
        vel[0] = [draw(st.floats(-0.5, 0.5)) * p.limits.max_velocity[j] for j in range(dof)]
        vel[-1] = [draw(st.floats(-0.5, 0.5)) * p.limits.max_velocity[j] for j in range(dof)]
    return Problem(p.joint_names, p.positions, p.limits, velocities=vel)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems_with_end_velocities())
def test_given_end_velocities_are_honoured_at_both_ends(p):
    q = p.positions
    if len(q) < 2 or np.all(q == q[0]):
        return
    for res in plan(p, ["cubic_heuristic", "cubic_spline", "cubic_given_velocities",
                        "parabolic_blend"]):
        assert res.ok, (res.method, res.message)
        tr = res.trajectory
        assert finite(tr)
        if tr.duration <= 1e-9:
            continue
        np.testing.assert_allclose(tr.one_sided(tr.breaks[0], 1, "right"), p.velocities[0],
                                   atol=1e-9)
        np.testing.assert_allclose(tr.one_sided(tr.breaks[-1], 1, "left"), p.velocities[-1],
                                   atol=1e-9)
        np.testing.assert_allclose(tr.evaluate(np.array([0.0, tr.duration])), q[[0, -1]],
                                   atol=1e-9)
