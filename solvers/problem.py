"""What a method is given (:class:`Problem`) and what it gives back (:class:`Solution`).

Plain data, no gRPC: ``service/`` builds a Problem from a validated request, every method
turns it into a Solution, and :mod:`solvers.plan` adds the checks to make a
:class:`MethodResult`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from solvers.errors import Reason, SolverError
from solvers.trajectory import Trajectory

if TYPE_CHECKING:  # annotations only: the Cartesian types build on this module
    from solvers.cartesian.reference import CartesianKnots, CartesianReference

__all__ = ["Cancelled", "Deadline", "Diagnostic", "Limits", "MotionType", "Problem",
           "Reason", "Solution", "SolverError"]  # SolverError, Reason: from solvers.errors


class MotionType(StrEnum):
    """How the joints are timed against each other (lecture §2)."""

    AXIS_BY_AXIS = "axis_by_axis"
    SIMULTANEOUS = "simultaneous"
    COORDINATED = "coordinated"


class Cancelled(Exception):
    """The caller's deadline passed or the call was cancelled; stop and unwind."""


@dataclass
class Deadline:
    """Cooperative deadline and cancellation, polled by long solves via :meth:`check`."""

    expires_at: float | None = None  # time.monotonic() value
    is_cancelled: Callable[[], bool] = lambda: False

    @classmethod
    def none(cls) -> Deadline:
        return cls()

    @classmethod
    def after(cls, seconds: float | None) -> Deadline:
        return cls(None if seconds is None else time.monotonic() + seconds)

    def remaining(self) -> float | None:
        return None if self.expires_at is None else self.expires_at - time.monotonic()

    def expired(self) -> bool:
        return (self.expires_at is not None and time.monotonic() >= self.expires_at) or bool(
            self.is_cancelled()
        )

    def check(self) -> None:
        if self.expired():
            raise Cancelled("deadline exceeded or call cancelled")


@dataclass(frozen=True)
class Limits:
    """Per-joint limits, arrays of shape (dof,). ``np.inf`` means not limited (jerk only)."""

    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray

    @classmethod
    def uniform(cls, dof: int, velocity: float, acceleration: float,
                jerk: float = np.inf) -> Limits:
        return cls(np.full(dof, float(velocity)), np.full(dof, float(acceleration)),
                   np.full(dof, float(jerk)))


@dataclass
class Problem:
    """One joint-space planning problem, shared by every method of a Plan call.

    Attributes
    ----------
    joint_names : tuple of str, length dof
    positions : ndarray, shape (n, dof)
        Waypoints in rad (or m); n >= 1.
    times : ndarray, shape (n,), or None
        Waypoint times in s (strictly increasing, first 0), or None to derive from limits.
    velocities : ndarray, shape (n, dof), or None
        Caller-given velocities in rad/s (first/last: start/end velocities; interior ones
        are 0 unless ``pass_through_given``).
    pass_through_given : bool
        True (default) when ``velocities`` holds the caller's velocity at every interior
        waypoint; False when only the start/end ones were given (methods that take
        caller-given pass-through velocities need them).
    limits : Limits
    motion : MotionType
    options : mapping of option name -> value, for the method being run
    robot : the kinematic model (solvers.kinematics), or None
    cartesian : the requested Cartesian motion
        (:class:`solvers.cartesian.reference.CartesianReference`), or None for joint-space
        requests
    knots : on a Cartesian request, the knots this run of the method is given
        (:class:`solvers.cartesian.reference.CartesianKnots`: path parameters, times, requested
        tool velocities), or None
    deadline : Deadline, polled by long solves
    """

    joint_names: tuple[str, ...]
    positions: np.ndarray
    limits: Limits
    times: np.ndarray | None = None
    velocities: np.ndarray | None = None
    pass_through_given: bool = True
    motion: MotionType = MotionType.COORDINATED
    options: Mapping[str, float] = field(default_factory=dict)
    robot: Any = None
    cartesian: CartesianReference | None = None
    knots: CartesianKnots | None = None
    deadline: Deadline = field(default_factory=Deadline.none)

    @property
    def dof(self) -> int:
        return int(self.positions.shape[1])

    @property
    def start_velocity(self) -> np.ndarray:
        return np.zeros(self.dof) if self.velocities is None else self.velocities[0]

    @property
    def end_velocity(self) -> np.ndarray:
        return np.zeros(self.dof) if self.velocities is None else self.velocities[-1]

    def option(self, name: str, default: float) -> float:
        return float(self.options.get(name, default))

    def with_options(self, options: Mapping[str, float]) -> Problem:
        from dataclasses import replace

        return replace(self, options=dict(options))


@dataclass
class Diagnostic:
    """One named figure or note of a method. ``values`` may be a matrix (kept with shape)."""

    name: str
    values: Any = ()
    unit: str = ""
    text: str = ""

    def array(self) -> np.ndarray:
        return np.asarray(self.values, dtype=float)


@dataclass
class Solution:
    """What a method returns: the trajectory and its own diagnostics.

    ``path_deviation`` (optional): the method's own measure of how far it leaves the
    geometric path through the waypoints, in joint space (rad).
    ``waypoint_times``: when the trajectory is meant to pass through the waypoints, the times
    at which it does (checked by :mod:`solvers.checks`); None if it does not claim to.
    ``measured``: the method's own :class:`solvers.checks.Measured` of the trajectory.
    """

    trajectory: Trajectory
    diagnostics: list[Diagnostic] = field(default_factory=list)
    waypoint_times: np.ndarray | None = None
    #: the exact peaks of ``trajectory`` when the method measured them already (a
    #: :class:`solvers.checks.Measured`); the central checks reuse them
    measured: object | None = None
