"""Linear interpolation between the waypoints (lecture eq. 8-9), under the §2 motion types.

q(t) = q^i + (q^{i+1} - q^i) (t - t^i) / (t^{i+1} - t^i) on each segment (coordinated, the
lecture's form). Position only is continuous: the velocity jumps at every knot, so the
acceleration there is unbounded, which the limit check reports as such. Without given times,
each joint's solo time for a segment is |dq| / V (its velocity limit):

- coordinated: every joint spans the whole segment, which lasts as long as the slowest joint;
- simultaneous: every joint moves at its own velocity limit and stops when it arrives;
- axis by axis: one joint after the other, each at its velocity limit.

Given pass-through velocities are ignored (a linear interpolant has none); the central check
reports the start/end velocity mismatch.
"""

from __future__ import annotations

import numpy as np

from solvers.method import Method
from solvers.motion import Profile, rest_to_rest
from solvers.problem import Problem, Solution


def linear_time(distance: np.ndarray, max_velocity: np.ndarray,
                max_acceleration: np.ndarray, max_jerk: object = None) -> np.ndarray:
    """Time of the constant-speed move of eq. 8 at the velocity limit, |d|/V (a unused)."""
    d = np.abs(np.asarray(distance, dtype=float))
    return d / np.asarray(max_velocity, dtype=float) + 0.0 * np.asarray(max_acceleration)


def linear_pieces(d: np.ndarray, T: np.ndarray, v_max: float, a_max: float):
    """Constant speed d/T over the slot (eq. 8)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(T > 0, d / np.where(T > 0, T, 1.0), 0.0)
    poly = np.zeros((len(d), 1, 2))
    poly[:, 0, 1] = slope
    return T[:, None].copy(), poly, None


LINEAR = Profile("linear", linear_pieces, linear_time)


def solve(problem: Problem) -> Solution:
    traj, times, diags, _ = rest_to_rest(problem, LINEAR, refuse_velocities=False)
    return Solution(traj, diags, waypoint_times=times)


METHOD = Method(
    name="linear",
    description="Linear interpolation between waypoints; velocity jumps at the knots.",
    source="lecture eq. 8-9",
    solve=solve,
    local_support=0,  # a segment's chord depends on its ends alone
)
