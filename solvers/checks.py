"""Honesty checks run on every returned trajectory.

- the dense limit check: peak |velocity|, |acceleration|, |jerk| per joint on a dense sample
  (uniform grid plus both sides of every piece boundary), the worst excess, and impulses at
  discontinuities reported as unbounded rather than hidden;
  refined between samples (golden-section search on each local maximum near the top), so a
  peak that falls between samples is not under-reported;
- the continuity class (C0 / C1 / C2) measured at the piece boundaries, and at the two ends
  against the requested start / end velocity;
- whether the trajectory passes through the waypoints at the times it claims.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.problem import Limits
from solvers.trajectory import Trajectory

#: relative tolerance of every limit check
LIMIT_RTOL = 1e-6
#: uniform samples of the dense check (at least), plus both sides of each boundary
DENSE_SAMPLES = 4001
_MAX_DENSE = 200_000


@dataclass
class LimitCheck:
    limit: float  # np.inf: not limited
    peak: float
    time_of_peak: float
    unbounded: bool = False

    @property
    def ok(self) -> bool:
        if self.unbounded:
            return not np.isfinite(self.limit)
        return self.peak <= self.limit * (1.0 + LIMIT_RTOL) + 1e-12

    @property
    def worst_excess(self) -> float:
        if not np.isfinite(self.limit):
            return 0.0
        return max(0.0, self.peak - self.limit)


@dataclass
class JointCheck:
    velocity: LimitCheck
    acceleration: LimitCheck
    jerk: LimitCheck

    @property
    def ok(self) -> bool:
        return self.velocity.ok and self.acceleration.ok and self.jerk.ok


def dense_times(traj: Trajectory, samples: int = DENSE_SAMPLES) -> np.ndarray:
    """Uniform grid over the trajectory plus points just inside each side of every boundary."""
    t0, t1 = traj.breaks[0], traj.breaks[-1]
    n = int(min(max(samples, 8 * traj.pieces), _MAX_DENSE))
    grid = np.linspace(t0, t1, n)
    b = traj.breaks
    eps = 1e-9 * max(1.0, t1)
    h = np.diff(b)
    inner_left = b[1:] - np.minimum(eps, h / 4)
    inner_right = b[:-1] + np.minimum(eps, h / 4)
    return np.unique(np.concatenate([grid, inner_left, inner_right, b]))


def jumps(traj: Trajectory, derivative: int) -> np.ndarray:
    """Per interior boundary and joint, |right limit - left limit| of a derivative.

    Shape (pieces - 1, dof). Zero-length pieces are skipped (treated as no jump).
    """
    b = traj.breaks
    out = np.zeros((max(traj.pieces - 1, 0), traj.dof))
    if traj.pieces < 2:
        return out
    h = np.diff(b)
    real = (h[:-1] > 0) & (h[1:] > 0)
    left = traj.piece_values(np.arange(traj.pieces - 1), h[:-1], derivative)
    right = traj.piece_values(np.arange(1, traj.pieces), np.zeros(traj.pieces - 1),
                              derivative)
    out[real] = np.abs(right - left)[real]
    return out


def _jump_tol(traj: Trajectory, derivative: int) -> np.ndarray:
    """Tolerance for calling a jump real: relative to the derivative's own scale."""
    t = dense_times(traj, 512)
    scale = np.max(np.abs(traj.evaluate(t, derivative)), axis=0) if len(t) else 0.0
    return 1e-6 * np.maximum(scale, 1.0) + 1e-9


def continuity(traj: Trajectory, start_velocity: np.ndarray | None = None,
               end_velocity: np.ndarray | None = None) -> str:
    """'DISCONTINUOUS', 'C0', 'C1' or 'C2', the class of every joint together.

    Measured at the interior piece boundaries; with ``start_velocity`` / ``end_velocity``
    given, a trajectory whose velocity at an end differs from them (the robot being in that
    state before the start and after the end) is C0 too. End accelerations are not part of
    the request, so they do not count here (the jerk check reports them).
    """
    for d, name in ((0, "DISCONTINUOUS"), (1, "C0"), (2, "C1")):
        if traj.pieces > 1 and np.any(jumps(traj, d) > _jump_tol(traj, d)):
            return name
        if d == 1 and traj.duration > 0:
            tol = _jump_tol(traj, 1)
            for when, side, v_rest in ((traj.breaks[0], "right", start_velocity),
                                       (traj.breaks[-1], "left", end_velocity)):
                if v_rest is not None and np.any(
                        np.abs(traj.one_sided(when, 1, side) - v_rest) > tol):
                    return name
    return "C2"


_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
#: local maxima within this fraction of the sampled peak (or of the limit) are refined
_REFINE_BAND = 0.02
_REFINE_MAX_CANDIDATES = 256


def _refine_peaks(traj: Trajectory, t: np.ndarray, vals: np.ndarray, derivative: int,
                  caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the peak of |derivative| refined between the dense samples.

    Every sampled local maximum within ``_REFINE_BAND`` of the sampled peak (or of the
    limit, whichever is lower) is bracketed by its two neighbours and refined by a
    golden-section search, all candidates of all joints at once. Returns (peaks, times).
    """
    peaks = vals.max(axis=0)
    at = t[vals.argmax(axis=0)]
    if len(t) < 3:
        return peaks, at
    lo_t, hi_t, joints = [], [], []
    for joint in range(traj.dof):
        col = vals[:, joint]
        band = (1.0 - _REFINE_BAND) * min(peaks[joint], caps[joint])
        inner = np.flatnonzero((col[1:-1] >= col[:-2]) & (col[1:-1] >= col[2:])
                               & (col[1:-1] >= band)) + 1
        if len(inner) > _REFINE_MAX_CANDIDATES:
            inner = inner[np.argsort(col[inner])[-_REFINE_MAX_CANDIDATES:]]
        lo_t.append(t[inner - 1])
        hi_t.append(t[inner + 1])
        joints.append(np.full(len(inner), joint))
    a, b, j = np.concatenate(lo_t), np.concatenate(hi_t), np.concatenate(joints)
    if len(j) == 0:
        return peaks, at

    def f(x: np.ndarray) -> np.ndarray:
        return np.abs(traj.evaluate(x, derivative)[np.arange(len(x)), j])

    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(40):  # brackets shrink by 0.618^40 ~ 4e-9
        left = fc > fd  # the maximum lies in [a, d], else in [c, b]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - _GOLDEN * (b - a), d)
        d_new = np.where(left, c, a + _GOLDEN * (b - a))
        f_c, f_d = f(c_new), f(d_new)
        fc, fd = np.where(left, f_c, fd), np.where(left, fc, f_d)
        c, d = c_new, d_new
    x = (a + b) / 2.0
    fx = f(x)
    for joint in range(traj.dof):
        mine = j == joint
        if mine.any():
            k = int(np.argmax(np.where(mine, fx, -np.inf)))
            if fx[k] > peaks[joint]:
                peaks[joint], at[joint] = fx[k], x[k]
    return peaks, at


def check_limits(traj: Trajectory, limits: Limits, start_velocity: np.ndarray | None = None,
                 end_velocity: np.ndarray | None = None) -> list[JointCheck]:
    """Dense check of every joint against its limits.

    A jump of velocity (acceleration) at a boundary makes acceleration and jerk (jerk)
    unbounded there: reported with ``unbounded=True`` and the time of the first such
    boundary. With ``start_velocity`` / ``end_velocity`` given, the robot is taken to be in
    that state (zero acceleration) before the start and after the end, so a trajectory that
    starts or ends with another velocity or a non-zero acceleration is caught too.
    """
    t = dense_times(traj)
    values = [np.abs(traj.evaluate(t, d)) for d in (1, 2, 3)]
    times = list(traj.breaks[1:-1])
    jump_v = [jumps(traj, 1)] if traj.pieces > 1 else [np.zeros((0, traj.dof))]
    jump_a = [jumps(traj, 2)] if traj.pieces > 1 else [np.zeros((0, traj.dof))]
    tol_v, tol_a = _jump_tol(traj, 1), _jump_tol(traj, 2)
    for when, side, v_rest in ((traj.breaks[0], "right", start_velocity),
                               (traj.breaks[-1], "left", end_velocity)):
        if v_rest is None or traj.duration <= 0:
            continue
        v = traj.one_sided(when, 1, side)
        a = traj.one_sided(when, 2, side)
        jump_v.append(np.abs(v - np.asarray(v_rest, dtype=float))[None, :])
        jump_a.append(np.abs(a)[None, :])
        times.append(when)
    jv = np.concatenate(jump_v) > tol_v
    ja = np.concatenate(jump_a) > tol_a
    impulses = {2: jv, 3: jv | ja}
    caps = (limits.max_velocity, limits.max_acceleration, limits.max_jerk)
    refined = [_refine_peaks(traj, t, vals, d, cap)
               for d, (vals, cap) in enumerate(zip(values, caps, strict=True), start=1)]
    checks = []
    for joint in range(traj.dof):
        per = []
        for d, cap in enumerate(caps, start=1):
            peak, at = float(refined[d - 1][0][joint]), float(refined[d - 1][1][joint])
            unbounded = False
            hits = impulses.get(d)
            if hits is not None and hits.shape[0] and hits[:, joint].any():
                unbounded = True
                at = float(times[int(np.argmax(hits[:, joint]))])
            per.append(LimitCheck(float(cap[joint]), peak, at, unbounded))
        checks.append(JointCheck(*per))
    return checks


def passes_through(traj: Trajectory, times: np.ndarray, positions: np.ndarray,
                   atol: float = 1e-9) -> bool:
    """True when the trajectory is at ``positions`` (n, dof) at ``times`` (n,)."""
    if times is None or len(times) != len(positions):
        return False
    q = traj.evaluate(np.asarray(times, dtype=float))
    scale = max(1.0, float(np.max(np.abs(positions))) if positions.size else 1.0)
    return bool(np.all(np.abs(q - positions) <= atol * scale))
