"""Linear interpolation between the waypoints (lecture eq. 8-9).

q(t) = q^i + (q^{i+1} - q^i) (t - t^i) / (t^{i+1} - t^i) on each segment. Position only is
continuous: the velocity jumps at every knot, so the acceleration there is unbounded, which
the limit check reports as such. Without given times, each segment lasts as long as the
slowest joint needs at its velocity limit (|dq| / V), so velocities are within limits.
"""

from __future__ import annotations

import numpy as np

from solvers.methods import Method
from solvers.problem import Problem, Solution
from solvers.trajectory import Trajectory, hold


def solve(problem: Problem) -> Solution:
    q = problem.positions
    if problem.times is not None:
        times = np.asarray(problem.times, dtype=float)
    else:
        h = np.max(np.abs(np.diff(q, axis=0)) / problem.limits.max_velocity, axis=1)
        times = np.concatenate([[0.0], np.cumsum(h)])
    if len(q) == 1 or times[-1] == 0.0:
        return Solution(hold(q[0]), waypoint_times=np.zeros(len(q)) if len(q) == 1 else None)
    h = np.diff(times)
    keep = h > 0  # zero-length segments (duplicate waypoints, no motion) are dropped
    slope = np.diff(q, axis=0)[keep] / h[keep][:, None]
    poly = np.stack([q[:-1][keep], slope], axis=1)
    breaks = np.concatenate([[0.0], times[1:][keep]])
    return Solution(Trajectory(breaks, poly), waypoint_times=times)


METHOD = Method(
    name="linear",
    description="Linear interpolation between waypoints; velocity jumps at the knots.",
    source="lecture eq. 8-9",
    solve=solve,
)
