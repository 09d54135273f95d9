"""The Plan pipeline: Problem -> for each method: solve -> Trajectory -> checks -> MethodResult.

One method failing never fails the others: a :class:`SolverError` or an unexpected exception
becomes that method's FAILED result. Only :class:`Cancelled` (deadline, cancellation) stops
the whole plan.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from solvers import checks
from solvers.methods import METHODS, Method
from solvers.problem import Cancelled, Diagnostic, Problem, Solution, SolverError

log = logging.getLogger(__name__)


@dataclass
class CartesianDeviation:
    """Measured distance of the realised tool path from the requested one."""

    max_position_error: float  # m
    max_orientation_error: float  # rad
    within_tolerance: bool
    knot_count: int
    path_parameter_of_max: float = 0.0


@dataclass
class MethodResult:
    method: str
    status: str  # "OK", "FAILED", "NOT_APPLICABLE"
    reason: str = ""
    message: str = ""
    solution: Solution | None = None
    joint_checks: list[checks.JointCheck] = field(default_factory=list)
    continuity: str = ""
    passes_through_waypoints: bool = False
    cartesian_deviation: CartesianDeviation | None = None
    solve_time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "OK"

    @property
    def limits_ok(self) -> bool:
        return self.ok and all(c.ok for c in self.joint_checks)

    @property
    def trajectory(self):
        return None if self.solution is None else self.solution.trajectory

    @property
    def diagnostics(self) -> list[Diagnostic]:
        return [] if self.solution is None else self.solution.diagnostics


def applicable(method: Method, problem: Problem) -> str | None:
    """Why ``method`` cannot run on ``problem``, or None when it can."""
    if method.needs_robot and problem.robot is None:
        return "this method needs a robot model"
    if problem.cartesian is not None and not method.cartesian:
        return "this method does not apply to Cartesian requests"
    return None


def run_method(method: Method, problem: Problem) -> MethodResult:
    """Solve one method and check its output. Raises only :class:`Cancelled`."""
    problem.deadline.check()
    why = applicable(method, problem)
    if why is not None:
        return MethodResult(method.name, "NOT_APPLICABLE", "NOT_APPLICABLE", why)
    start = time.perf_counter()
    deviation = None
    try:
        if problem.cartesian is not None:
            solution, deviation = problem.cartesian.solve(method, problem)
        else:
            solution = method.solve(problem)
    except Cancelled:
        raise
    except SolverError as err:
        status = "NOT_APPLICABLE" if err.not_applicable else "FAILED"
        return MethodResult(method.name, status, err.reason, err.message,
                            solve_time=time.perf_counter() - start)
    except Exception as err:  # a bug in one method must not fail the others
        log.exception("method %s raised", method.name)
        return MethodResult(method.name, "FAILED", "INTERNAL_SOLVER_ERROR",
                            f"{type(err).__name__}: {err}",
                            solve_time=time.perf_counter() - start)
    elapsed = time.perf_counter() - start
    traj = solution.trajectory
    if not (np.all(np.isfinite(traj.poly)) and np.all(np.isfinite(traj.breaks))
            and (traj.harmonic is None or np.all(np.isfinite(traj.harmonic)))):
        return MethodResult(method.name, "FAILED", "NUMERICAL_ERROR",
                            "the method produced non-finite coefficients", solve_time=elapsed)
    problem.deadline.check()
    measured = checks.Measured(traj)  # exact peaks, computed once for both checks
    result = MethodResult(
        method.name,
        "OK",
        solution=solution,
        joint_checks=checks.check_limits(traj, problem.limits, problem.start_velocity,
                                          problem.end_velocity, measured),
        continuity=checks.continuity(traj, problem.start_velocity, problem.end_velocity,
                                     measured),
        passes_through_waypoints=(
            solution.waypoint_times is not None
            and checks.passes_through(traj, solution.waypoint_times, _waypoints(problem))
        ),
        cartesian_deviation=deviation,
        solve_time=elapsed,
    )
    return result


def _waypoints(problem: Problem) -> np.ndarray:
    return problem.positions


def plan(problem: Problem, methods: Sequence[str] = (),
         options: Mapping[str, Mapping[str, Any]] | None = None) -> list[MethodResult]:
    """Run ``methods`` (default: all registered) on ``problem``, in registry order."""
    names = list(methods) or list(METHODS)
    options = options or {}
    results = []
    for name in names:
        method = METHODS[name]
        merged = {**method.option_defaults(), **dict(options.get(name, {}))}
        results.append(run_method(method, replace(problem, options=merged)))
    return results
