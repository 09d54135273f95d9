"""Robot kinematic model: the interface the rest of Isochron uses.

INTERFACE STUB (to be implemented by the kinematics work): the names and signatures below
are what service/ and solvers/cartesian rely on.

One immutable :class:`RobotModel` per robot per process (Pinocchio's Model); every
computation makes its own scratch ``pinocchio.Data``, so there is no shared mutable state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class UrdfError(ValueError):
    """A URDF document that cannot be turned into a kinematic model (message says why)."""


@dataclass(frozen=True)
class JointInfo:
    name: str
    lower: float  # rad or m
    upper: float
    max_velocity: float  # rad/s; np.inf if the model has none
    max_acceleration: float  # rad/s^2; np.inf if the model has none
    max_jerk: float  # rad/s^3; np.inf if the model has none


class RobotModel:
    """Kinematic model of one robot.

    Attributes: ``name``, ``description``, ``joints`` (tuple of JointInfo, model order),
    ``tool_frame`` (default tool frame name), ``frames`` (names usable as tool frames).

    Methods
    -------
    fk(q, frame=None) -> (position (3,), rotation (3, 3))   q: shape (dof,), in rad
    fk_many(qs, frame=None) -> (positions (m, 3), rotations (m, 3, 3))
    jacobian(q, frame=None) -> ndarray (6, dof), linear rows first, in the base frame
        orientation (Pinocchio LOCAL_WORLD_ALIGNED)
    """

    name: str
    description: str
    joints: tuple[JointInfo, ...]
    tool_frame: str

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def dof(self) -> int:
        return len(self.joints)

    def fk(self, q: np.ndarray, frame: str | None = None):
        raise NotImplementedError

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        raise NotImplementedError


def builtin_robots() -> dict[str, RobotModel]:
    """The built-in robots by name (loaded once per process from robots/*.urdf)."""
    raise NotImplementedError


def load_urdf(text: str, name: str = "urdf") -> RobotModel:
    """Build the kinematic model only from URDF text; never opens a file it names.

    Raises :class:`UrdfError` for malformed documents.
    """
    raise NotImplementedError
