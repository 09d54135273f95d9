"""Why a method cannot produce a trajectory: :class:`Reason` and :class:`SolverError`.

Every failure reason a solver reports is one member of :class:`Reason`; its value is the
fixed UPPER_SNAKE string the service sends as ``google.rpc.ErrorInfo.reason`` (and as a
method result's reason), so the wire format is the enumeration's values. Solvers name a
reason by its member (``Reason.INFEASIBLE``), never by its string. ``service/`` adds its own
request-validation reasons (:mod:`service.errors`), which take ``MISSING_LIMIT`` and
``INVALID_OPTION`` from here.
"""

from __future__ import annotations

from enum import StrEnum


class Reason(StrEnum):
    """Failure reasons of the solvers (values are the wire strings)."""

    INFEASIBLE = "INFEASIBLE"  # no trajectory within the limits (or Ruckig / toppra failed)
    NOT_APPLICABLE = "NOT_APPLICABLE"  # the method does not apply to this problem
    INVALID_ARGUMENT = "INVALID_ARGUMENT"  # bad limits or waypoint shape reaching a solver
    INVALID_OPTION = "INVALID_OPTION"
    INVALID_TIMES = "INVALID_TIMES"
    INVALID_VELOCITIES = "INVALID_VELOCITIES"
    INVALID_MOTION_TYPE = "INVALID_MOTION_TYPE"
    INVALID_PATH = "INVALID_PATH"  # degenerate Cartesian path geometry
    MISSING_LIMIT = "MISSING_LIMIT"  # a needed limit given nowhere
    NUMERICAL_ERROR = "NUMERICAL_ERROR"
    INTERNAL_SOLVER_ERROR = "INTERNAL_SOLVER_ERROR"  # a method raised unexpectedly
    UNREACHABLE_POSE = "UNREACHABLE_POSE"
    IK_BRANCH_NOT_FOUND = "IK_BRANCH_NOT_FOUND"
    IK_BRANCH_LOST = "IK_BRANCH_LOST"
    SINGULAR_PATH = "SINGULAR_PATH"
    JOINT_LIMIT = "JOINT_LIMIT"


class SolverError(Exception):
    """A method cannot produce a trajectory for this problem.

    ``reason``: a :class:`Reason` (or its string value); ``message`` says what and where,
    with the values. ``field``: the request field path the error is about, ``index``: the
    waypoint (requested point) it is about, or None; ``not_applicable``: the method does not
    apply (a NOT_APPLICABLE result, not a failure).
    """

    def __init__(self, reason: Reason | str, message: str, *, not_applicable: bool = False,
                 field: str | None = None, index: int | None = None) -> None:
        super().__init__(message)
        self.reason = Reason(reason)
        self.message = message
        self.not_applicable = not_applicable
        self.field = field
        self.index = index
