"""What one method's run produces: :class:`MethodResult`, with its :class:`CartesianDeviation`.

Plain data, made by :mod:`solvers.plan` (joint checks) and :mod:`solvers.cartesian.knot_search`
(the Cartesian deviation of the knots chosen for the method); read by ``service/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from solvers import checks
from solvers.problem import Diagnostic, Solution


@dataclass
class CartesianDeviation:
    """Measured distance of the realised tool path from the requested one (textbook §5).

    Path deviation (what the tolerance bounds, what knot selection holds): distance from the
    realised tool position to the nearest point of the requested path, looked for near the
    same-parameter point, and the rotation angle to the requested orientation there.
    Timing deviation (always reported, bounded only on request): the pose error at the same
    path parameter s(t) of the requested time law, and the tool speed's largest deviation
    from the requested speed, relative to the requested peak speed.
    Every figure is the refined maximum of a dense sample (an upper bound of what a denser
    check finds, to the refinement's resolution).
    """

    max_position_error: float  # m, path deviation
    max_orientation_error: float  # rad, at the nearest path point
    within_tolerance: bool  # path tolerance met (and the timing bound, when given)
    knot_count: int
    path_parameter_of_max: float = 0.0  # where the largest path position deviation is
    timing_position_error: float = 0.0  # m, same path parameter of the time law
    timing_orientation_error: float = 0.0  # rad, same path parameter
    speed_deviation: float = 0.0  # |tool speed - requested speed| / requested peak speed


@dataclass
class MethodResult:
    method: str
    status: str  # "OK", "FAILED", "NOT_APPLICABLE"
    reason: str = ""
    message: str = ""
    solution: Solution | None = None
    joint_checks: list[checks.JointCheck] = field(default_factory=list)
    continuity: str = ""
    passes_through_waypoints: bool = False
    cartesian_deviation: CartesianDeviation | None = None
    solve_time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "OK"

    @property
    def limits_ok(self) -> bool:
        return self.ok and all(c.ok for c in self.joint_checks)

    @property
    def trajectory(self):
        return None if self.solution is None else self.solution.trajectory

    @property
    def diagnostics(self) -> list[Diagnostic]:
        return [] if self.solution is None else self.solution.diagnostics
