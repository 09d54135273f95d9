"""Time-optimal path parametrisation with TOPPRA (textbook §6), as a Plan method.

Path: the clamped chord-length cubic spline through the waypoints (:mod:`solvers.optimal.path`).
TOPPRA (package ``toppra``, Pham & Pham 2018) finds the fastest s(t) along it under the joint
velocity limits |q'(s) sd| <= V and acceleration limits |q'(s) sdd + q''(s) sd^2| <= A
(toppra's "interpolation" discretisation: imposed at both ends of every grid interval), with
sd(0), sd(L) realising the requested start / end velocities.

Output, exact: with a constant path acceleration u_i on each grid interval (toppra's
``ParametrizeConstAccel``), s(tau) = s_i + sd_i tau + u_i tau^2 / 2 and, the grid containing
every spline knot, q(s(tau)) is a cubic composed with a quadratic: a degree-6 polynomial in
time per grid interval, stored as such in the :class:`~solvers.trajectory.Trajectory`.

The limits are imposed at the grid points only; between them the realised velocity and
acceleration can exceed them slightly. The result's exact extrema on every grid interval are
therefore computed (the joint acceleration is a quadratic in s there, see :func:`interval_peaks`)
and TOPPRA is re-run with the offending joint's limit tightened by the ratio (reported as
``limit_scale``); where two such rounds do not suffice (the excess sits where another
constraint binds at the next grid point, so tightening converges slowly), the grid intervals
still exceeding a limit by more than ``REFINE_ABOVE`` are split in two (the excess shrinks
about 4x per split; not done when the grid point count was requested). The returned
trajectory is within the limits it was given, never clipped; the final grid is reported.

The geometric path is the spline itself, whatever the timing: a Cartesian deviation measured
for this path carries over unchanged (only the timing differs).

Grid (:func:`solvers.optimal.path.make_grid`): every knot, uniform cuts per knot interval
bounding toppra's error estimate, denser at ends at rest; option ``grid_points`` fixes the
count. Reported: the grid, sd at every grid point, the limit scales and the solver attempts,
so a direct toppra call reproduces the result. On request (option ``certificate`` = 1), the
CasADi certificate (:mod:`solvers.optimal.certificate`: the same discrete problem solved
independently, ``certificate_duration`` and ``toppra_to_certificate_ratio``) on the final
grid, whatever its size, within what the deadline leaves (or a note saying why it did not
run or finish). The duration on the grid split in two (``doubled_grid_duration``, the order
of what the discretisation costs) is solved only where the exact peaks cannot show that the
limits hold between grid points (the remedies stopped short), or on request.

Failures: the remedies tried in order are the proposed grid, then a grid twice and four times
as dense (toppra #226 / #14 / #16 / #183). Only the ``seidel`` solver wrapper is used:
toppra 0.6.10 switches its ECOS wrapper off in its own source ("ecos solver is currently
failing"), qpOASES has no package on the index, and the cvxpy wrapper (tried with cvxpy
1.9.3) returned no solution on a 6-DOF problem that seidel solves, so "another wrapper" is
not a remedy here; the failure message says so.
Then ``SolverError(Reason.INFEASIBLE)`` says at which grid point and which joint limits bind.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm as talgo
import toppra.constraint as tconstraint

from solvers.method import Method, Option
from solvers.optimal.certificate import constant_accel_duration, solve_certificate
from solvers.optimal.path import (
    MAX_AUTO_GRID_POINTS,
    SplinePath,
    build_path,
    check_end_velocities,
    make_grid,
    validate_limits,
)
from solvers.problem import Diagnostic, MotionType, Problem, Reason, Solution, SolverError
from solvers.trajectory import Trajectory, hold

toppra.setup_logging("CRITICAL")

#: the remedies stop when every peak is below limit * (1 - LIMIT_MARGIN), or after MAX_REMEDIES
LIMIT_MARGIN = 1e-7
MAX_REMEDIES = 16
#: after TIGHTEN_FIRST tightening rounds, grid intervals whose peak still exceeds a limit by
#: more than REFINE_ABOVE (relative) are split in two
TIGHTEN_FIRST = 2
REFINE_ABOVE = 1e-4
#: the certificate is not started when the deadline leaves less than this (s); IPOPT gets
#: CERTIFICATE_SHARE of what is left, so the Plan can still answer
CERTIFICATE_MIN_TIME = 0.05
CERTIFICATE_SHARE = 0.8


def toppra_path(path: SplinePath) -> toppra.SplineInterpolator:
    """The same spline as a toppra geometric path (identical inputs to scipy's CubicSpline)."""
    return toppra.SplineInterpolator(path.knots, path.points, bc_type=path.bc_type)


def run_toppra(tpath, grid: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray,
               sd_start: float, sd_end: float, solver_wrapper: str = "seidel"):
    """One direct toppra solve. Returns ``(sd (N+1,) or None, instance)``."""
    pc_vel = tconstraint.JointVelocityConstraint(np.asarray(max_velocity, dtype=float))
    pc_acc = tconstraint.JointAccelerationConstraint(np.asarray(max_acceleration, dtype=float))
    instance = talgo.TOPPRA([pc_vel, pc_acc], tpath, gridpoints=np.asarray(grid),
                            solver_wrapper=solver_wrapper, parametrizer="ParametrizeConstAccel")
    _, sd, _, K = instance.compute_parameterization(sd_start, sd_end, return_data=True)
    if sd is None or not np.all(np.isfinite(sd)):
        return None, K
    return np.maximum(np.asarray(sd, dtype=float), 0.0), K


def compose(path: SplinePath, grid: np.ndarray, sd: np.ndarray) -> Trajectory:
    """The exact trajectory q(s(t)): degree-6 polynomial per grid interval. See module doc."""
    ds = np.diff(grid)
    den = sd[:-1] + sd[1:]
    if np.any(den <= 0.0):
        i = int(np.argmax(den <= 0.0))
        raise SolverError(Reason.INFEASIBLE, f"the path velocity is zero on grid interval {i} "
                          f"(s = {grid[i]:.6g} .. {grid[i + 1]:.6g} rad): the motion stops there")
    dt = 2.0 * ds / den
    u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    knots = path.knots
    coef = path.spline.c  # (4, m, dof), highest power first, in s - knot
    piece = np.clip(np.searchsorted(knots, grid[:-1], side="right") - 1, 0, len(knots) - 2)
    n = len(ds)
    sig = np.stack([grid[:-1] - knots[piece], sd[:-1], 0.5 * u], axis=1)  # (n, 3)
    powers = np.zeros((n, 4, 7))
    powers[:, 0, 0] = 1.0
    for p in range(1, 4):
        prev = powers[:, p - 1, :]
        for a in range(3):
            powers[:, p, a:] += sig[:, a:a + 1] * prev[:, : 7 - a]
    c = np.transpose(coef[::-1][:, piece, :], (1, 0, 2))  # (n, 4, dof), lowest power first
    poly = np.einsum("npk,npd->nkd", powers, c)
    breaks = np.concatenate([[0.0], np.cumsum(dt)])
    return Trajectory(breaks, poly)


def peaks(path: SplinePath, grid: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact peak |q_dot|, |q_ddot| per joint over the whole path. Shapes (dof,), (dof,)."""
    vpk, apk = interval_peaks(path, grid, sd)
    return vpk.max(axis=0), apk.max(axis=0)


def interval_peaks(path: SplinePath, grid: np.ndarray,
                   sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact peak |q_dot|, |q_ddot| per grid interval and joint. Shapes (N, dof), (N, dof).

    On grid interval i, in the spline's local tau = s - knot, x = sd^2 = alpha + 2 u tau is
    linear and the joint acceleration q'(s) u + q''(s) x is a quadratic A0 + A1 tau + A2 tau^2
    (A0 = u c1 + 2 c2 alpha, A1 = 6 u c2 + 6 c3 alpha, A2 = 15 u c3 with q = sum c_p tau^p).
    Its extremum is at the vertex; the velocity's extrema (d/ds of q'^2 x is 2 q' q_ddot) are
    at the quadratic's roots. Both are evaluated with the interval ends.
    """
    ds = np.diff(grid)
    x = sd**2
    u = ((x[1:] - x[:-1]) / (2.0 * ds))[:, None]
    knots = path.knots
    piece = np.clip(np.searchsorted(knots, grid[:-1], side="right") - 1, 0, len(knots) - 2)
    c = path.spline.c[::-1][:, piece, :]  # (4, n, dof), c[p] multiplies tau^p
    lo = (grid[:-1] - knots[piece])[:, None]
    hi = lo + ds[:, None]
    alpha = x[:-1, None] - 2.0 * u * lo
    a0 = u * c[1] + 2.0 * c[2] * alpha
    a1 = 6.0 * u * c[2] + 6.0 * c[3] * alpha
    a2 = 15.0 * u * c[3] * np.ones_like(alpha)
    cands = [np.broadcast_to(lo, a0.shape), np.broadcast_to(hi, a0.shape)]
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(a2 != 0.0, -a1 / (2.0 * a2), np.nan)
        # roots without cancellation (a2 is often tiny: u ~ 0 on cruise intervals)
        disc = np.sqrt(np.maximum(a1 * a1 - 4.0 * a2 * a0, 0.0))
        half = -0.5 * (a1 + np.copysign(disc, a1))
        r1 = half / a2
        r2 = a0 / half
    cands += [vertex, r1, r2]
    vpk = np.zeros(a0.shape)
    apk = np.zeros(a0.shape)
    for tau in cands:
        inside = np.isfinite(tau) & (tau >= lo) & (tau <= hi)
        t = np.where(inside, tau, lo)
        d1 = c[1] + 2.0 * c[2] * t + 3.0 * c[3] * t * t
        xs = np.maximum(alpha + 2.0 * u * t, 0.0)
        vel = np.abs(d1) * np.sqrt(xs)
        acc = np.abs(a0 + a1 * t + a2 * t * t)
        vpk = np.maximum(vpk, np.where(inside, vel, 0.0))
        apk = np.maximum(apk, np.where(inside, acc, 0.0))
    return vpk, apk


def _explain_failure(path: SplinePath, grid: np.ndarray, K, vmax, amax) -> str:
    """Which grid point fails and which joint limits bind there."""
    where = 0
    if K is not None:
        bad = ~np.all(np.isfinite(K), axis=1) | (K[:, 1] < K[:, 0] - 1e-12)
        if bad.any():
            where = int(np.max(np.nonzero(bad)[0]))
    s = grid[where]
    d1, d2 = path(np.array([s]), 1)[0], path(np.array([s]), 2)[0]
    with np.errstate(divide="ignore"):
        xv = vmax**2 / d1**2
        xa = amax / np.abs(d2)
    jv, ja = int(np.argmin(xv)), int(np.argmin(xa))
    return (f"no feasible path velocity from grid point {where} of {len(grid) - 1} "
            f"(s = {s:.6g} of {path.length:.6g} rad); binding there: velocity limit of joint "
            f"{jv} (sd^2 <= {xv[jv]:.4g}) and acceleration limit of joint {ja} "
            f"(sd^2 <= {xa[ja]:.4g} at zero path acceleration); requested end path velocities "
            f"sd^2 = {path.sd_start**2:.4g} (start), {path.sd_end**2:.4g} (end)"
            + ("; a non-zero start / end velocity fixes the path's tangent and speed there, "
               "and the limits cannot follow the path's curvature at that speed (or stop / "
               "reach it in time): lower it" if path.sd_start > 0 or path.sd_end > 0 else ""))




@dataclass(frozen=True)
class _Timed:
    """TOPPRA's timing of a path after the limit remedies (see :func:`_time_path`)."""

    tpath: object
    grid: np.ndarray
    sd: np.ndarray
    traj: Trajectory
    initial: np.ndarray  # the grid of the first successful solve
    first_duration: float
    v_used: np.ndarray
    a_used: np.ndarray
    attempts: tuple[str, ...]
    tighten_note: str
    toppra_time: float


#: the last few timings, by their inputs: within one Plan, ruckig re-times the very path
#: toppra just timed (its pass-through velocities); toppra is deterministic
_TIMED: OrderedDict[bytes, _Timed] = OrderedDict()
_TIMED_SIZE = 4
_TIMED_LOCK = threading.Lock()


def _time_path(problem: Problem, path: SplinePath, grid: np.ndarray, vmax: np.ndarray,
               amax: np.ndarray) -> _Timed:
    """:func:`_remedied`, remembered for the last few inputs (every input it reads is in
    the key: path points and end conditions, grid, limits, the grid-count option)."""
    v_floor = np.maximum(np.abs(problem.start_velocity), np.abs(problem.end_velocity))
    parts = [path.points, np.asarray(path.bc_type[0][1]), np.asarray(path.bc_type[1][1]),
             np.array([path.sd_start, path.sd_end, problem.option("grid_points", 0)]),
             grid, vmax, amax, v_floor]
    key = repr([p.shape for p in parts]).encode() + b"".join(
        np.ascontiguousarray(p, dtype=float).tobytes() for p in parts)
    with _TIMED_LOCK:
        hit = _TIMED.get(key)
        if hit is not None:
            _TIMED.move_to_end(key)
            return hit
    timed = _remedied(problem, path, grid, vmax, amax)
    with _TIMED_LOCK:
        _TIMED[key] = timed
        while len(_TIMED) > _TIMED_SIZE:
            _TIMED.popitem(last=False)
    return timed


def _remedied(problem: Problem, path: SplinePath, grid: np.ndarray, vmax: np.ndarray,
              amax: np.ndarray) -> _Timed:
    """The first feasible toppra solve (grid, then twice and four times as dense), then the
    limit remedies of the module doc."""
    tpath = toppra_path(path)
    start = time.perf_counter()
    attempts = []
    sd, K = None, None
    base = grid
    for factor in (1, 2, 4):
        problem.deadline.check()
        grid = base if factor == 1 else _refine(base, factor)
        sd, K = run_toppra(tpath, grid, vmax, amax, path.sd_start, path.sd_end)
        attempts.append(f"{len(grid)} grid points, seidel: "
                        f"{'ok' if sd is not None else 'failed'}")
        if sd is not None:
            break
    if sd is None:
        raise SolverError(Reason.INFEASIBLE, _explain_failure(path, grid, K, vmax, amax)
                          + "; tried " + "; ".join(attempts)
                          + " (no other toppra solver wrapper is installed)")
    first_duration = constant_accel_duration(grid, sd**2)
    initial = grid
    # Between grid points the limits can be exceeded slightly. Remedy, re-solving each time:
    # tighten the offending joint's limit by the ratio; after TIGHTEN_FIRST rounds, split the
    # grid intervals still exceeding by more than REFINE_ABOVE (the excess shrinks ~4x).
    v_used, a_used = vmax.copy(), amax.copy()
    v_floor = np.maximum(np.abs(problem.start_velocity), np.abs(problem.end_velocity))
    tighten_note = ""
    refined = 0
    max_points = 4 * len(grid) + 16
    may_split = int(problem.option("grid_points", 0)) <= 0  # a requested count is kept
    for it in range(MAX_REMEDIES):
        pv_i, pa_i = interval_peaks(path, grid, sd)
        pv, pa = pv_i.max(axis=0), pa_i.max(axis=0)
        over_v = pv > vmax * (1.0 - LIMIT_MARGIN)
        over_a = pa > amax * (1.0 - LIMIT_MARGIN)
        if not (over_v.any() or over_a.any()):
            break
        problem.deadline.check()
        excess_i = np.maximum(np.max(pv_i / vmax, axis=1), np.max(pa_i / amax, axis=1)) - 1.0
        bad = excess_i > REFINE_ABOVE
        new_grid, new_v, new_a = grid, v_used, a_used
        split = (may_split and it >= TIGHTEN_FIRST and bad.any()
                 and len(grid) + int(bad.sum()) <= max_points)
        if split:
            new_grid = _split(grid, bad)
        else:
            ratio_v = vmax / np.where(over_v, pv, 1.0) * (1 - 2 * LIMIT_MARGIN)
            ratio_a = amax / np.where(over_a, pa, 1.0) * (1 - 2 * LIMIT_MARGIN)
            new_v = np.where(over_v, np.maximum(v_used * ratio_v, v_floor), v_used)
            new_a = np.where(over_a, a_used * ratio_a, a_used)
        sd_new, K = run_toppra(tpath, new_grid, new_v, new_a, path.sd_start, path.sd_end)
        if sd_new is None:  # keep the last solution (and its grid and limits)
            tighten_note = ("the limit remedies stopped: toppra failed on the refined grid / "
                            "tightened limits; the last solution is returned (it may exceed "
                            "the limits slightly between grid points, see the limit check)")
            break
        sd, grid, v_used, a_used = sd_new, new_grid, new_v, new_a
        refined += int(bad.sum()) if split else 0
    else:
        pv, pa = peaks(path, grid, sd)
        if np.any(pv > vmax) or np.any(pa > amax):
            tighten_note = (f"the limit remedies stopped after {MAX_REMEDIES} re-solves; the "
                            "result may exceed the limits slightly between grid points")
    attempts.append(f"{refined} grid intervals split to keep within the limits between grid "
                    "points")
    toppra_time = time.perf_counter() - start
    traj = compose(path, grid, sd)
    return _Timed(tpath, grid, sd, traj, initial, first_duration, v_used, a_used,
                  tuple(attempts), tighten_note, toppra_time)


def solve(problem: Problem) -> Solution:
    if problem.motion != MotionType.COORDINATED:
        raise SolverError(Reason.NOT_APPLICABLE, "TOPPRA times one geometric path for all joints "
                          "together: it applies to coordinated motion only", not_applicable=True)
    lim = problem.limits
    validate_limits(lim)
    vmax = np.asarray(lim.max_velocity, dtype=float)
    amax = np.asarray(lim.max_acceleration, dtype=float)
    check_end_velocities(problem.start_velocity, problem.end_velocity, vmax)
    path = build_path(problem.positions, problem.start_velocity, problem.end_velocity)
    notes = _notes(problem)
    if path.spline is None:
        return Solution(hold(path.points[0], 0.0),
                        [Diagnostic("path", text="zero-length path: a zero-duration hold")
                         ] + notes, waypoint_times=np.zeros(len(problem.positions)))
    grid = make_grid(path, max_error=problem.option("max_error", 5e-3),
                     max_step=problem.option("max_step", 0.2),
                     min_points=int(problem.option("min_grid_points", 100)),
                     points=int(problem.option("grid_points", 0)))
    if int(problem.option("grid_points", 0)) == 0 and len(grid) >= MAX_AUTO_GRID_POINTS:
        notes.append(Diagnostic("note", text=f"the automatic grid stopped at its grid cap of "
                                f"{MAX_AUTO_GRID_POINTS} points: the discretisation error "
                                "bound (max_error) is not met on this long path"))
    timed = _time_path(problem, path, grid, vmax, amax)
    tpath, grid, sd, traj = timed.tpath, timed.grid, timed.sd, timed.traj
    v_used, a_used, initial = timed.v_used, timed.a_used, timed.initial
    first_duration, toppra_time = timed.first_duration, timed.toppra_time
    attempts, tighten_note = list(timed.attempts), timed.tighten_note
    times = traj.breaks
    at_knot = np.searchsorted(grid, path.knots)
    waypoint_times = times[at_knot][path.index]
    duration = constant_accel_duration(grid, sd**2)
    diags = [
        Diagnostic("path", text="clamped cubic spline through the distinct waypoints in "
                   "chord-length s (rad); end tangents 0, or the requested end velocity's "
                   "direction; the geometric path does not depend on the timing, so a "
                   "Cartesian deviation measured for it carries over"),
        Diagnostic("path_knots", path.knots.tolist(), "rad"),
        Diagnostic("grid_point_count", [len(grid)], ""),
        Diagnostic("grid", grid.tolist(), "rad", "path parameter s of every grid point; "
                   "contains every knot"),
        Diagnostic("path_velocity", sd.tolist(), "rad/s", "sd at every grid point"),
        Diagnostic("sd_start_end", [path.sd_start, path.sd_end], "rad/s"),
        Diagnostic("solver", text="toppra 0.6.10 TOPPRA, seidel wrapper, interpolation "
                   "discretisation, ParametrizeConstAccel; attempts: " + "; ".join(attempts)),
        Diagnostic("limit_scale", np.stack([v_used / vmax, a_used / amax]).tolist(), "",
                   "rows: velocity, acceleration; the factors the limits were multiplied by "
                   "in the final toppra call so that the trajectory stays within the given "
                   "limits between grid points (1 = not tightened)"),
        Diagnostic("jerk", text="TOPPRA has no jerk limit (toppra #133): the path "
                   "acceleration is constant per grid interval, so the joint acceleration jumps "
                   "at the grid points (C1); a finite max_jerk is reported as exceeded"),
        Diagnostic("toppra_duration", [duration], "s"),
        Diagnostic("untightened_duration", [first_duration], "s",
                   "toppra's duration with the given limits on the initial grid, before the "
                   "remedies (it exceeds them slightly between grid points); the gap is the "
                   "cost of staying within them"),
        Diagnostic("toppra_solve_time", [toppra_time], "s"),
    ]
    if tighten_note:
        diags.append(Diagnostic("note", text=tighten_note))
    pv, pa = peaks(path, grid, sd)
    holds = bool(np.all(pv <= vmax) and np.all(pa <= amax))
    diags += _doubling_check(problem, tpath, initial, vmax, amax, path, first_duration, holds)
    diags += _certificate(problem, path, grid, v_used, a_used, duration)
    return Solution(traj, diags + notes, waypoint_times=waypoint_times)


def _mode(problem: Problem, name: str, default: int, allowed: tuple[int, ...]) -> int:
    value = problem.option(name, default)
    if value not in allowed:
        raise SolverError(Reason.INVALID_OPTION,
                          f"{name} must be one of {list(allowed)}, got {value}")
    return int(value)


def _certificate(problem: Problem, path: SplinePath, grid: np.ndarray, vmax: np.ndarray,
                 amax: np.ndarray, duration: float) -> list[Diagnostic]:
    """The CasADi certificate on the final grid when asked for (any grid size), within the
    deadline: IPOPT gets CERTIFICATE_SHARE of the time left; not started below
    CERTIFICATE_MIN_TIME (the note says so)."""
    if _mode(problem, "certificate", 0, (0, 1, 2)) == 0:
        return []
    problem.deadline.check()
    left = problem.deadline.remaining()
    if left is not None and left < CERTIFICATE_MIN_TIME:
        return [Diagnostic("certificate", text=f"not run: the deadline leaves {left:.3g} s, "
                           f"less than the {CERTIFICATE_MIN_TIME} s the certificate needs at "
                           f"least ({len(grid)} grid points)")]
    cert = solve_certificate(path, grid, vmax, amax, path.sd_start, path.sd_end,
                             max_wall_time=None if left is None else CERTIFICATE_SHARE * left)
    text = (f"CasADi/IPOPT on the same path, grid ({len(grid)} points) and limits as the final "
            f"toppra call (limit_scale times the given ones); status {cert.status}, max "
            f"relative constraint violation {cert.max_violation:.2e}")
    if cert.status == "Maximum_WallTime_Exceeded":
        text += "; stopped at the deadline's share, so not a certificate"
    out = [Diagnostic("certificate_duration", [cert.duration], "s", text),
           Diagnostic("certificate_solve_time", [cert.solve_time], "s")]
    if cert.success and cert.duration > 0:
        out.append(Diagnostic("toppra_to_certificate_ratio", [duration / cert.duration], ""))
    return out


def _split(grid: np.ndarray, which: np.ndarray) -> np.ndarray:
    """The grid with the intervals flagged in ``which`` (N,) split at their midpoints."""
    mids = 0.5 * (grid[:-1] + grid[1:])[which]
    return np.sort(np.concatenate([grid, mids]))


def _doubling_check(problem: Problem, tpath, grid: np.ndarray, vmax: np.ndarray,
                    amax: np.ndarray, path: SplinePath, first_duration: float,
                    holds: bool) -> list[Diagnostic]:
    """The untightened duration on the grid split in two: what a denser grid would gain.
    Mode 1 solves it only where the exact peaks do not show the limits hold (``holds``)."""
    mode = _mode(problem, "doubling_check", 1, (0, 1, 2))
    if mode == 0 or (mode == 1 and (holds or problem.cartesian is not None)):
        return []
    problem.deadline.check()
    fine = _refine(grid, 2)
    sd, _ = run_toppra(tpath, fine, vmax, amax, path.sd_start, path.sd_end)
    if sd is None:
        return [Diagnostic("doubled_grid_duration", text="toppra failed on the doubled grid")]
    doubled = constant_accel_duration(fine, sd**2)
    return [Diagnostic("doubled_grid_duration", [doubled], "s",
                       f"toppra with the given limits on the initial grid split in two "
                       f"({len(fine)} points); the untightened duration on the initial grid "
                       f"is {first_duration / doubled - 1.0:.3%} longer: the order of what "
                       "the discretisation costs (denser grids gain less each time)")]


def _refine(grid: np.ndarray, factor: int) -> np.ndarray:
    """Each grid interval cut into ``factor`` equal parts (keeps every point, so every knot)."""
    frac = np.arange(factor) / factor
    inner = grid[:-1, None] + np.diff(grid)[:, None] * frac[None, :]
    return np.concatenate([inner.ravel(), grid[-1:]])


def _notes(problem: Problem) -> list[Diagnostic]:
    out = []
    if problem.times is not None:
        out.append(Diagnostic("note", text="the requested waypoint times are not used: TOPPRA "
                              "gives the time-optimal timing of the path"))
    if problem.velocities is not None and len(problem.velocities) > 2 \
            and np.any(problem.velocities[1:-1]):
        out.append(Diagnostic("note", text="interior pass-through velocities are not used: "
                              "the path's tangent and the optimal timing fix them"))
    return out


METHOD = Method(
    name="toppra",
    description="Time-optimal timing (TOPPRA) of the clamped cubic spline path through the "
    "waypoints under joint velocity and acceleration limits; exact degree-6 pieces.",
    source="textbook §6; toppra 0.6.10 (Pham & Pham 2018); certificate by CasADi/IPOPT",
    solve=solve,
    options=(
        Option("grid_points", "", 0, "number of grid points; 0 = chosen from max_error"),
        Option("max_error", "rad", 5e-3, "bound on 0.5 max|q''| ds^2 per grid interval"),
        Option("max_step", "rad", 0.2, "largest grid step in s"),
        Option("min_grid_points", "", 100, "at least this many grid points"),
        Option("doubling_check", "", 1, "1 = also solve on the doubled grid and report the "
               "duration there (the discretisation effect) when the exact peaks do not show "
               "the limits hold between grid points (not in Cartesian knot searches), "
               "2 = always, 0 = off"),
        Option("certificate", "", 0, "1 = also solve the minimum-time problem on the final "
               "grid with CasADi/IPOPT (any grid size, within the deadline; in a Cartesian "
               "request every knot-search solve runs it) and report its duration and "
               "toppra's ratio to it; 0 = off"),
    ),
    reuses_knots_of="cubic_spline",
)
