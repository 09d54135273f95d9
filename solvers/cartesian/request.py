"""The Cartesian request as solvers see it: :class:`CartesianRequest` of :class:`CartesianPoint`.

Plain data, built by ``service/validate/cartesian.py``;
:func:`solvers.cartesian.reference.prepare` turns it into the joint-space Problem and the
requested motion every method is measured against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    position_tolerance: float = 1e-3  # m, path deviation
    orientation_tolerance: float = 1e-2  # rad, path deviation
    timing_tolerance: float = 0.0  # m, same-parameter position error; 0 = not bounded
    seed: np.ndarray | None = None  # (dof,), rad
    tool_frame: str | None = None
