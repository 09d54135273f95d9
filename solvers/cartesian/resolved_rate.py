"""Resolved-rate tracking of the Cartesian trajectory (lecture eq. 1-2), method ``resolved_rate``.

q_dot = J^-1(q) x_dot(t), integrated along the requested Cartesian trajectory
x(t) = path(s(t)) by fourth-order Runge-Kutta from the IK solution at the start (steps of
equal length within each piece of the time law, whose phase switches are step boundaries),
the Jacobian updated at every stage (the lecture: "mettre à jour en permanence les valeurs des
éléments de la matrice J"). Redundant arms use the pseudo-inverse; near a singularity (smallest
singular value of the task Jacobian below ``singular_threshold``) the damped least-squares
inverse of :mod:`solvers.cartesian.jacobian` keeps the joint speeds finite and the tracking
error this causes is reported. ``feedback_gain`` K (1/s, default 0 = the lecture's open loop)
adds K times the pose error to x_dot (closed-loop inverse kinematics), pulling drift back.

The trajectory is the piecewise cubic Hermite through the integrated (q, q_dot) at the
integration steps (C1); by default the step count grows from 16 by the error model until the
measured deviation meets the Cartesian tolerance (at most 4096). Cartesian requests only.
"""

from __future__ import annotations

import numpy as np

from solvers.cartesian.jacobian import dls_inverse
from solvers.method import Method, Option
from solvers.problem import Diagnostic, Problem, Reason, Solution, SolverError
from solvers.trajectory import from_hermite


def _reference(problem: Problem):
    if problem.knots is None or problem.robot is None:
        raise SolverError(Reason.NOT_APPLICABLE, "resolved_rate tracks a Cartesian path: it needs "
                          "Cartesian waypoints and a robot", not_applicable=True)
    return problem.knots.reference


def step_times(breaks: np.ndarray, duration: float, steps: int) -> np.ndarray:
    """(steps + 1,) integration times over [0, duration]: every break of the time law (its
    phase switches, where the requested speed has a kink and a Runge-Kutta step across it
    would lose its order) is a step boundary, the steps shared among the pieces in
    proportion to their durations (largest remainders, at least one each); uniform when
    there are fewer steps than pieces."""
    x = np.asarray(breaks, dtype=float)
    x = x[(x > 0.0) & (x < duration)]
    edges = np.concatenate([[0.0], x, [duration]])
    lengths = np.diff(edges)
    edges = edges[np.concatenate([[True], lengths > 1e-9 * max(duration, 1e-300)])]
    edges[-1] = duration
    lengths = np.diff(edges)
    if steps < len(lengths):
        return np.linspace(0.0, duration, steps + 1)
    share = lengths / duration * (steps - len(lengths))
    counts = 1 + np.floor(share).astype(int)
    rest = steps - int(counts.sum())
    counts[np.argsort(-(share - np.floor(share)), kind="stable")[:rest]] += 1
    parts = [np.linspace(a, b, n + 1)[:-1] for a, b, n in zip(edges[:-1], edges[1:], counts,
                                                               strict=True)]
    return np.concatenate(parts + [[duration]])


def solve(problem: Problem) -> Solution:
    ref = _reference(problem)
    robot, frame = ref.robot, ref.frame
    mask = list(robot.task_mask)
    steps = int(problem.option("steps", 0))
    if steps == 0:  # auto, outside the Cartesian context: a fixed fine step
        steps = 400
    if steps < 1 or steps > 100_000:
        raise SolverError(Reason.INVALID_OPTION, f"steps must be in 1..100000 (0 = auto), got "
                          f"{steps}")
    gain = problem.option("feedback_gain", 0.0)
    sigma0 = problem.option("singular_threshold", 0.02)
    lam_max = problem.option("max_damping", 0.05)
    duration = ref.timelaw.duration
    t = step_times(ref.timelaw.pp.x, duration, steps)
    q = np.array(problem.positions[0], dtype=float)
    smins = np.empty(steps + 1)
    damped = np.zeros(steps + 1, dtype=bool)

    # the requested motion at every RK4 stage time (steps, half steps), evaluated at once
    t_half = 0.5 * (t[:-1] + t[1:])
    p_at, r_at, v_at = ref.pose_at(np.concatenate([t, t_half]))
    xd_at = v_at[:, mask]
    full = steps + 1  # stage index: k for t[k], full + k for the half step after it

    def rate(i: int, qk: np.ndarray):
        p, rot, jac = robot.fk_jacobian(qk, frame)
        xd = xd_at[i]
        if gain > 0.0:
            xd = xd + gain * robot.pose_error_vector(p, rot, p_at[i], r_at[i])[mask]
        inv, smin, lam2 = dls_inverse(jac[mask], sigma0, lam_max)
        return inv @ xd, smin, lam2 > 0.0

    qs = np.empty((steps + 1, robot.dof))
    qds = np.empty_like(qs)
    for k in range(steps + 1):
        if k % 64 == 0:
            problem.deadline.check()
        qds[k], smins[k], damped[k] = rate(k, q)
        qs[k] = q
        if k == steps:
            break
        h = t[k + 1] - t[k]
        k1 = qds[k]
        k2 = rate(full + k, q + h / 2 * k1)[0]
        k3 = rate(full + k, q + h / 2 * k2)[0]
        k4 = rate(k + 1, q + h * k3)[0]
        q = q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(q)):
            raise SolverError(Reason.NUMERICAL_ERROR, f"integration diverged at t = {t[k]:.4g} s")
    traj = from_hermite(t, qs, qds)
    p, rot = robot.fk_many(qs, frame)
    pos_err, ori_err = ref.errors(p, rot, p_at[:full], r_at[:full])
    diags = [
        Diagnostic("min_singular_value", smins.tolist(), "",
                   f"smallest singular value of the task Jacobian at each of the {steps + 1} "
                   f"integration steps (min {smins.min():.4g} at t = {t[np.argmin(smins)]:.4g} s)"),
        Diagnostic("damped_steps", [int(damped.sum())], "",
                   f"steps with sigma_min < {sigma0:g}: damped least squares "
                   f"(lambda_max {lam_max:g}) was used there"
                   + (" - the tool leaves the path there (see tracking_error)" if damped.any()
                      else "")),
        Diagnostic("tracking_error", [float(pos_err.max()), float(ori_err.max())], "m|rad",
                   "largest pose error of the integrated joints at the integration steps "
                   f"(position m, orientation rad); feedback gain {gain:g} 1/s"),
        Diagnostic("peak_joint_speed", np.max(np.abs(qds), axis=0).tolist(), "rad/s",
                   "largest |q_dot| per joint at the integration steps"),
    ]
    return Solution(traj, diags, waypoint_times=None)


METHOD = Method(
    name="resolved_rate",
    description="Resolved-rate tracking q_dot = J^-1(q) x_dot integrated along the Cartesian "
                "path (RK4), damped least squares near singularities; tracking error reported.",
    source="lecture eq. 1-2 (§1); DLS: Nakamura & Hanafusa 1986, Wampler 1986",
    solve=solve,
    options=(
        Option("steps", "", 0, "integration steps over the whole motion (the time law's "
               "phase switches are step boundaries); 0 = grown from 16 until the Cartesian "
               "tolerance is met (at most 4096)"),
        Option("feedback_gain", "1/s", 0.0, "pose-error feedback K (0 = open loop, eq. 2)"),
        Option("singular_threshold", "", 0.02,
               "smallest singular value below which damped least squares is used"),
        Option("max_damping", "", 0.05, "damping factor lambda at an exact singularity"),
    ),
    cartesian=True,
    needs_robot=True,
    cartesian_knots="integrate",
)
