"""Cubic interpolation with caller-given pass-through velocities (lecture eq. 10, §4.2 last
alternative).

The cubic of eq. 10 on each segment from the positions and the given velocities at both
ends (``Problem.velocities``, shape (n, dof), rad/s). Its Cartesian counterpart, with the
task-space velocities mapped through the Jacobian (qdot^i = J^-1(q^i) xdot^i), is the method
``cubic_task_velocities`` (:mod:`solvers.cartesian.cubic_task_velocities`); both build the
same eq.-10 Hermite cubic (:func:`solvers.trajectory.from_hermite`; :func:`cubic_through` is
the standalone form). NOT_APPLICABLE when no velocities are given. Velocity is continuous
(C1), the acceleration jumps at the knots. Coordinated by construction (shared waypoint
times).
"""

from __future__ import annotations

import numpy as np

from solvers.interpolants._knots import (
    FIT_OPTIONS,
    distinct_knots,
    hermite_through,
    require_coordinated,
)
from solvers.method import Method
from solvers.problem import Problem, Reason, Solution, SolverError
from solvers.trajectory import Trajectory, from_hermite


def cubic_through(times: np.ndarray, positions: np.ndarray,
                  velocities: np.ndarray) -> Trajectory:
    """The piecewise cubic of eq. 10 through ``positions`` with ``velocities`` at ``times``.

    Parameters
    ----------
    times : ndarray (n,), s, non-decreasing (repeated times: the repeated knot is dropped)
    positions : ndarray (n, dof), rad
    velocities : ndarray (n, dof), rad/s

    Returns
    -------
    Trajectory, passing through every knot with the given velocity (C1).
    """
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    if q.ndim != 2 or v.shape != q.shape or t.shape != (len(q),):
        raise ValueError(f"shapes do not match: times {t.shape}, positions {q.shape}, "
                         f"velocities {v.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise ValueError("times, positions and velocities must be finite")
    if len(q) == 1 or t[-1] <= t[0]:
        return Trajectory(np.array([t[0], t[0]]) - t[0], q[:1, None, :])
    tk, qk, vk = distinct_knots(t - t[0], q, v)
    return from_hermite(tk, qk, vk)


def solve(problem: Problem) -> Solution:
    require_coordinated(problem, "cubic_given_velocities")
    if problem.velocities is None or not problem.pass_through_given:
        raise SolverError(Reason.NOT_APPLICABLE, "cubic_given_velocities needs pass-through "
                          "velocities at every interior waypoint", not_applicable=True)
    q = np.asarray(problem.positions, dtype=float)
    v = np.asarray(problem.velocities, dtype=float)
    if v.shape != q.shape or not np.all(np.isfinite(v)):
        raise SolverError(Reason.INVALID_VELOCITIES,
                          f"velocities must be finite with shape {q.shape}, got {v.shape}")
    return hermite_through(problem, "cubic_given_velocities", lambda t, q, vk: vk,
                           "given velocity at each waypoint, waypoint x joint", reported=v)


METHOD = Method(
    name="cubic_given_velocities",
    description="Cubic segments through the waypoints with caller-given pass-through "
                "velocities.",
    source="lecture eq. 10, §4.2 (velocities from the task space)",
    solve=solve,
    options=FIT_OPTIONS,
)
