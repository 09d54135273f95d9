"""Linear segments with parabolic blends around the via points (lecture eq. 14-15).

Between via points the joints move on the straight lines through consecutive waypoints; in
a window of length 2 tau centred on each via time t^i the velocity changes from one slope to
the next at the constant acceleration of eq. 14,

    a = (T_1 (q^2 - q^1) - T_2 (q^1 - q^0)) / (2 tau T_1 T_2)  (= change of slope / (2 tau)),

so the trajectory does NOT pass through the via points: at t^i it misses q^i by eq. 15,

    e = a tau^2 / 2 = (T_1 (q^2 - q^1) - T_2 (q^1 - q^0)) tau / (4 T_1 T_2),

reported per via point and joint (diagnostic ``blend_errors``, signed: q(t^i) - q^i).
``Solution.waypoint_times`` is therefore None for three or more waypoints.

Ends: the trajectory starts at q^0 at t = 0 with the problem's start velocity v0 (default 0)
and ends at q^n at t^n with v_n (interior given velocities are not used). It does so with
a blend of half-width tau_0 centred on the virtual point (tau_0, q^0 + v0 tau_0) (resp.
(t^n - tau_n, q^n - v_n tau_n)): the line of the first segment goes through that point and
q^1, and the blend [0, 2 tau_0] joins it from the start state. The total duration is t^n.

Choice of tau (common to all joints at a via point, so every joint blends in the same
window): by default the smallest one that keeps every joint within its acceleration limit
(tau = max_j |change of slope_j| / (2 A_j)); option ``blend_time`` fixes it instead;
option ``max_blend_error`` (rad) shortens it where needed so that |e| <= max_blend_error at
every via point (the acceleration then rises above the limit: reported in
``limits_not_met``). Blends never overlap: each is capped by the room on its segments
(ends at a quarter of their segment); a cap that costs the acceleration limit is reported.
Coordinated by construction (shared via times); the other motion types do not apply.
"""

from __future__ import annotations

import numpy as np

from solvers.interpolants._knots import (
    FIT_OPTIONS,
    distinct_knots,
    fitted,
    matrix,
    start_through,
    times_diagnostic,
)
from solvers.method import Method, Option
from solvers.problem import Diagnostic, Limits, Problem, Reason, Solution, SolverError
from solvers.trajectory import Trajectory


class Blends:
    """The blend construction for given knot times; see the module docstring.

    Attributes (k = number of knots, k >= 2)
    ----------
    centres : (k,) blend centre times, s (tau_0, t^1 .. t^{k-2}, t^{k-1} - tau_n)
    points : (k, dof) line points at the centres (virtual at both ends)
    slopes : (k + 1, dof) v0, the k - 1 line slopes, v_n (rad/s)
    tau : (k,) blend half-widths, s
    acceleration : (k, dof) blend accelerations, rad/s^2
    errors : (k - 2, dof) signed deviation q(t^i) - q^i at the via points (eq. 15), rad
    capped : (k,) bool, blends shortened below the acceleration-limited width
    """

    def __init__(self, times: np.ndarray, q: np.ndarray, v0: np.ndarray, vn: np.ndarray,
                 limits: Limits, blend_time: float = 0.0, max_error: float = 0.0) -> None:
        t = np.asarray(times, dtype=float) - times[0]
        k, dof = q.shape
        amax = limits.max_acceleration
        h = np.diff(t)
        tau = np.zeros(k)
        need = np.zeros(k)  # acceleration-limited half-width
        if k == 2:
            need[0] = need[1] = _two_point_tau(h[0], q[1] - q[0], v0, vn, amax)
        else:
            for end, span, dist, v in ((0, h[0], q[1] - q[0], v0),
                                       (k - 1, h[-1], q[-1] - q[-2], vn)):
                r = float(np.max(np.abs(dist - v * span) / (2.0 * amax)))
                disc = span * span - 4.0 * r
                need[end] = (span - np.sqrt(disc)) / 2.0 if disc >= 0 else span / 2.0
        end_cap = np.array([h[0], h[-1]]) / 4.0
        tau[0] = min(blend_time if blend_time > 0 else need[0], end_cap[0])
        tau[-1] = min(blend_time if blend_time > 0 else need[-1], end_cap[1])
        centres = t.copy()
        centres[0], centres[-1] = tau[0], t[-1] - tau[-1]
        points = q.copy()
        points[0] = q[0] + v0 * tau[0]
        points[-1] = q[-1] - vn * tau[-1]
        lengths = np.diff(centres)
        slopes = np.empty((k + 1, dof))
        slopes[0], slopes[-1] = v0, vn
        slopes[1:-1] = np.diff(points, axis=0) / lengths[:, None]
        change = np.diff(slopes, axis=0)  # (k, dof)
        if k > 2:
            via = slice(1, k - 1)
            need[via] = np.max(np.abs(change[via]) / (2.0 * amax), axis=1)
            want = np.full(k - 2, blend_time) if blend_time > 0 else need[via].copy()
            if max_error > 0:
                worst = np.max(np.abs(change[via]), axis=1)
                with np.errstate(divide="ignore"):
                    bound = np.where(worst > 0, 4.0 * max_error / worst, np.inf)
                want = np.minimum(want, bound)
            left = lengths[:-1] - np.where(np.arange(1, k - 1) == 1, tau[0], lengths[:-1] / 2)
            right = lengths[1:] - np.where(np.arange(1, k - 1) == k - 2, tau[-1],
                                           lengths[1:] / 2)
            tau[via] = np.minimum(want, np.minimum(left, right))
        self.times = t
        self.centres = centres
        self.points = points
        self.slopes = slopes
        self.tau = tau
        with np.errstate(divide="ignore", invalid="ignore"):
            self.acceleration = np.where(tau[:, None] > 0,
                                         change / (2.0 * np.where(tau > 0, tau, 1.0))[:, None],
                                         0.0)
        self.errors = change[1:-1] * tau[1:-1, None] / 4.0
        self.capped = tau < need * (1.0 - 1e-9)
        self.change = change

    def trajectory(self) -> Trajectory:
        """Blend, line, blend, ..., blend; zero-length pieces dropped."""
        c, tau, y, s = self.centres, self.tau, self.points, self.slopes
        k, dof = y.shape
        starts = np.empty(2 * k - 1)
        starts[0::2] = c - tau  # blends
        starts[1::2] = c[:-1] + tau[:-1]  # lines
        poly = np.zeros((2 * k - 1, 3, dof))
        poly[0::2, 0] = y - s[:-1] * tau[:, None]
        poly[0::2, 1] = s[:-1]
        poly[0::2, 2] = self.acceleration / 2.0
        poly[1::2, 0] = y[:-1] + s[1:-1] * tau[:-1, None]
        poly[1::2, 1] = s[1:-1]
        breaks = np.append(starts, self.times[-1])
        breaks[0] = 0.0
        breaks = np.maximum.accumulate(breaks)
        keep = np.diff(breaks) > 1e-12 * max(1.0, breaks[-1])
        if not np.any(keep):
            keep[0] = True
        kept = np.append(breaks[:-1][keep], breaks[-1])
        kept[0] = 0.0  # a dropped first sliver shifts the start by <= 1e-12 of the duration
        return Trajectory(kept, poly[keep])


def _two_point_tau(span: float, dist: np.ndarray, v0: np.ndarray, vn: np.ndarray,
                   amax: np.ndarray) -> float:
    """Smallest common end half-width on a single segment within the acceleration limit
    (bisection on [0, span/4]); span/4 when none is enough."""
    def ok(tau: float) -> bool:
        s = (dist - (v0 + vn) * tau) / (span - 2.0 * tau)
        a = np.maximum(np.abs(s - v0), np.abs(vn - s)) / (2.0 * tau)
        return bool(np.all(a <= amax * (1.0 + 1e-12)))

    lo, hi = 0.0, span / 4.0
    if not ok(hi):
        return hi
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if mid > 0 and ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def solve(problem: Problem) -> Solution:
    q = np.asarray(problem.positions, dtype=float)
    times, derived, held = start_through(problem, "parabolic_blend")
    if held is not None:
        return held
    v0, vn = problem.start_velocity, problem.end_velocity
    blend_time = problem.option("blend_time", 0.0)
    max_error = problem.option("max_blend_error", 0.0)
    for name, value in (("blend_time", blend_time), ("max_blend_error", max_error)):
        if not (np.isfinite(value) and value >= 0.0):
            raise SolverError(Reason.INVALID_OPTION, f"{name} must be >= 0 (0 = automatic), "
                              f"got {value}")
    problem.deadline.check()

    def construct(t: np.ndarray) -> Blends:
        tk, qk, _ = distinct_knots(t, q)
        return Blends(tk, qk, v0, vn, problem.limits, blend_time, max_error)

    traj, used, k, notes = fitted(problem, lambda t: construct(t).trajectory(), times, derived)
    b = construct(used)
    diags = times_diagnostic(used, derived, k, "via-point times (the trajectory passes "
                             "near the via points then, see blend_errors)") + notes + [
        Diagnostic("blend_half_widths", b.tau, "s",
                   "tau per blend (start, each via point, end); the blend lasts 2 tau"),
        matrix("blend_errors", b.errors, "rad",
               "eq. 15: signed deviation q(t^i) - q^i at each via point, via x joint; the "
               "trajectory does not pass through the via points"),
        matrix("blend_accelerations", b.acceleration, "rad/s^2",
               "eq. 14: constant acceleration of each blend, blend x joint"),
    ]
    if np.any(b.capped):
        which = np.flatnonzero(b.capped)
        diags.append(Diagnostic(
            "limits_not_met", which.astype(float), "",
            f"blend(s) {which.tolist()} shorter than the acceleration limit needs (no room "
            "between the waypoints, or max_blend_error): the acceleration limit is exceeded "
            "there"))
    wp = used if len(q) == 2 else None
    return Solution(traj, diags, waypoint_times=wp)


METHOD = Method(
    name="parabolic_blend",
    description="Linear segments with parabolic blends around the via points; misses each "
                "via point by eq. 15.",
    source="lecture eq. 14-15",
    solve=solve,
    options=(
        Option("blend_time", "s", 0.0, "half-width tau of every blend; 0 = the smallest "
               "within the acceleration limits"),
        Option("max_blend_error", "rad", 0.0, "bound on the deviation |e| of eq. 15 at every "
               "via point (tau shortened where needed); 0 = no bound"),
        *FIT_OPTIONS,
    ),
    reuses_knots_of="linear",  # linear segments, blended at the knots
)
