"""Cubic through the IK knots with task-space pass-through velocities, method
``cubic_task_velocities`` (lecture §4.2, last alternative; eq. 1-2 and 10).

At every knot q_dot^i = J^-1(q^i) x_dot^i, x_dot^i the requested tool velocity there (the
path's tangent times the time law's speed; the task-mask rows of J, pseudo-inverse for a
redundant arm); then the cubic of eq. 10 on each interval from the positions and these
velocities (:func:`solvers.trajectory.from_hermite`). Near a singularity J^-1 blows up:
knots with a smallest singular value below ``singular_threshold`` make the method refuse
(SINGULAR_PATH, the knot and its singular value named), or, with ``refuse_singular = 0``,
use the damped least-squares inverse and flag the knots. Cartesian requests only.
"""

from __future__ import annotations

import numpy as np

from solvers.cartesian.jacobian import dls_inverse
from solvers.method import Method, Option
from solvers.problem import Diagnostic, Problem, Reason, Solution, SolverError
from solvers.trajectory import from_hermite


def solve(problem: Problem) -> Solution:
    knots = problem.knots
    if knots is None or problem.robot is None:
        raise SolverError(Reason.NOT_APPLICABLE, "cubic_task_velocities needs Cartesian waypoints "
                          "and a robot (task velocities mapped through the Jacobian)",
                          not_applicable=True)
    robot, frame = problem.robot, knots.reference.frame
    mask = list(robot.task_mask)
    sigma0 = problem.option("singular_threshold", 1e-3)
    refuse = problem.option("refuse_singular", 1.0) != 0.0
    q = np.asarray(problem.positions, dtype=float)
    times = np.asarray(problem.times, dtype=float)
    xd = knots.task_velocities[:, mask]
    v = np.empty_like(q)
    smin = np.empty(len(q))
    for i in range(len(q)):
        # the inverse (square), the pseudo-inverse (redundant), damped below sigma0
        inv, smin[i], _ = dls_inverse(robot.task_jacobian(q[i], frame), sigma0, 0.05)
        if smin[i] < sigma0 and refuse:
            raise SolverError(
                Reason.SINGULAR_PATH, f"knot {i} (path parameter {knots.s[i]:.6g}) is near a "
                f"singularity: smallest singular value {smin[i]:.3g} < {sigma0:g}, "
                "J^-1 x_dot is unbounded there")
        v[i] = inv @ xd[i]
    flagged = np.flatnonzero(smin < sigma0)
    diags = [
        Diagnostic("pass_through_velocities", v, "rad/s",
                   f"J^-1(q^i) x_dot^i at each knot, knot x joint (shape {v.shape})"),
        Diagnostic("min_singular_value", smin.tolist(), "",
                   "smallest singular value of the task Jacobian at each knot"),
    ]
    if len(flagged):
        diags.append(Diagnostic("singular_knots", flagged.tolist(), "",
                                "knots near a singularity: damped least squares was used, "
                                "the velocity there is not J^-1 x_dot"))
    return Solution(from_hermite(times, q, v), diags, waypoint_times=times)


METHOD = Method(
    name="cubic_task_velocities",
    description="Cubic (eq. 10) through the IK knots with q_dot = J^-1(q) x_dot from the "
                "Cartesian pass-through velocities; refused near singularities.",
    source="lecture §4.2 last alternative, eq. 1-2",
    solve=solve,
    options=(
        Option("singular_threshold", "", 1e-3,
               "smallest singular value of the task Jacobian below which a knot is singular"),
        Option("refuse_singular", "", 1.0,
               "1: refuse singular knots (SINGULAR_PATH); 0: damped least squares, flagged"),
    ),
    cartesian=True,
    needs_robot=True,
    local_support=0,  # Hermite: ends and their velocities
)
