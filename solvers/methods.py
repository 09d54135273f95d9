"""The method registry: name -> :class:`Method`.

Adding a method is one module that defines ``METHOD = Method(...)`` and one line in
:data:`METHOD_MODULES`. The order of that list is the order Plan runs and reports them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field

from solvers.problem import Problem, Solution

#: one line per method module, in the order Plan reports them
METHOD_MODULES: tuple[str, ...] = (
    "solvers.interpolants.linear",
    "solvers.interpolants.cubic_heuristic",
    "solvers.interpolants.cubic_spline",
    "solvers.interpolants.cubic_given_velocities",
    "solvers.interpolants.trapezoid",
    "solvers.interpolants.parabolic_blend",
    "solvers.interpolants.sinusoidal",
    "solvers.optimal.toppra_method",
    "solvers.optimal.ruckig_method",
    "solvers.cartesian.task_velocity_cubic",
    "solvers.cartesian.resolved_rate",
)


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
    """

    name: str
    description: str
    source: str
    solve: Callable[[Problem], Solution]
    options: tuple[Option, ...] = field(default_factory=tuple)
    cartesian: bool = True
    needs_robot: bool = False

    def option_defaults(self) -> dict[str, float]:
        return {o.name: o.default for o in self.options}


def _load() -> dict[str, Method]:
    registry: dict[str, Method] = {}
    for module_name in METHOD_MODULES:
        method = importlib.import_module(module_name).METHOD
        if method.name in registry:
            raise RuntimeError(f"duplicate method name {method.name!r} in {module_name}")
        registry[method.name] = method
    return registry


#: name -> Method, in report order
METHODS: dict[str, Method] = _load()
