"""Numeric inverse kinematics with explicit branches (lecture §1, step 3): the public names.

One pose: :mod:`solvers.kinematics.ik_pose` (:func:`ik`, :func:`ik_branches`,
:func:`best_attempt`); a path on one branch: :mod:`solvers.kinematics.ik_follow`
(:func:`ik_path`); the one damped-least-squares solver both use:
:mod:`solvers.kinematics.dls`.
"""

from solvers.kinematics.dls import ORIENTATION_TOL, POSITION_TOL, IkSolution
from solvers.kinematics.ik_follow import (
    MAX_START_CANDIDATES,
    MIN_SUBSTEP,
    SINGULAR_SIGMA,
    IkPathResult,
    PathTrackingError,
    ik_path,
)
from solvers.kinematics.ik_pose import (
    UnreachablePoseError,
    best_attempt,
    halton,
    ik,
    ik_branches,
    interpolate_pose,
    quaternion_to_rotation,
)

__all__ = [
    "MAX_START_CANDIDATES", "MIN_SUBSTEP", "ORIENTATION_TOL", "POSITION_TOL", "SINGULAR_SIGMA",
    "IkPathResult", "IkSolution", "PathTrackingError", "UnreachablePoseError", "best_attempt",
    "halton", "ik", "ik_branches", "ik_path", "interpolate_pose", "quaternion_to_rotation",
]
