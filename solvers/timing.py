"""Waypoint times from the limits, when the caller gives none (lecture §2 and §4).

Per segment, every joint's own minimum rest-to-rest time for the move is taken from a
profile under its velocity and acceleration limits: by default the three-segment
(trapezoidal) profile of eq. 13 (:func:`solvers.interpolants.trapezoid.trapezoid_time`,
triangular when the distance is too short to reach V); the segment lasts as long as the
slowest joint (coordinated motion), so every interpolant has a defined duration. The
rest-to-rest methods use their own profile's minimum time (:mod:`solvers.motion`; eq. 8, 13
and 16 each live in their interpolant's module).

:func:`fit_times` lengthens the segments of a set of times until a method's trajectory
respects the velocity and acceleration limits (an explicit, reported option of the cubic and blend
methods; never applied silently).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from solvers import peaks
from solvers.interpolants.trapezoid import trapezoid_time
from solvers.problem import Deadline, Limits, Problem
from solvers.trajectory import Trajectory


def joint_segment_times(positions: np.ndarray, limits: Limits) -> np.ndarray:
    """Each joint's own minimum rest-to-rest time per segment under its velocity and
    acceleration limits (eq. 13). positions (n, dof); returns (n - 1, dof), s."""
    dq = np.diff(np.asarray(positions, dtype=float), axis=0)
    return trapezoid_time(dq, limits.max_velocity[None, :], limits.max_acceleration[None, :])


def segment_durations(positions: np.ndarray, max_velocity: np.ndarray,
                      max_acceleration: np.ndarray) -> np.ndarray:
    """Per segment, the slowest joint's minimum time (eq. 13 by default). Shape (n - 1,)."""
    v = np.asarray(max_velocity, dtype=float)
    lim = Limits(v, np.asarray(max_acceleration, dtype=float), np.full(v.shape, np.inf))
    times = joint_segment_times(positions, lim)
    return np.max(times, axis=1) if times.shape[0] else np.zeros(0)


def waypoint_times(problem: Problem) -> np.ndarray:
    """The caller's times, or times derived from the limits. Shape (n,), first 0."""
    if problem.times is not None:
        return np.asarray(problem.times, dtype=float)
    h = segment_durations(problem.positions, problem.limits.max_velocity,
                          problem.limits.max_acceleration)
    return np.concatenate([[0.0], np.cumsum(h)])


def limit_ratio(traj: Trajectory, limits: Limits) -> float:
    """max over joints of peak|v|/V and sqrt(peak|a|/A) (1 = exactly at a limit).

    Exact (:mod:`solvers.peaks`).
    """
    v_peak, a_peak = peak_velocity_acceleration(traj)
    return float(_ratio(v_peak, a_peak, limits))


def piece_peaks(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-piece peak |velocity| and |acceleration| (:mod:`solvers.peaks`), shapes
    (pieces, dof) each."""
    (v, _), (a, _) = peaks.piece_peaks_of(traj, (1, 2))
    return v, a


def peak_velocity_acceleration(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Per joint exact peak |velocity| and |acceleration|, shapes (dof,)."""
    (v, _), (a, _) = peaks.joint_peaks_of(traj, (1, 2))
    return v, a


def _ratio(v_peak: np.ndarray, a_peak: np.ndarray, limits: Limits) -> np.ndarray:
    """max over joints (last axis) of |v|/V and sqrt(|a|/A)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rv = np.where(v_peak > 0, v_peak / limits.max_velocity, 0.0)
        ra = np.where(a_peak > 0, np.sqrt(a_peak / limits.max_acceleration), 0.0)
    return np.maximum(rv.max(axis=-1, initial=0.0), ra.max(axis=-1, initial=0.0))


def _segment_of_pieces(breaks: np.ndarray, times: np.ndarray) -> np.ndarray:
    """The segment of ``times`` each piece of a trajectory with these ``breaks`` is
    attributed to, to be lengthened when the piece exceeds a limit: the segment holding it,
    or, for a piece across a knot (a blend centred on a via point), the shortest of the
    segments it overlaps. That one limits the piece (a blend's width is capped by the room
    on its segments, and the shorter segment's slope is the steeper), so lengthening the
    other would slow the motion without helping. A segment of zero length (a repeated
    waypoint, which the methods drop) is never chosen: lengthening it gives nothing. An
    overlap below 1e-9 of the piece's length (rounding of the breaks) does not count."""
    h = np.diff(times)
    h = np.where(h > 0.0, h, np.inf)
    b0, b1 = breaks[:-1], breaks[1:]
    pad = 1e-9 * (b1 - b0)
    last_seg = len(times) - 2
    first = np.clip(np.searchsorted(times, b0 + pad, side="right") - 1, 0, last_seg)
    last = np.clip(np.searchsorted(times, b1 - pad, side="left") - 1, 0, last_seg)
    seg = first.copy()
    for i in np.flatnonzero(last > first):  # the pieces across a knot (few)
        seg[i] = first[i] + int(np.argmin(h[first[i]:last[i] + 1]))
    return seg


def fit_times(build: Callable[[np.ndarray], Trajectory], times: np.ndarray, limits: Limits,
              deadline: Deadline | None = None, iterations: int = 40
              ) -> tuple[Trajectory, np.ndarray, float]:
    """Stretch ``times`` until ``build(times)`` is within the velocity and acceleration limits.

    First segment by segment: every segment whose pieces exceed a limit is lengthened by
    its worst ratio (peak |v|/V or sqrt(peak |a|/A)), repeated while that helps (exact in one
    step for an isolated segment; neighbours interact through the pass-through velocities;
    a piece across a knot counts for the shorter segment, :func:`_segment_of_pieces`).
    Then one uniform stretch by the smallest factor that brings the whole within the limits
    (exact when the trajectory scales with time, iterated otherwise; where a step barely
    helps, :func:`_stretch_further` looks further). Segments within the
    limits keep their derived length as far as the neighbours allow, so one demanding
    segment (e.g. a large end velocity on a short last segment) does not slow every other.
    Stops when a step no longer helps (e.g. a given velocity above V: no stretch can fix
    that). Returns ``(trajectory, times used, ratio)`` with ``ratio`` = :func:`limit_ratio`
    of the result (> 1: the limits are still not met; the central check reports the
    excess). Jerk is not fitted.
    """
    times = np.asarray(times, dtype=float).copy()
    traj = build(times)

    def measure(tr: Trajectory) -> tuple[float, np.ndarray]:  # limit_ratio, per piece
        per = _ratio(*piece_peaks(tr), limits)
        return float(per.max(initial=0.0)), per

    r, per_piece = measure(traj)
    if len(times) > 2:
        for _ in range(iterations):
            if deadline is not None:
                deadline.check()
            if r <= 1.0 + 1e-9:
                break
            seg = _segment_of_pieces(traj.breaks + times[0], times)
            r_seg = np.zeros(len(times) - 1)
            np.maximum.at(r_seg, seg, per_piece)
            grow = np.where(r_seg > 1.0 + 1e-9, r_seg, 1.0)
            new_times = times[0] + np.concatenate([[0.0], np.cumsum((times[1:] - times[:-1])
                                                                    * grow)])
            new_traj = build(new_times)
            r_new, per_new = measure(new_traj)
            if not _helps(r_new, r, 1.0 + 1e-9):
                break
            times, traj, r, per_piece = new_times, new_traj, r_new, per_new
    k = 1.0
    for _ in range(iterations):
        if deadline is not None:
            deadline.check()
        if not np.isfinite(r) or r <= _WITHIN:
            break
        k_new = k * r * (1.0 + 1e-12)  # just past the ratio
        traj_new = build(times * k_new)
        r_new = limit_ratio(traj_new, limits)
        if not _helps(r_new, r, _WITHIN):
            further = _stretch_further(build, times, limits, k, r, deadline)
            if further is None:
                break
            k_new, traj_new, r_new = further
        k, traj, r = k_new, traj_new, r_new
    return traj, times * k, r


#: the uniform stretch is within the limits at a ratio up to this
_WITHIN = 1.0 + 1e-12


def _helps(r_new: float, r: float, within: float) -> bool:
    """A step helped: it cut the excess over the limits by a tenth at least, or met them."""
    return r_new - 1.0 < 0.9 * (r - 1.0) or r_new <= within


#: how far :func:`_stretch_further` looks: up to 2**FURTHER_DOUBLINGS times the last stretch
FURTHER_DOUBLINGS = 10
#: halvings of the bracket (in log scale) once a stretch within the limits is found
FURTHER_BISECTIONS = 30


def _stretch_further(build: Callable[[np.ndarray], Trajectory], times: np.ndarray,
                     limits: Limits, k: float, r: float, deadline: Deadline | None
                     ) -> tuple[float, Trajectory, float] | None:
    """Where stretching by the ratio barely helps, because the trajectory does not scale
    with time (given end velocities: a Hermite cubic's end acceleration first grows with
    the duration, then falls), look further: the stretch ``k * r`` doubled until the ratio
    falls by a tenth of its excess, or until within the limits, then the smallest stretch
    within the limits found by bisection between the last one outside and that one. Returns
    ``(stretch, trajectory, ratio)`` or None when no doubling helps (e.g. a given velocity
    above its limit)."""
    lo = k
    for j in range(1, FURTHER_DOUBLINGS + 1):
        if deadline is not None:
            deadline.check()
        k_try = k * r * 2.0**j
        traj = build(times * k_try)
        r_try = limit_ratio(traj, limits)
        if r_try <= _WITHIN:
            hi, best = k_try, (k_try, traj, r_try)
            for _ in range(FURTHER_BISECTIONS):
                mid = math.sqrt(lo * hi)
                traj = build(times * mid)
                r_mid = limit_ratio(traj, limits)
                if r_mid <= _WITHIN:
                    hi, best = mid, (mid, traj, r_mid)
                else:
                    lo = mid
            return best
        if _helps(r_try, r, _WITHIN):
            return k_try, traj, r_try
        lo = k_try
    return None
