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
from solvers.motion import (
    TRAPEZOID,
    fraction_options,
    rest_to_rest,
    scaled_limits,
    trapezoid_shape,
)
from solvers.problem import Problem, Solution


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
)
