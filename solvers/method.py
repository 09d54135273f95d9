"""What a planning method is: :class:`Method` and its :class:`Option` s.

A method module defines ``METHOD = Method(...)``; the registry (:mod:`solvers.methods`)
lists the modules. Kept apart from the registry so a method module can be imported on its
own (no circular import).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from solvers.problem import Problem, Solution


@dataclass(frozen=True)
class Option:
    """One option of a method, passed in ``Problem.options`` by name."""

    name: str
    unit: str
    default: float
    description: str


@dataclass(frozen=True)
class Method:
    """A planning method.

    ``solve(problem) -> Solution`` raises :class:`solvers.problem.SolverError` when it cannot
    produce a trajectory, and polls ``problem.deadline.check()`` in long loops.
    ``cartesian``: whether the method can be run on Cartesian requests (through the IK
    knots, see solvers.cartesian); ``needs_robot``: whether it needs a kinematic model.
    ``cartesian_knots``: on Cartesian requests, ``"search"`` (the knot count and placement
    are chosen for this method until its deviation meets the tolerance, see
    :mod:`solvers.cartesian.knot_search`) or ``"integrate"`` (the method follows the path
    itself, e.g. resolved-rate; only its step count is searched). ``reuses_knots_of``: a
    method whose geometric path this one follows (the stop-at-every-knot interpolants follow
    linear's joint path, TOPPRA re-times the spline): its knots are tried first.
    ``local_support``: how many knots on each side of an interval its shape depends on (0:
    its two ends alone, as joint-linear interpolation or a Hermite cubic with given end
    velocities; None: global, every knot shapes every interval, as the C2 spline); the
    Cartesian step search checks an interval on a window that wide (a global method's knots
    are re-placed from whole trials instead).
    ``on_request``: run only when the request names it (its solve costs far more than the
    others'); a Plan without a method list runs every other method that applies.
    ``builds_on``: a method whose work this one takes from the process's memo when it ran
    there first (Ruckig re-times the path TOPPRA timed, with TOPPRA's velocities): a Plan
    spread over several processes runs the two in one, that method first.
    """

    name: str
    description: str
    source: str
    solve: Callable[[Problem], Solution]
    options: tuple[Option, ...] = field(default_factory=tuple)
    cartesian: bool = True
    needs_robot: bool = False
    cartesian_knots: str = "search"
    reuses_knots_of: str | None = None
    local_support: int | None = 1
    on_request: bool = False
    builds_on: str | None = None

    def option_defaults(self) -> dict[str, float]:
        return {o.name: o.default for o in self.options}
