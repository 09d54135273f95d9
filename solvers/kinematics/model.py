"""The names this module used to hold, from where they live now.

:mod:`solvers.kinematics.robot` (the robot model), :mod:`solvers.kinematics.urdf` (URDF
reading and sanitising), :mod:`solvers.kinematics.loader` (the model of a URDF),
:mod:`solvers.kinematics.builtin` (the built-in robots), :mod:`solvers.kinematics.errors`.
New code imports from those modules.
"""

from solvers.kinematics.builtin import builtin_robots, get_robot, robots_dir
from solvers.kinematics.errors import FrameError, PlanningGroupError, UrdfError
from solvers.kinematics.loader import load_urdf
from solvers.kinematics.robot import (
    TASK_AXES,
    BranchIndicator,
    HeldJoint,
    JointInfo,
    MimicInfo,
    RobotModel,
)
from solvers.kinematics.urdf import MAX_JOINTS, MAX_URDF_CHARS, read_urdf, sanitize_urdf

__all__ = [
    "MAX_JOINTS", "MAX_URDF_CHARS", "TASK_AXES", "BranchIndicator", "FrameError", "HeldJoint",
    "JointInfo", "MimicInfo", "PlanningGroupError", "RobotModel", "UrdfError", "builtin_robots",
    "get_robot", "load_urdf", "read_urdf", "robots_dir", "sanitize_urdf",
]
