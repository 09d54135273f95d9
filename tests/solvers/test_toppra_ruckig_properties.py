"""Property tests on random problems (hypothesis): TOPPRA and Ruckig never crash or return NaN,
pass through the waypoints, and stay within their limits on the central dense check (velocity
and acceleration for TOPPRA, which has no jerk limit; jerk included for Ruckig)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solvers.plan import plan
from solvers.problem import Limits, MotionType, Problem

SETTINGS = settings(max_examples=20, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def problems(draw):
    dof = draw(st.integers(1, 4))
    n = draw(st.integers(1, 5))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    q = rng.uniform(-2.0, 2.0, (n, dof))
    if n > 2 and draw(st.booleans()):
        q[1] = q[2]  # a duplicate waypoint
    if draw(st.booleans()):
        q[:, 0] = q[0, 0]  # a joint that does not move
    lim = Limits(rng.uniform(0.2, 3.0, dof), rng.uniform(0.5, 8.0, dof),
                 rng.uniform(2.0, 80.0, dof))
    motion = draw(st.sampled_from(list(MotionType)))
    return Problem(tuple(f"j{i}" for i in range(dof)), q, lim, motion=motion)


def _finite(result):
    traj = result.trajectory
    assert np.all(np.isfinite(traj.poly)) and np.all(np.isfinite(traj.breaks))


@SETTINGS
@given(problems())
def test_toppra_on_random_problems_is_clean_and_within_velocity_and_acceleration(problem):
    problem.motion = MotionType.COORDINATED
    [result] = plan(problem, ["toppra"], {"toppra": {"certificate": 0}})
    assert result.ok, result.message
    _finite(result)
    assert result.passes_through_waypoints
    for c in result.joint_checks:
        assert c.velocity.ok and c.acceleration.ok, (c.velocity, c.acceleration)


@SETTINGS
@given(problems())
def test_ruckig_on_random_problems_is_clean_and_within_all_limits(problem):
    [result] = plan(problem, ["ruckig"])
    assert result.ok, result.message
    _finite(result)
    assert result.passes_through_waypoints
    assert result.limits_ok, [(c.velocity, c.acceleration, c.jerk) for c in result.joint_checks]
