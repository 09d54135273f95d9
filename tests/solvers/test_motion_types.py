"""The motion types of lecture §2 (axis by axis, simultaneous, coordinated).

Oracles: the closed-form solo times and profiles of eq. 13 (trapezoid) and eq. 16 (cycloid),
written out here; the limits checked densely by solvers.checks.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers import checks
from solvers.interpolants import cubic_spline, linear, sinusoidal, trapezoid
from solvers.plan import plan
from solvers.problem import Limits, MotionType, Problem

V = np.array([1.0, 2.0, 0.5])
A = np.array([2.0, 1.0, 3.0])
Q = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, -2.0]])  # full, triangular, full trapezoids


def make(q=Q, motion=MotionType.COORDINATED, times=None):
    lim = Limits(V.copy(), A.copy(), np.full(3, np.inf))
    return Problem(("a", "b", "c"), np.asarray(q, float), lim, motion=motion,
                   times=None if times is None else np.asarray(times, float))


def trap_time(d, v, a):
    d = abs(d)
    return d / v + v / a if a * d >= v * v else 2 * np.sqrt(d / a)


def trap_profile(t, q0, q1, v, a):
    """Eq. 13 position (triangular case included), held at q1 after T."""
    d, s = abs(q1 - q0), np.sign(q1 - q0)
    if a * d < v * v:
        v = np.sqrt(a * d)
    tau, T = v / a, d / v + v / a
    t = np.clip(t, 0, T)
    return np.where(t <= tau, q0 + s * a / 2 * t**2,
                    np.where(t <= T - tau, q0 - s * v * v / (2 * a) + s * v * t,
                             q1 + s * (-a * T * T / 2 + a * T * t - a / 2 * t * t)))


def cyc_time(d, v, a):
    return max(2 * abs(d) / v, np.sqrt(2 * np.pi * abs(d) / a))


def cyc_profile(t, q0, q1, T):
    t = np.clip(t, 0, T)
    return q0 + (q1 - q0) * (t / T - np.sin(2 * np.pi * t / T) / (2 * np.pi))


def assert_stops_at(traj, joint, T):
    """The joint still moves just before T (T - 1e-4 T) and is still from T on."""
    after = np.linspace(T * (1 + 1e-9), max(traj.duration, T) + 1.0, 2001)
    assert np.all(np.abs(traj.evaluate(after, 1)[:, joint]) < 1e-12)
    assert abs(traj.evaluate(T * (1 - 1e-4), 1)[joint]) > 1e-12


SOLO = {"trapezoid": trap_time, "sinusoidal": cyc_time}


@pytest.mark.parametrize("name", ["trapezoid", "sinusoidal"])
def test_coordinated_joints_end_together_at_the_slowest_solo_time_within_limits(name):
    solo = [SOLO[name](Q[1, j] - Q[0, j], V[j], A[j]) for j in range(3)]
    p = make()
    [res] = plan(p, [name])
    traj = res.trajectory
    assert traj.duration == pytest.approx(max(solo), rel=1e-12)
    for j in range(3):
        assert_stops_at(traj, j, max(solo))
    assert res.limits_ok
    # the slowest joint still uses its own profile; the others are slowed down
    slowest = int(np.argmax(solo))
    peaks = [c.velocity.peak for c in res.joint_checks]
    assert peaks[slowest] == pytest.approx(V[slowest], rel=1e-6)
    for j in range(3):
        if j != slowest:
            assert peaks[j] < V[j] * 0.999


@pytest.mark.parametrize("name", ["trapezoid", "sinusoidal"])
def test_simultaneous_each_joint_follows_its_solo_profile(name):
    p = make(motion=MotionType.SIMULTANEOUS)
    [res] = plan(p, [name])
    traj = res.trajectory
    solo = [SOLO[name](Q[1, j] - Q[0, j], V[j], A[j]) for j in range(3)]
    assert traj.duration == pytest.approx(max(solo))
    t = np.linspace(0, traj.duration, 3001)
    q = traj.evaluate(t)
    for j in range(3):
        ref = (trap_profile(t, Q[0, j], Q[1, j], V[j], A[j]) if name == "trapezoid"
               else cyc_profile(t, Q[0, j], Q[1, j], solo[j]))
        np.testing.assert_allclose(q[:, j], ref, atol=1e-12)
        assert_stops_at(traj, j, solo[j])
    assert res.limits_ok


@pytest.mark.parametrize("name", ["trapezoid", "sinusoidal"])
def test_axis_by_axis_one_joint_at_a_time_and_durations_add_up(name):
    p = make(motion=MotionType.AXIS_BY_AXIS)
    [res] = plan(p, [name])
    traj = res.trajectory
    solo = [SOLO[name](Q[1, j] - Q[0, j], V[j], A[j]) for j in range(3)]
    assert traj.duration == pytest.approx(sum(solo), rel=1e-12)
    t = np.linspace(0, traj.duration, 6001)
    moving = np.abs(traj.evaluate(t, 1)) > 1e-9
    assert moving.sum(axis=1).max() == 1  # never two joints at once
    start = np.concatenate([[0.0], np.cumsum(solo)])
    q = traj.evaluate(t)
    for j in range(3):  # joint j runs its solo profile in its own slot
        tl = t - start[j]
        ref = (trap_profile(tl, Q[0, j], Q[1, j], V[j], A[j]) if name == "trapezoid"
               else cyc_profile(tl, Q[0, j], Q[1, j], solo[j]))
        np.testing.assert_allclose(q[:, j], ref, atol=1e-12)
    assert res.limits_ok


@pytest.mark.parametrize("motion", list(MotionType))
def test_motion_types_apply_per_segment_through_every_waypoint(motion):
    q = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, -2.0], [-0.5, 1.0, -1.0]])
    [res] = plan(make(q, motion), ["trapezoid"])
    assert res.passes_through_waypoints and res.limits_ok
    seg = [[trap_time(q[i + 1, j] - q[i, j], V[j], A[j]) for j in range(3)] for i in range(2)]
    total = sum(map(sum, seg)) if motion == MotionType.AXIS_BY_AXIS else sum(map(max, seg))
    assert res.trajectory.duration == pytest.approx(total)
    # at rest at the via point
    np.testing.assert_allclose(res.trajectory.evaluate(res.solution.waypoint_times[1:2], 1),
                               0.0, atol=1e-12)


def test_given_times_coordinated_stretches_every_joint_to_the_given_time():
    T = 6.0
    [res] = plan(make(times=[0.0, T]), ["trapezoid"])
    assert res.trajectory.duration == T and res.limits_ok
    for j in range(3):
        assert_stops_at(res.trajectory, j, T)
        # stretched eq. 13 keeps a, lowers V: T = d/V' + V'/a
        vp = res.joint_checks[j].velocity.peak
        d = abs(Q[1, j] - Q[0, j])
        assert d / vp + vp / A[j] == pytest.approx(T, rel=1e-6)


def test_given_times_simultaneous_keeps_solo_profiles_and_waits():
    [res] = plan(make(motion=MotionType.SIMULTANEOUS, times=[0.0, 6.0]), ["trapezoid"])
    t = np.linspace(0, 6.0, 1201)
    q = res.trajectory.evaluate(t)
    for j in range(3):
        np.testing.assert_allclose(q[:, j], trap_profile(t, Q[0, j], Q[1, j], V[j], A[j]),
                                   atol=1e-12)


def test_linear_simultaneous_moves_every_joint_at_its_velocity_limit():
    [res] = plan(make(motion=MotionType.SIMULTANEOUS), ["linear"])
    for j, c in enumerate(res.joint_checks):
        assert c.velocity.peak == pytest.approx(V[j])
        assert_stops_at(res.trajectory, j, abs(Q[1, j] - Q[0, j]) / V[j])
    assert linear.METHOD.name == "linear"


def test_through_methods_refuse_the_non_coordinated_motion_types():
    for motion in (MotionType.SIMULTANEOUS, MotionType.AXIS_BY_AXIS):
        [res] = plan(make(motion=motion), [cubic_spline.METHOD.name])
        assert res.status == "NOT_APPLICABLE" and motion.value in res.message




# ------------------------------------------------------------------ properties (hypothesis)
@st.composite
def paths(draw):
    dof = draw(st.integers(2, 4))
    n = draw(st.integers(2, 5))
    q = np.array([[draw(st.floats(-2, 2)) for _ in range(dof)] for _ in range(n)])
    v = np.array([draw(st.floats(0.3, 3.0)) for _ in range(dof)])
    a = np.array([draw(st.floats(0.3, 6.0)) for _ in range(dof)])
    return q, v, a, draw(st.sampled_from(["trapezoid", "sinusoidal", "linear"]))


def lin_profile(t, q0, q1, T):
    """Eq. 8 at constant speed over [0, T], held at q1 after."""
    return q0 + (q1 - q0) * (np.clip(t / T, 0.0, 1.0) if T > 0 else np.ones_like(t))


def solo_time(name, d, v, a):
    if name == "linear":
        return abs(d) / v
    return SOLO[name](d, v, a)


def solo_profile(name, t, q0, q1, v, a):
    T = solo_time(name, q1 - q0, v, a)
    if name == "trapezoid":
        return trap_profile(t, q0, q1, v, a) if q1 != q0 else np.full_like(t, q0)
    if name == "sinusoidal":
        return cyc_profile(t, q0, q1, T) if T > 0 else np.full_like(t, q0)
    return lin_profile(t, q0, q1, T)


@settings(max_examples=25, deadline=None)
@given(paths())
def test_closed_form_solo_times_explain_every_motion_type(case):
    """Durations from the closed-form solo times (eq. 8, 13, 16 written out here):
    coordinated and simultaneous take the slowest joint per segment, axis by axis the sum;
    simultaneous runs every joint's closed-form solo profile from the segment's start."""
    q, v, a, name = case
    dof = q.shape[1]
    mod = {"trapezoid": trapezoid, "sinusoidal": sinusoidal, "linear": linear}[name]
    lim = Limits(v, a, np.full(dof, np.inf))
    solo = np.array([[solo_time(name, q[i + 1, j] - q[i, j], v[j], a[j]) for j in range(dof)]
                     for i in range(len(q) - 1)])  # (segments, dof)
    for motion, total in ((MotionType.COORDINATED, solo.max(axis=1).sum()),
                          (MotionType.SIMULTANEOUS, solo.max(axis=1).sum()),
                          (MotionType.AXIS_BY_AXIS, solo.sum())):
        p = Problem(tuple(f"j{j}" for j in range(dof)), q, lim, motion=motion)
        sol = mod.solve(p)
        assert sol.trajectory.duration == pytest.approx(total, rel=1e-9, abs=1e-12)
        assert checks.passes_through(sol.trajectory, sol.waypoint_times, q)
        if motion == MotionType.SIMULTANEOUS:
            for i in range(len(q) - 1):
                t = np.linspace(0, solo[i].max(), 101)
                for j in range(dof):
                    np.testing.assert_allclose(
                        sol.trajectory.evaluate(t + sol.waypoint_times[i])[:, j],
                        solo_profile(name, t, q[i, j], q[i + 1, j], v[j], a[j]), atol=1e-9)
        checked = checks.check_limits(sol.trajectory, lim)
        assert all(c.velocity.ok for c in checked)
        if name != "linear":
            assert all(c.acceleration.ok for c in checked)
