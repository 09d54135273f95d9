"""IK branch indicators: the signs that tell the solutions of one pose apart (lecture §1).

Each indicator vanishes on one singular surface, so a continuous motion cannot change its
sign without crossing a singularity: ``sin`` (sign of sin q_joint, an elbow), ``position``
(sign of one coordinate of a frame's origin in another frame, a shoulder), ``det`` (sign of
det of the square task Jacobian, the fallback for URDFs). Labels read
``"shoulder+,elbow-,wrist+"``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BranchIndicator:
    """One sign that distinguishes IK branches (elbow, shoulder, wrist).

    ``kind == "sin"``: sign of sin(q[joint]). ``kind == "position"``: sign of coordinate
    ``axis`` (0..2) of the origin of frame ``frame`` expressed in frame ``in_frame``.
    ``kind == "det"``: sign of det of the square task Jacobian (fallback for URDFs).
    """

    name: str
    kind: str
    joint: int = -1
    frame: str = ""
    in_frame: str = ""
    axis: int = 0


def branch_signs(indicators, q: np.ndarray, frame_pose: Callable | None,
                 task_jacobian: Callable, eps: float = 1e-9) -> tuple[int, ...]:
    """Sign (+1, -1, 0 within ``eps``) of each indicator at q; ``frame_pose(name)`` gives a
    frame's placement (``rotation``, ``translation``) at q, ``task_jacobian(q)`` the square
    task Jacobian."""
    out = []
    for ind in indicators:
        if ind.kind == "sin":
            v = math.sin(q[ind.joint])
        elif ind.kind == "position":
            a = frame_pose(ind.in_frame)
            b = frame_pose(ind.frame)
            v = float((a.rotation.T @ (b.translation - a.translation))[ind.axis])
        elif ind.kind == "det":
            jac = task_jacobian(q)
            scale = float(np.prod(np.linalg.norm(jac, axis=1)) or 1.0)
            v = float(np.linalg.det(jac)) / scale
        else:  # pragma: no cover - validated at construction
            raise ValueError(ind.kind)
        out.append(0 if abs(v) <= eps else (1 if v > 0 else -1))
    return tuple(out)


def group_indicators(indicators, cols: list[int], square: bool) -> list[BranchIndicator]:
    """The indicators of a planning group of the joints ``cols``: ``sin`` ones of planned
    joints (renumbered), every ``position`` one, else ``det`` when the task is square."""
    out = []
    for ind in indicators:
        if ind.kind == "sin":
            if ind.joint in cols:
                out.append(BranchIndicator(ind.name, "sin", joint=cols.index(ind.joint)))
        elif ind.kind == "position":
            out.append(ind)
    if square and not out:
        out.append(BranchIndicator("det", "det"))
    return out
