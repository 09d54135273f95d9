"""The Cartesian request as solvers see it, and how it becomes a Problem.

INTERFACE STUB (to be implemented by the Cartesian work): service/ builds a
:class:`CartesianRequest` from the proto and calls :func:`prepare`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.problem import Deadline, Diagnostic, Limits, MotionType, Problem


@dataclass(frozen=True)
class CartesianPoint:
    position: np.ndarray  # (3,), m
    quaternion: np.ndarray  # (4,), x y z w, unit
    time: float | None = None  # s from the start
    shape: str = "line"  # "line" | "arc_through" | "arc_center"
    arc_via: np.ndarray | None = None  # (3,), m
    arc_center: np.ndarray | None = None  # (3,), m


@dataclass(frozen=True)
class CartesianRequest:
    points: tuple[CartesianPoint, ...]
    orientation: str = "slerp"  # "slerp" | "euler_zyz" | "matrix_diagnostic"
    knot_placement: str = "adaptive"  # "uniform" | "adaptive"
    position_tolerance: float = 1e-3  # m
    orientation_tolerance: float = 1e-2  # rad
    seed: np.ndarray | None = None  # (dof,), rad
    tool_frame: str | None = None


def prepare(robot, request: CartesianRequest, limits: Limits, motion: MotionType,
            deadline: Deadline) -> tuple[Problem, list[Diagnostic]]:
    """Build the joint-space Problem for a Cartesian request.

    The returned Problem has ``cartesian`` set to a context object whose
    ``solve(method, problem) -> (Solution, solvers.plan.CartesianDeviation)`` runs a joint
    method on the IK knots it chooses for that method and measures the deviation; its
    ``positions``/``times`` are the IK knots of the initial knot choice. The diagnostics are
    shared ones (IK branch, residual, knot choice). Raises SolverError (reason
    UNREACHABLE_POSE / SINGULAR_PATH ...) for requests that cannot be planned at all, with
    the waypoint index and distance in the message.
    """
    raise NotImplementedError
