"""Cubic interpolation with the heuristic pass-through velocities (lecture eq. 10 + sign rule).

On each segment the cubic of eq. 10 from the positions and velocities at both ends. The
pass-through velocity at an interior waypoint i is

    qdot^i = 0                                   if sign(q^i - q^{i-1}) != sign(q^{i+1} - q^i)
    qdot^i = (slope_{i-1,i} + slope_{i,i+1}) / 2  otherwise,

so a joint stops where its motion reverses or pauses (a zero slope counts as a change of
sign); the end velocities come from the problem (default 0; interior given velocities are
not used, see ``cubic_given_velocities``). Velocity is continuous (C1);
the acceleration jumps at the knots (no condition on it), so a finite jerk limit is reported
as unbounded there. All joints share the waypoint times (coordinated by construction): the
axis-by-axis and simultaneous motion types do not apply (NOT_APPLICABLE); use trapezoid,
sinusoidal or linear for them.
"""

from __future__ import annotations

import numpy as np

from solvers.interpolants._knots import FIT_OPTIONS, hermite_through
from solvers.method import Method
from solvers.problem import Problem, Solution


def heuristic_velocities(times: np.ndarray, positions: np.ndarray, start_velocity: np.ndarray,
                         end_velocity: np.ndarray) -> np.ndarray:
    """Pass-through velocities of the sign rule (its one implementation; ruckig's heuristic
    rule calls it). times (n,) increasing, positions (n, dof); returns (n, dof) in rad/s
    with the given end velocities."""
    q = np.asarray(positions, dtype=float)
    v = np.zeros_like(q)
    v[0], v[-1] = start_velocity, end_velocity
    if len(q) > 2:
        dq = np.diff(q, axis=0)
        slope = dq / np.maximum(np.diff(times), 1e-300)[:, None]  # same sign as dq
        same = np.sign(dq[:-1]) == np.sign(dq[1:])
        v[1:-1] = np.where(same, 0.5 * (slope[:-1] + slope[1:]), 0.0)
    return v


def solve(problem: Problem) -> Solution:
    v0, vn = problem.start_velocity, problem.end_velocity
    return hermite_through(problem, "cubic_heuristic",
                           lambda t, q, _: heuristic_velocities(t, q, v0, vn),
                           "velocity at each (distinct) waypoint, waypoint x joint")


METHOD = Method(
    name="cubic_heuristic",
    description="Cubic segments; pass-through velocity 0 where a joint reverses, else the "
                "mean of the adjacent slopes.",
    source="lecture eq. 10 and the sign rule of §4.2",
    solve=solve,
    options=FIT_OPTIONS,
)
