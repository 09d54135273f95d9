"""Waypoint times from the limits, when the caller gives none (lecture §2 and §4).

Per segment, every joint's own minimum time for the move is taken from the three-segment
(trapezoidal) profile of eq. 13 under its velocity and acceleration limits (triangular when
the distance is too short to reach V); the segment lasts as long as the slowest joint
(coordinated motion), so every interpolant has a defined duration.
"""

from __future__ import annotations

import numpy as np

from solvers.problem import Problem


def trapezoid_time(distance: np.ndarray, max_velocity: np.ndarray,
                   max_acceleration: np.ndarray) -> np.ndarray:
    """Minimum rest-to-rest time of eq. 13 for |distance| under V and a (elementwise).

    T = |d|/V + V/a when a|d| >= V^2, else the triangular 2 sqrt(|d|/a); 0 for d = 0.
    """
    d = np.abs(np.asarray(distance, dtype=float))
    v = np.asarray(max_velocity, dtype=float)
    a = np.asarray(max_acceleration, dtype=float)
    full = d / v + v / a
    triangular = 2.0 * np.sqrt(d / a)
    return np.where(a * d >= v * v, full, triangular)


def segment_durations(positions: np.ndarray, max_velocity: np.ndarray,
                      max_acceleration: np.ndarray) -> np.ndarray:
    """Per segment, the slowest joint's eq.-13 time. Shape (n - 1,)."""
    dq = np.diff(np.asarray(positions, dtype=float), axis=0)
    if dq.shape[0] == 0:
        return np.zeros(0)
    return np.max(trapezoid_time(dq, max_velocity[None, :], max_acceleration[None, :]), axis=1)


def waypoint_times(problem: Problem) -> np.ndarray:
    """The caller's times, or times derived from the limits. Shape (n,), first 0."""
    if problem.times is not None:
        return np.asarray(problem.times, dtype=float)
    h = segment_durations(problem.positions, problem.limits.max_velocity,
                          problem.limits.max_acceleration)
    return np.concatenate([[0.0], np.cumsum(h)])
