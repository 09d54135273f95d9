"""Sinusoidal (cycloidal) point-to-point moves through every waypoint (lecture eq. 16).

Eq. 16, q(t) = a + b t + c sin(w t), with the rest-to-rest boundary conditions (zero velocity
and zero acceleration at both ends) is the cycloid

    q(t) = q^0 + dq (t/T - sin(2 pi t / T) / (2 pi)),  w = 2 pi / T,

stored exactly with the Trajectory harmonic term (not sampled). Peak speed 2|dq|/T at T/2,
peak acceleration 2 pi |dq| / T^2 at T/4, peak jerk 4 pi^2 |dq| / T^3 at the ends; the
solo time is the smallest T meeting the velocity, acceleration and (when finite) jerk limits
(fractions of the velocity and acceleration limits via the options). Acceleration is
continuous everywhere (C2), also across the via points where the robot is at rest. The
motion type is honoured per segment as for the trapezoid (:mod:`solvers.motion`);
stretching a cycloid lowers all its peaks.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from solvers.method import Method
from solvers.motion import Profile, fraction_options, rest_to_rest, scaled_limits
from solvers.problem import Problem, Solution


def cycloid_time(distance: np.ndarray, max_velocity: np.ndarray,
                 max_acceleration: np.ndarray, max_jerk: np.ndarray | float = np.inf
                 ) -> np.ndarray:
    """Minimum time of the cycloid of eq. 16 (peak speed 2|d|/T, peak acceleration
    2 pi |d|/T^2, peak jerk 4 pi^2 |d|/T^3).

    T = max(2|d|/V, sqrt(2 pi |d| / a), cbrt(4 pi^2 |d| / J)); 0 for d = 0.
    """
    d = np.abs(np.asarray(distance, dtype=float))
    v = np.asarray(max_velocity, dtype=float)
    a = np.asarray(max_acceleration, dtype=float)
    j = np.asarray(max_jerk, dtype=float)
    return np.maximum(np.maximum(2.0 * d / v, np.sqrt(2.0 * np.pi * d / a)),
                      np.cbrt(4.0 * np.pi**2 * d / j))


def cycloid_pieces(d: np.ndarray, T: np.ndarray, v_max: float, a_max: float):
    """q0 + d (t/T - sin(2 pi t/T) / (2 pi)) over the slot (eq. 16, rest to rest)."""
    pos = T > 0
    Ts = np.where(pos, T, 1.0)
    m = len(d)
    poly = np.zeros((m, 1, 2))
    poly[:, 0, 1] = np.where(pos, d / Ts, 0.0)
    harm = np.zeros((m, 1, 3))
    harm[:, 0, 0] = np.where(pos, -d / (2.0 * np.pi), 0.0)
    harm[:, 0, 2] = np.where(pos, 2.0 * np.pi / Ts, 0.0)
    return T[:, None].copy(), poly, harm


CYCLOID = Profile("cycloid", cycloid_pieces, cycloid_time)


def solve(problem: Problem) -> Solution:
    limits = scaled_limits(problem)
    traj, times, diags, _ = rest_to_rest(replace(problem, limits=limits), CYCLOID)
    return Solution(traj, diags, waypoint_times=times)


METHOD = Method(
    name="sinusoidal",
    description="Cycloidal (sinusoidal) rest-to-rest profile per segment, continuous "
                "acceleration.",
    source="lecture eq. 16",
    solve=solve,
    options=fraction_options("peak speed", "peak acceleration"),
    reuses_knots_of="linear",  # at rest at every knot: linear's joint path
    local_support=0,  # rest to rest: each segment on its own
)
