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

from solvers.method import Method
from solvers.motion import CYCLOID, fraction_options, rest_to_rest, scaled_limits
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
    options=fraction_options("peak speed", "peak acceleration"),
    reuses_knots_of="linear",  # at rest at every knot: linear's joint path
)
