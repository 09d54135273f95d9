"""The Plan pipeline: Problem -> each method's solve -> Trajectory; then the checks of every
trajectory together (:func:`solvers.checks.check_many`) -> MethodResults.

On a Cartesian request (``problem.cartesian``, the prepared
:class:`~solvers.cartesian.reference.CartesianReference`) the method is run through
:func:`solvers.cartesian.knot_search.solve_steps`, which chooses its knots and measures its
deviation: the methods run their knot searches side by side, and what they ask to be
measured in a round is measured together, the reported figures of all (the densest, most
refined measures) in one last batch (:func:`solvers.cartesian.together.run_together`:
one evaluation of the error channels per refinement round for every method, rather than one
per method and trial).

One method failing never fails the others: a :class:`SolverError` or an unexpected exception
becomes that method's FAILED result. Only :class:`Cancelled` (deadline, cancellation) stops
the whole plan.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from solvers import checks
from solvers.cartesian import knot_search, together
from solvers.methods import METHODS, Method
from solvers.problem import Cancelled, Problem, Reason, Solution, SolverError
from solvers.result import CartesianDeviation, MethodResult

__all__ = ["CartesianDeviation", "MethodResult", "Solved", "applicable", "checked",
           "method_steps", "plan", "preload", "run_method", "solved"]

log = logging.getLogger(__name__)


def preload() -> None:
    """Load now what a first solve would load from disk: IPOPT's casadi plugin and the
    libraries it needs (the TOPPRA certificate, the jerk-limited NLP). A server's solver
    worker calls this before its first request, so that no request opens a file, whichever
    worker it reaches."""
    import casadi

    casadi.load_nlpsol("ipopt")


def applicable(method: Method, problem: Problem) -> str | None:
    """Why ``method`` cannot run on ``problem``, or None when it can."""
    if method.needs_robot and problem.robot is None:
        return "this method needs a robot model"
    if problem.cartesian is not None and not method.cartesian:
        return "this method does not apply to Cartesian requests"
    return None


def run_method(method: Method, problem: Problem) -> MethodResult:
    """Solve one method and check its output. Raises only :class:`Cancelled`."""
    outcome = together.measured_now(_checker(problem), method_steps(method, problem))
    return checked(problem, [outcome])[0]


def _checker(problem: Problem):
    """The Cartesian request's dense check; None in joint space (nothing is measured)."""
    return None if problem.cartesian is None else problem.cartesian.checker


def method_steps(method: Method, problem: Problem):
    """:func:`run_method` as a generator: on a Cartesian request it yields every measure
    its knot search asks for (see :func:`solvers.cartesian.knot_search.solve_steps`), so
    that :func:`plan` measures the methods' requests together; returns the MethodResult of
    a method that failed or does not apply, else the solution to check (:func:`checked`).
    The solve time counts the method's own work and its share of the measures."""
    problem.deadline.check()
    why = applicable(method, problem)
    if why is not None:
        return MethodResult(method.name, "NOT_APPLICABLE", Reason.NOT_APPLICABLE, why)
    start = time.perf_counter()
    waited = 0.0  # while the other methods searched
    deviation = None
    try:
        if problem.cartesian is not None:
            inner, reply = knot_search.solve_steps(method, problem), None
            while True:
                try:
                    request = inner.send(reply)
                except StopIteration as done:
                    solution, deviation = done.value
                    break
                asked = time.perf_counter()
                reply = yield request  # None: it waited (for the method it follows)
                waited += time.perf_counter() - asked - (reply[1] if reply else 0.0)
        else:
            solution = method.solve(problem)
    except Cancelled:
        raise
    except SolverError as err:
        status = "NOT_APPLICABLE" if err.not_applicable else "FAILED"
        return MethodResult(method.name, status, err.reason, err.message,
                            solve_time=time.perf_counter() - start - waited)
    except Exception as err:  # a bug in one method must not fail the others
        log.exception("method %s raised", method.name)
        return MethodResult(method.name, "FAILED", Reason.INTERNAL_SOLVER_ERROR,
                            f"{type(err).__name__}: {err}",
                            solve_time=time.perf_counter() - start - waited)
    elapsed = time.perf_counter() - start - waited
    traj = solution.trajectory
    if not (np.all(np.isfinite(traj.poly)) and np.all(np.isfinite(traj.breaks))
            and (traj.harmonic is None or np.all(np.isfinite(traj.harmonic)))):
        return MethodResult(method.name, "FAILED", Reason.NUMERICAL_ERROR,
                            "the method produced non-finite coefficients", solve_time=elapsed)
    return Solved(method.name, solution, elapsed, deviation)


@dataclass
class Solved:
    """A method's solution before its checks (:func:`checked` checks a Plan's together)."""

    method: str
    solution: Solution
    solve_time: float
    deviation: CartesianDeviation | None


def checked(problem: Problem, outcomes: list) -> list[MethodResult]:
    """The MethodResults of ``outcomes`` (from :func:`solved`: a MethodResult, or a
    :class:`Solved` to check): the limit checks and continuity of every solved trajectory
    in one pass (:func:`solvers.checks.check_many`)."""
    todo = [o for o in outcomes if isinstance(o, Solved)]
    if not todo:
        return outcomes
    problem.deadline.check()
    trajs = [s.solution.trajectory for s in todo]
    found = iter(checks.check_many(trajs, problem.limits, problem.start_velocity,
                                   problem.end_velocity,
                                   [s.solution.measured for s in todo]))
    out = []
    for o in outcomes:
        if not isinstance(o, Solved):
            out.append(o)
            continue
        found_one, sol = next(found), o.solution
        out.append(MethodResult(
            o.method, "OK", solution=sol, joint_checks=found_one.joint_checks,
            continuity=found_one.continuity,
            passes_through_waypoints=(
                sol.waypoint_times is not None
                and checks.passes_through(sol.trajectory, sol.waypoint_times,
                                          problem.positions)),
            cartesian_deviation=o.deviation, solve_time=o.solve_time))
    return out


def plan(problem: Problem, methods: Sequence[str] = (),
         options: Mapping[str, Mapping[str, Any]] | None = None) -> list[MethodResult]:
    """Run ``methods`` (default: every registered one not run only on request) on
    ``problem``, in registry order: :func:`solved`, then :func:`checked`."""
    return checked(problem, solved(problem, methods, options))


def solved(problem: Problem, methods: Sequence[str] = (),
           options: Mapping[str, Mapping[str, Any]] | None = None) -> list:
    """The solutions of ``methods`` before their checks, in order: a :class:`Solved`, or
    the MethodResult of a method that failed or does not apply. :func:`checked` makes
    the results; a caller that solves several parts of one Plan checks them together."""
    names = list(methods) or [name for name, m in METHODS.items() if not m.on_request]
    options = options or {}
    steps = []
    for name in names:
        method = METHODS[name]
        merged = {**method.option_defaults(), **dict(options.get(name, {}))}
        steps.append(method_steps(method, replace(problem, options=merged)))
    # the knot searches of a Cartesian request run side by side, their measures made together
    return together.run_together(_checker(problem), steps)
