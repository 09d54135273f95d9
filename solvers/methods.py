"""The method registry: name -> :class:`Method`.

Adding a method is one module that defines ``METHOD = Method(...)`` and one line in
:data:`METHOD_MODULES`. The order of that list is the order Plan runs and reports them.
"""

from __future__ import annotations

import importlib

from solvers.method import Method, Option

__all__ = ["METHODS", "METHOD_MODULES", "Method", "Option"]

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
    "solvers.optimal.topp_jerk",
    "solvers.cartesian.cubic_task_velocities",
    "solvers.cartesian.resolved_rate",
)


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
