"""Errors of the kinematics package (plain ValueErrors: no gRPC here)."""

from __future__ import annotations


class UrdfError(ValueError):
    """A URDF document that cannot be turned into a kinematic model (message says why)."""


class FrameError(ValueError):
    """A frame name the robot model does not have."""


class PlanningGroupError(ValueError):
    """A planning group or held position the robot model cannot take.

    ``joint``: the joint concerned; ``field``: ``"planning_joints"`` or ``"held_positions"``;
    ``kind``: ``"unknown"``, ``"mimic"``, ``"duplicate"``, ``"planned"`` (a held joint that
    is planned), ``"range"`` (a held position outside the limits or not finite), ``"empty"``.
    """

    def __init__(self, message: str, joint: str = "", field: str = "",
                 kind: str = "") -> None:
        super().__init__(message)
        self.joint = joint
        self.field = field
        self.kind = kind
