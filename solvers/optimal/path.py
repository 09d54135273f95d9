"""The geometric path the optimal methods share, and the grid on it (textbook §6).

The path is the clamped cubic spline q(s) through the waypoints (lecture eq. 10-12 with
imposed end derivatives, so it is C2: acceleration-continuous in s), in the chord-length
parameter

    s_0 = 0,  s_{i+1} = s_i + ||q^{i+1} - q^i||_2      (s in rad of joint-space distance);

on a Cartesian request (:func:`path_parameter`) in the IK knots' times on the requested time
law instead (s in seconds of that law), which makes it the very curve the C2 spline method
follows through the same knots, with end derivatives the requested end velocities.

Consecutive waypoints closer than :data:`DUPLICATE_TOL` are merged (a zero-length spline
interval would make q'(s) infinite). The end derivatives are q'(0) = 0 (rest) or, for a
requested non-zero start velocity v0, q'(0) = v0 / ||v0|| with the path velocity
sd(0) = ||v0||, so q_dot(0) = q'(0) sd(0) = v0 exactly; the same at the end. Every start and
end velocity is therefore representable.

The grid: every spline knot is a grid point (so q(s) is a single cubic on each grid
interval), and each knot interval [S_k, S_k+1] is cut uniformly into n_k pieces so that
toppra's own error estimate of ``propose_gridpoints``, 0.5 max|q''| ds^2, stays below
``max_error`` (rad) and ds below ``max_step``. With a requested total count, the intervals
are shared out in proportion to those needs. Uniform cuts inside a knot interval never put two
grid points close together (the near-duplicate grid points of toppra #226 / #183).

At an end with a zero tangent (a start or end at rest), |q'(s)| grows from 0 linearly in s, so
q' changes by a factor of order one across the first grid interval whatever its length, and
TOPPRA's acceleration constraint at both ends of that interval (one path acceleration for
both) loses time of the order of the interval: the duration then converges only as 1/N. The
first (last) ``END_INTERVALS`` grid intervals are therefore each cut into ``END_SPLIT``; on
the 6-joint, 8-waypoint benchmark this brings TOPPRA at 100 (200) grid points from 4 % (2 %)
to 1.7 % (0.6 %) above its 4000-point duration (part of a requested grid point count).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from solvers.method import Option
from solvers.problem import Reason, SolverError

#: consecutive waypoints closer than this (rad, Euclidean in joint space) are one waypoint
DUPLICATE_TOL = 1e-9
#: at an end with a zero tangent, the first END_INTERVALS grid intervals are cut in END_SPLIT
END_INTERVALS = 2
END_SPLIT = 8


@dataclass
class SplinePath:
    """The clamped cubic spline through the (de-duplicated) waypoints.

    Attributes
    ----------
    knots : ndarray, shape (m,)
        Path parameter s (rad; s on a Cartesian request) of the distinct waypoints; m == 1
        for a zero-length path.
    points : ndarray, shape (m, dof)
        The distinct waypoints.
    index : ndarray of int, shape (n,)
        For each original waypoint, its index in ``knots`` (duplicates share one).
    spline : CubicSpline or None
        q(s); None for a zero-length path.
    sd_start, sd_end : float
        Path velocities (rad/s of s) that realise the requested start / end joint velocities.
    bc_type : tuple
        The spline's boundary conditions ``((1, q'(0)), (1, q'(L)))`` as given to scipy (and to
        ``toppra.SplineInterpolator``, so a direct toppra call rebuilds the very same path).
    """

    knots: np.ndarray
    points: np.ndarray
    index: np.ndarray
    spline: CubicSpline | None
    sd_start: float
    sd_end: float
    bc_type: tuple = ()

    @property
    def length(self) -> float:
        return float(self.knots[-1])

    @property
    def dof(self) -> int:
        return int(self.points.shape[1])

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        """q(s) (order 0), q'(s) or q''(s); shape (len(s), dof). Callable like a toppra path."""
        s = np.asarray(s, dtype=float)
        if self.spline is None:
            out = np.zeros(s.shape + (self.dof,))
            return out + (self.points[0] if order == 0 else 0.0)
        return self.spline(s, order)


def distinct_waypoints(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Consecutive waypoints closer than :data:`DUPLICATE_TOL` merged: the indices kept
    (m,), and for every waypoint (n,) the index of its kept twin among them."""
    q = np.asarray(positions, dtype=float)
    if len(q) > 1:  # the usual case at once: every step clearly longer than the tolerance
        step = np.sqrt(np.sum((q[1:] - q[:-1]) ** 2, axis=1))
        if np.all(step > DUPLICATE_TOL * (1.0 + 1e-6)):
            return np.arange(len(q)), np.arange(len(q))
    keep, index = [0], [0]
    for i in range(1, len(q)):
        if np.linalg.norm(q[i] - q[keep[-1]]) > DUPLICATE_TOL:
            keep.append(i)
        index.append(len(keep) - 1)
    return np.asarray(keep, dtype=int), np.asarray(index, dtype=int)


def check_end_velocities(start_velocity: np.ndarray, end_velocity: np.ndarray,
                         max_velocity: np.ndarray) -> None:
    """INFEASIBLE when a requested start or end velocity exceeds its joint's limit."""
    v = np.asarray(max_velocity, dtype=float)
    for name, vel in (("start", start_velocity), ("end", end_velocity)):
        over = np.abs(vel) > v * (1 + 1e-12)
        if over.any():
            j = int(np.argmax(over))
            raise SolverError(Reason.INFEASIBLE, f"the requested {name} velocity of joint {j} "
                              f"({vel[j]:.6g} rad/s) exceeds its limit {v[j]:.6g} rad/s")


def path_parameter(problem) -> np.ndarray | None:
    """The knot parameters of the optimal methods' path for ``problem``: on a Cartesian
    request (``problem.knots`` set) the knots' times on the requested time law, so the path
    is the very curve the C2 spline method follows through the same IK knots and a Cartesian
    deviation measured for it carries over; None (chord length) otherwise."""
    return None if problem.knots is None else np.asarray(problem.times, dtype=float)


def build_path(positions: np.ndarray, start_velocity: np.ndarray | None = None,
               end_velocity: np.ndarray | None = None,
               parameter: np.ndarray | None = None) -> SplinePath:
    """The clamped spline through ``positions`` (n, dof); see the module doc. ``parameter``
    (n,), increasing: the knots' path parameters instead of the chord length, the end
    derivatives then the requested velocities themselves (path velocity 1 realises them)."""
    q = np.asarray(positions, dtype=float)
    if q.ndim != 2 or q.shape[0] < 1:
        raise SolverError(Reason.INVALID_ARGUMENT,
                          f"waypoints must have shape (n, dof), got {q.shape}")
    dof = q.shape[1]
    v0 = np.zeros(dof) if start_velocity is None else np.asarray(start_velocity, dtype=float)
    v1 = np.zeros(dof) if end_velocity is None else np.asarray(end_velocity, dtype=float)
    keep, index_arr = distinct_waypoints(q)
    points = q[keep]
    if len(points) == 1:
        if np.any(v0 != 0.0) or np.any(v1 != 0.0):
            raise SolverError(Reason.INFEASIBLE,
                "the waypoints describe a zero-length path: a non-zero start or end velocity "
                "cannot be realised on it",
            )
        return SplinePath(np.zeros(1), points, index_arr, None, 0.0, 0.0)
    n0, n1 = float(np.linalg.norm(v0)), float(np.linalg.norm(v1))
    if parameter is not None:
        given = np.asarray(parameter, dtype=float)[keep]
        knots = given - given[0]
        bc = ((1, v0.copy()), (1, v1.copy()))
        spline = CubicSpline(knots, points, bc_type=bc)
        return SplinePath(knots, points, index_arr, spline, float(n0 > 0), float(n1 > 0), bc)
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    d0 = v0 / n0 if n0 > 0 else np.zeros(dof)
    d1 = v1 / n1 if n1 > 0 else np.zeros(dof)
    bc = ((1, d0), (1, d1))
    spline = CubicSpline(knots, points, bc_type=bc)
    return SplinePath(knots, points, index_arr, spline, n0, n1, bc)


def max_curvature(path: SplinePath) -> np.ndarray:
    """Per knot interval, max over joints of |q''(s)| (linear in s, so at an end). Shape (m-1,)."""
    k = path.knots
    return np.maximum(np.max(np.abs(path(k[:-1], 2)), axis=1),
                      np.max(np.abs(path(k[1:], 2)), axis=1))


#: the automatic grid stops here (memory and time stay bounded on huge paths; the error
#: bound is then not met and the toppra result says so)
MAX_AUTO_GRID_POINTS = 5000


def make_grid(path: SplinePath, max_error: float = 1e-3, max_step: float = 0.1,
              min_points: int = 50, points: int = 0) -> np.ndarray:
    """Grid points in s, shape (N + 1,), containing every knot; see the module doc.

    Parameters
    ----------
    max_error : float, rad
        Bound on toppra's discretisation error estimate 0.5 max|q''| ds^2 per interval.
    max_step : float, rad of s
        Largest grid step.
    min_points : int
        At least this many grid points (intervals are split uniformly to get there).
    points : int
        If > 0, exactly this many grid points (at least one interval per knot interval).
        Otherwise the count bounding the error, at most ``MAX_AUTO_GRID_POINTS`` (plus the
        end refinement).
    """
    k = path.knots
    lengths = np.diff(k)
    curv = max_curvature(path)
    step = np.minimum(max_step, np.sqrt(2.0 * max_error / np.maximum(curv, 1e-300)))
    need = lengths / step  # fractional intervals each knot interval needs
    m = len(lengths)
    if points > 0:
        total = int(points) - 1
        if total < m:
            raise SolverError(Reason.INVALID_ARGUMENT,
                f"grid_points = {points} is less than the {m + 1} waypoints of the path",
            )
    else:
        total = max(int(np.sum(np.ceil(need))), int(min_points) - 1, m)
        total = min(total, max(MAX_AUTO_GRID_POINTS - 1, m))
    zero_ends = [bool(np.all(path.bc_type[e][1] == 0.0)) for e in (0, 1)] if path.bc_type \
        else [False, False]
    per_end = END_INTERVALS * (END_SPLIT - 1)
    if points > 0:  # the end refinement comes out of the requested count
        while sum(zero_ends) and total - per_end * sum(zero_ends) < m + 2 * END_INTERVALS:
            zero_ends[zero_ends.index(True)] = False
        total -= per_end * sum(zero_ends)
    counts = _share(need, total)
    grid = np.concatenate([_spaced(k, np.asarray(counts)), k[-1:]])
    if len(grid) - 1 >= 2 * END_INTERVALS:
        split = np.zeros(len(grid) - 1, dtype=bool)
        split[:END_INTERVALS] = zero_ends[0]
        split[len(split) - END_INTERVALS:] |= zero_ends[1]
        frac = np.arange(1, END_SPLIT) / END_SPLIT
        extra = (grid[:-1, None] + np.diff(grid)[:, None] * frac[None, :])[split].ravel()
        grid = np.sort(np.concatenate([grid, extra]))
    return grid


def grid_options(max_error: float, max_step: float) -> tuple[Option, ...]:
    """The options of :func:`make_grid` as a method lists them, with that method's defaults
    (``max_error`` rad, ``max_step`` in s)."""
    return (
        Option("grid_points", "", 0, "number of grid points; 0 = chosen from max_error"),
        Option("max_error", "rad", max_error, "bound on 0.5 max|q''| ds^2 per grid interval"),
        Option("max_step", "rad", max_step, "largest grid step in s"),
        Option("min_grid_points", "", 100, "at least this many grid points"),
    )


def _spaced(knots: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """``counts[i]`` equal steps from each knot towards the next, without the next: what
    ``np.linspace(knots[i], knots[i + 1], counts[i] + 1)[:-1]`` gives, every interval at
    once (its arithmetic: j * ((b - a) / count) + a)."""
    step = (knots[1:] - knots[:-1]) / counts
    if np.any(step == 0) or np.any(counts < 1):  # linspace's own special cases
        return np.concatenate([np.linspace(knots[i], knots[i + 1], counts[i] + 1)[:-1]
                               for i in range(len(counts))])
    first = np.cumsum(counts) - counts
    j = np.arange(int(counts.sum()), dtype=float) - np.repeat(first, counts)
    return j * np.repeat(step, counts) + np.repeat(knots[:-1], counts)


def _share(need: np.ndarray, total: int) -> np.ndarray:
    """Integer counts >= 1 summing to ``total``, proportional to ``need`` (largest remainder)."""
    m = len(need)
    weights = need / np.sum(need) if np.sum(need) > 0 else np.full(m, 1.0 / m)
    extra = total - m
    raw = weights * extra
    counts = np.floor(raw).astype(int)
    left = extra - int(np.sum(counts))
    if left > 0:
        order = np.argsort(-(raw - counts), kind="stable")
        counts[order[:left]] += 1
    return counts + 1


def validate_limits(limits, names: tuple[str, ...] = ("max_velocity", "max_acceleration")
                    ) -> None:
    """Raise INVALID_ARGUMENT unless every listed limit is finite and > 0 for every joint."""
    for name in names:
        values = np.asarray(getattr(limits, name), dtype=float)
        bad = ~(np.isfinite(values) & (values > 0.0))
        if bad.any():
            j = int(np.argmax(bad))
            raise SolverError(Reason.INVALID_ARGUMENT,
                              f"{name} of joint {j} is {float(values[j])}: it "
                              "must be finite and positive")


def grid_pieces(path: SplinePath, grid: np.ndarray) -> np.ndarray:
    """The spline piece of every grid interval (N,): grid intervals never straddle a knot."""
    knots = path.knots
    return np.clip(np.searchsorted(knots, grid[:-1], side="right") - 1, 0, len(knots) - 2)


def compose_cubic(path: SplinePath, grid: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """Coefficients (N, 3 m + 1, dof), lowest power first in the local time t, of q(s(t)) on
    every grid interval, the spline's cubic composed with s(t) = s_i + sum_j motion[:, j]
    t^(j + 1) (``motion`` (N, m)): exact, by powers of the polynomial s(t) - knot."""
    piece = grid_pieces(path, grid)
    sig = np.concatenate([(grid[:-1] - path.knots[piece])[:, None], motion], axis=1)
    n, terms = sig.shape
    size = 3 * (terms - 1) + 1
    powers = np.zeros((n, 4, size))
    powers[:, 0, 0] = 1.0
    for p in range(1, 4):
        prev = powers[:, p - 1, :]
        for c in range(terms):
            powers[:, p, c:] += sig[:, c:c + 1] * prev[:, : size - c]
    coef = np.transpose(path.spline.c[::-1][:, piece, :], (1, 0, 2))  # (N, 4, dof)
    return np.einsum("npk,npd->nkd", powers, coef)
