"""Three-segment (trapezoidal) point-to-point moves through every waypoint (lecture eq. 13).

Per segment and joint: constant acceleration a for tau, cruise at V, deceleration for tau,

    tau = V / a,    T = |q^1 - q^0| / V + V / a,

triangular when the distance is too short to reach V (a |dq| < V^2: peak speed
sqrt(a |dq|), T = 2 sqrt(|dq| / a)), zero duration for zero distance. V and a default to the
joint limits, lowered by the options ``velocity_fraction`` / ``acceleration_fraction``.

Multi-waypoint paths are point to point per segment: the robot comes to rest at every via
point (use ``parabolic_blend`` to keep moving through them). The motion type (lecture §2)
is honoured per segment (see :mod:`solvers.motion`): coordinated stretches every joint to the
slowest one's time keeping its acceleration a and lowering its cruise speed (the smaller root
of T = |dq|/V' + V'/a); simultaneous runs every joint's own eq.-13 profile; axis by axis runs
them one after the other. With given times every segment lasts its given time (a joint that
cannot make it within its limits is reported in ``limits_not_met``). The acceleration
steps at the phase changes, so a finite jerk limit is reported as unbounded (use
``sinusoidal`` or the jerk-limited ``ruckig`` method for that).

Size: each joint changes phase at its own times (tau_j and T - tau_j), so on the shared
breaks of the one Trajectory a coordinated segment is 1 + 2 dof pieces (13 for 6 joints;
at most 6 643 pieces for 512 waypoints x 6 joints; simultaneous and axis by axis add holds).
Building them is vectorised (a few ms, ``bench/bench_interpolants.py``); the cost shows in
the central dense check, which samples at least 8 points per piece: at 512 waypoints about
0.16 s against 7 ms for the spline (one bench run), still well under a second. Accepted: the
exact eq.-13 pieces are what the caller receives.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from solvers.interpolants._knots import matrix
from solvers.method import Method
from solvers.motion import Profile, fraction_options, rest_to_rest, scaled_limits
from solvers.problem import Problem, Solution


def trapezoid_time(distance: np.ndarray, max_velocity: np.ndarray,
                   max_acceleration: np.ndarray, max_jerk: object = None) -> np.ndarray:
    """Minimum rest-to-rest time of eq. 13 for |distance| under V and a (elementwise).

    T = |d|/V + V/a when a|d| >= V^2, else the triangular 2 sqrt(|d|/a); 0 for d = 0.
    ``max_jerk`` is ignored: the profile's acceleration steps, its jerk is unbounded.
    """
    d = np.abs(np.asarray(distance, dtype=float))
    v = np.asarray(max_velocity, dtype=float)
    a = np.asarray(max_acceleration, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        full = d / v + v / a
        triangular = 2.0 * np.sqrt(d / a)
    return np.where(d == 0.0, 0.0, np.where(a * d >= v * v, full, triangular))


def trapezoid_shape(d: np.ndarray, T: np.ndarray, a_max: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Acceleration a, cruise speed V' and blend time tau of eq. 13 lasting exactly T.

    a = max(a_max, 4|d|/T^2) (above a_max only when T is shorter than the triangular minimum),
    V' the smaller root of T = |d|/V' + V'/a, i.e. V' = 2 a |d| / (aT + sqrt(a^2 T^2 - 4 a|d|)),
    tau = V'/a. At the solo time this is eq. 13 itself (V' = V, or sqrt(a|d|) when triangular).
    """
    ad = np.abs(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(T > 0, np.maximum(a_max, 4.0 * ad / np.where(T > 0, T * T, 1.0)), a_max)
        disc = np.maximum(a * a * T * T - 4.0 * a * ad, 0.0)
        denom = a * T + np.sqrt(disc)
        vp = np.where(denom > 0, 2.0 * a * ad / np.where(denom > 0, denom, 1.0), 0.0)
        tau = np.where(a > 0, np.minimum(vp / a, T / 2.0), 0.0)
    return a, vp, tau


def trapezoid_pieces(d: np.ndarray, T: np.ndarray, v_max: float, a_max: float):
    """Accelerate, cruise, decelerate (eq. 13) lasting the slot time T."""
    s = np.sign(d)
    a, vp, tau = trapezoid_shape(d, T, a_max)
    cruise = np.maximum(T - 2.0 * tau, 0.0)
    lengths = np.stack([tau, cruise, tau], axis=1)
    m = len(d)
    poly = np.zeros((m, 3, 3))
    poly[:, 0, 2] = s * a / 2.0
    poly[:, 1, 0] = s * a * tau * tau / 2.0
    poly[:, 1, 1] = s * vp
    poly[:, 2, 0] = s * (a * tau * tau / 2.0 + vp * cruise)
    poly[:, 2, 1] = s * vp
    poly[:, 2, 2] = -s * a / 2.0
    return lengths, poly, None


TRAPEZOID = Profile("trapezoid", trapezoid_pieces, trapezoid_time)


def solve(problem: Problem) -> Solution:
    limits = scaled_limits(problem)
    traj, times, diags, slots = rest_to_rest(replace(problem, limits=limits), TRAPEZOID)
    if slots is not None:
        dq = np.diff(problem.positions, axis=0)
        acc, cruise, tau = trapezoid_shape(dq, slots.duration, limits.max_acceleration[None, :])
        diags += [
            matrix("acceleration_time", tau, "s", "tau of eq. 13 per segment and joint"),
            matrix("cruise_velocity", cruise * np.sign(dq), "rad/s",
                   "signed peak (cruise) velocity per segment and joint; |.| < V when "
                   "triangular or stretched"),
            matrix("profile_acceleration", np.where(dq != 0, acc, 0.0), "rad/s^2",
                   "acceleration a used per segment and joint"),
        ]
    return Solution(traj, diags, waypoint_times=times)


METHOD = Method(
    name="trapezoid",
    description="Three-segment (trapezoidal) velocity profile per segment, at rest at every "
                "waypoint; triangular when V is not reached.",
    source="lecture eq. 13",
    solve=solve,
    options=fraction_options("cruise speed V", "acceleration a"),
    reuses_knots_of="linear",  # at rest at every knot: linear's joint path
    local_support=0,  # rest to rest: each segment on its own
)
