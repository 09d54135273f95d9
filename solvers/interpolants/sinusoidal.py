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

from solvers.interpolants.trapezoid import scaled_limits
from solvers.method import Method, Option
from solvers.motion import CYCLOID, rest_to_rest
from solvers.problem import Problem, Solution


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
    options=(
        Option("velocity_fraction", "", 1.0, "peak speed as a fraction of the velocity limit, "
               "in (0, 1]"),
        Option("acceleration_fraction", "", 1.0, "peak acceleration as a fraction of the "
               "acceleration limit, in (0, 1]"),
    ),
)
