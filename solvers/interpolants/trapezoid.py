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
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from solvers.interpolants._segments import matrix
from solvers.method import Method, Option
from solvers.motion import TRAPEZOID, rest_to_rest, trapezoid_shape
from solvers.problem import Limits, Problem, Solution, SolverError


def scaled_limits(problem: Problem) -> Limits:
    """The joint limits lowered by the velocity / acceleration fraction options."""
    fv = problem.option("velocity_fraction", 1.0)
    fa = problem.option("acceleration_fraction", 1.0)
    for name, f in (("velocity_fraction", fv), ("acceleration_fraction", fa)):
        if not (0.0 < f <= 1.0):
            raise SolverError("INVALID_OPTION", f"{name} must be in (0, 1], got {f}")
    lim = problem.limits
    return Limits(lim.max_velocity * fv, lim.max_acceleration * fa, lim.max_jerk)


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
    options=(
        Option("velocity_fraction", "", 1.0, "cruise speed V as a fraction of the velocity "
               "limit, in (0, 1]"),
        Option("acceleration_fraction", "", 1.0, "acceleration a as a fraction of the "
               "acceleration limit, in (0, 1]"),
    ),
)
