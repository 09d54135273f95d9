"""TOPPRA on one path: a direct solve, the exact trajectory it gives, its exact peaks between
grid points, and the limit remedies (textbook §6); used by :mod:`solvers.optimal.toppra_method`.

- :func:`run_toppra`: one direct toppra call (seidel wrapper, interpolation discretisation,
  ``ParametrizeConstAccel``), exactly as a caller would make it;
- :func:`solve_toppra`: the same solve, the same numbers to the last bit (tested against
  :func:`run_toppra`), in half the time: toppra's two passes (controllable sets backward,
  greedy forward) driven here over the same seidel solver-wrapper calls, with Python floats
  between the calls instead of toppra's per-step arrays, and constraints that skip the
  display strings toppra formats when they are built;
- :func:`compose`: q(s(t)) as exact degree-6 pieces (a cubic in s composed with the
  quadratic s(t) of a constant path acceleration per grid interval);
- :func:`interval_peaks`: the exact peak |q_dot|, |q_ddot| per grid interval (the joint
  acceleration is a quadratic in s there);
- :func:`time_path`: the first feasible solve (grid, then twice and four times as dense),
  then the remedies: tighten the offending joint's limit by its ratio and re-solve; after
  ``TIGHTEN_FIRST`` rounds split the grid intervals still exceeding a limit by more than
  ``REFINE_ABOVE``; remembered for the last few inputs (ruckig re-times the very path toppra
  just timed in the same Plan; toppra is deterministic).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm as talgo
import toppra.constraint as tconstraint
from toppra.constants import MAX_TRIES, SMALL, TINY
from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

from solvers.optimal.certificate import constant_accel_duration
from solvers.optimal.path import SplinePath, compose_cubic, grid_pieces
from solvers.problem import Problem, Reason, SolverError
from solvers.trajectory import Trajectory

toppra.setup_logging("CRITICAL")

#: the remedies stop when every peak is below limit * (1 - LIMIT_MARGIN), or after MAX_REMEDIES
LIMIT_MARGIN = 1e-7
MAX_REMEDIES = 16
#: after TIGHTEN_FIRST tightening rounds, grid intervals whose peak still exceeds a limit by
#: more than REFINE_ABOVE (relative) are split in two
TIGHTEN_FIRST = 2
REFINE_ABOVE = 1e-4
#: grid intervals x joints up to which interval_peaks evaluates its candidates stacked
_STACKED_CELLS = 4096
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


class _VelocityLimit(tconstraint.JointVelocityConstraint):
    """toppra's joint velocity constraint, without the display string (numpy array printing)
    its constructor formats: the same limits, the same constraint parameters."""

    def _assert_valid_limits(self) -> None:
        if not np.all(self.vlim[:, 0] < self.vlim[:, 1]):
            raise ValueError(f"bad velocity limits {self.vlim}")
        self._format_string = "    Velocity limit (symmetric)\n"


class _AccelerationLimit(tconstraint.JointAccelerationConstraint):
    """toppra's joint acceleration constraint (interpolation discretisation), built as its
    constructor builds it but without the display string."""

    def __init__(self, alim: np.ndarray) -> None:  # noqa: D107 - see the class
        tconstraint.LinearConstraint.__init__(self)
        alim = np.asarray(alim, dtype=float)
        self.alim = np.vstack((-alim, alim)).T
        self.dof = self.alim.shape[0]
        self.set_discretization_type(tconstraint.DiscretizationType.Interpolation)
        self._format_string = "    Acceleration limit (symmetric)\n"
        self.identical = True


def solve_toppra(tpath, grid: np.ndarray, max_velocity: np.ndarray,
                 max_acceleration: np.ndarray, sd_start: float, sd_end: float):
    """:func:`run_toppra`'s solve, bit for bit: toppra's ``compute_parameterization``
    (``compute_controllable_sets`` backward, then the greedy forward pass with its retry on
    a numerically infeasible step) over the same seidel wrapper, calls and arithmetic.
    Returns ``(sd (N+1,) or None, K (N+1, 2))`` like :func:`run_toppra`."""
    grid = np.asarray(grid, dtype=float)
    if not np.all(np.diff(grid) > 0):
        raise ValueError("grid points must be strictly increasing")
    constraints = [_VelocityLimit(np.asarray(max_velocity, dtype=float)),
                   _AccelerationLimit(np.asarray(max_acceleration, dtype=float))]
    wrapper = seidelWrapper(constraints, tpath, grid, solve_lp1d=True)
    solve = wrapper.solve_stagewise_optim
    n = len(grid) - 1
    nan = math.nan
    lo = hi = sd_end**2
    upper = np.zeros(wrapper.get_no_vars())
    upper[0], upper[1] = 1e-9, -1.0
    lower = -upper
    klo, khi = [0.0] * (n + 1), [0.0] * (n + 1)  # K, kept as floats (an array at the end)
    klo[n], khi[n] = lo, hi
    wrapper.setup_solver()
    for i in range(n - 1, -1, -1):  # the controllable sets K[i] = [lo, hi] of x = sd^2
        x_up = float(solve(i, None, upper, nan, nan, lo, hi)[1])
        x_low = float(solve(i, None, lower, nan, nan, lo, hi)[1])
        if x_low < 0:
            x_low = 0.0
        klo[i], khi[i] = x_low, x_up
        if math.isnan(x_low) or math.isnan(x_up):
            return None, np.array([klo, khi]).T  # toppra: "the controllable set can't be
            # computed" (K above i as far as it got, zeros below)
        lo, hi = x_low, x_up
    wrapper.close_solver()
    k = np.array([klo, khi]).T
    x_start = sd_start**2
    if x_start + SMALL < klo[0] or khi[0] + SMALL < x_start:
        return None, k
    deltas = wrapper.get_deltas().tolist()
    xs = [0.0] * (n + 1)
    xs[0] = x_start
    forward = np.zeros(wrapper.get_no_vars())
    forward[1] = -1.0
    wrapper.setup_solver()
    i = tries = 0
    while i < n:
        x = xs[i]
        forward[0] = -2 * deltas[i]
        u = solve(i, None, forward, x, x, klo[i + 1], khi[i + 1])[0]
        if math.isnan(u):
            if tries >= MAX_TRIES:
                return None, k
            xs[i] = max(x - TINY, 0.999 * x)  # toppra's retry, slightly slower
            tries += 1
            continue
        tries = 0
        x_next = x + 2 * deltas[i] * float(u)
        x_next = max(x_next - TINY, 0.9999 * x_next)
        xs[i + 1] = min(khi[i + 1], max(klo[i + 1], x_next))
        i += 1
    wrapper.close_solver()
    sd = np.sqrt(np.array(xs))
    if not np.all(np.isfinite(sd)):
        return None, k
    return np.maximum(sd, 0.0), k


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
    poly = compose_cubic(path, grid, np.stack([sd[:-1], 0.5 * u], axis=1))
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
    piece = grid_pieces(path, grid)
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
    # the candidates in one stacked pass on small grids (fewer numpy calls), one at a time
    # on large ones (temporaries that stay in cache); the same maxima either way
    groups = [cands] if a0.size <= _STACKED_CELLS else [[tau] for tau in cands]
    vpk = np.zeros(a0.shape)  # the peaks are never below +0 (nor a -0)
    apk = np.zeros(a0.shape)
    for group in groups:
        tau = group[0] if len(group) == 1 else np.stack(group)  # ([candidates,] N, dof)
        inside = np.isfinite(tau) & (tau >= lo) & (tau <= hi)
        t = np.where(inside, tau, lo)
        d1 = c[1] + 2.0 * c[2] * t + 3.0 * c[3] * t * t
        xs = np.maximum(alpha + 2.0 * u * t, 0.0)
        vel = np.where(inside, np.abs(d1) * np.sqrt(xs), 0.0)
        acc = np.where(inside, np.abs(a0 + a1 * t + a2 * t * t), 0.0)
        if len(group) > 1:
            vel, acc = vel.max(axis=0), acc.max(axis=0)
        vpk, apk = np.maximum(vpk, vel), np.maximum(apk, acc)
    return vpk, apk


def explain_failure(path: SplinePath, grid: np.ndarray, K, vmax, amax) -> str:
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
class Timed:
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
    peak_velocity: np.ndarray  # exact peak |q_dot|, |q_ddot| per joint of the result
    peak_acceleration: np.ndarray


#: the last few timings, by their inputs: within one Plan, ruckig re-times the very path
#: toppra just timed (its pass-through velocities); toppra is deterministic
_TIMED: OrderedDict[bytes, Timed] = OrderedDict()
_TIMED_SIZE = 4
_TIMED_LOCK = threading.Lock()


def forget_timings() -> None:
    """Empty the memo of :func:`time_path` (benchmarks measure cold solves)."""
    with _TIMED_LOCK:
        _TIMED.clear()


def time_path(problem: Problem, path: SplinePath, grid: np.ndarray, vmax: np.ndarray,
               amax: np.ndarray) -> Timed:
    """:func:`_remedied`, remembered for the last few inputs (every input it reads is in
    the key: path points, knots and end conditions, grid, limits, the grid-count option)."""
    v_floor = np.maximum(np.abs(problem.start_velocity), np.abs(problem.end_velocity))
    parts = [path.points, path.knots, np.asarray(path.bc_type[0][1]),
             np.asarray(path.bc_type[1][1]),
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
              amax: np.ndarray) -> Timed:
    """The first feasible toppra solve (grid, then twice and four times as dense), then the
    limit remedies of the module doc."""
    tpath = toppra_path(path)
    start = time.perf_counter()
    attempts = []
    sd, K = None, None
    base = grid
    for factor in (1, 2, 4):
        problem.deadline.check()
        grid = base if factor == 1 else refine(base, factor)
        sd, K = solve_toppra(tpath, grid, vmax, amax, path.sd_start, path.sd_end)
        attempts.append(f"{len(grid)} grid points, seidel: "
                        f"{'ok' if sd is not None else 'failed'}")
        if sd is not None:
            break
    if sd is None:
        raise SolverError(Reason.INFEASIBLE, explain_failure(path, grid, K, vmax, amax)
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
            new_grid = split_intervals(grid, bad)
        else:
            ratio_v = vmax / np.where(over_v, pv, 1.0) * (1 - 2 * LIMIT_MARGIN)
            ratio_a = amax / np.where(over_a, pa, 1.0) * (1 - 2 * LIMIT_MARGIN)
            new_v = np.where(over_v, np.maximum(v_used * ratio_v, v_floor), v_used)
            new_a = np.where(over_a, a_used * ratio_a, a_used)
        sd_new, K = solve_toppra(tpath, new_grid, new_v, new_a, path.sd_start, path.sd_end)
        if sd_new is None:  # keep the last solution (and its grid and limits)
            tighten_note = ("the limit remedies stopped: toppra failed on the refined grid / "
                            "tightened limits; the last solution is returned (it may exceed "
                            "the limits slightly between grid points, see the limit check)")
            break
        sd, grid, v_used, a_used = sd_new, new_grid, new_v, new_a
        refined += int(bad.sum()) if split else 0
    else:
        pv, pa = peaks(path, grid, sd)  # of the last solution (the loop re-solved after)
        if np.any(pv > vmax) or np.any(pa > amax):
            tighten_note = (f"the limit remedies stopped after {MAX_REMEDIES} re-solves; the "
                            "result may exceed the limits slightly between grid points")
    attempts.append(f"{refined} grid intervals split to keep within the limits between grid "
                    "points")
    toppra_time = time.perf_counter() - start
    traj = compose(path, grid, sd)
    return Timed(tpath, grid, sd, traj, initial, first_duration, v_used, a_used,
                 tuple(attempts), tighten_note, toppra_time, pv, pa)


def split_intervals(grid: np.ndarray, which: np.ndarray) -> np.ndarray:
    """The grid with the intervals flagged in ``which`` (N,) split at their midpoints."""
    mids = 0.5 * (grid[:-1] + grid[1:])[which]
    return np.sort(np.concatenate([grid, mids]))


def refine(grid: np.ndarray, factor: int) -> np.ndarray:
    """Each grid interval cut into ``factor`` equal parts (keeps every point, so every knot)."""
    frac = np.arange(factor) / factor
    inner = grid[:-1, None] + np.diff(grid)[:, None] * frac[None, :]
    return np.concatenate([inner.ravel(), grid[-1:]])
