"""Honesty checks run on every returned trajectory.

- the limit check: the exact peak |velocity|, |acceleration|, |jerk| per joint
  (:mod:`solvers.peaks`: at piece ends or real roots of the next derivative, all pieces and
  joints at once), the worst excess, and impulses at discontinuities reported as unbounded
  rather than hidden;
- the continuity class (C0 / C1 / C2) measured at the piece boundaries, and at the two ends
  against the requested start / end velocity;
- whether the trajectory passes through the waypoints at the times it claims.

:class:`Measured` computes the peaks of one trajectory once for all of these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import factorial

import numpy as np

from solvers.peaks import joint_peaks_of
from solvers.problem import Limits
from solvers.trajectory import Trajectory

#: relative tolerance of every limit check
LIMIT_RTOL = 1e-6
#: uniform samples of :func:`dense_times` (at least), plus both sides of each boundary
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
            return not math.isfinite(self.limit)
        return self.peak <= self.limit * (1.0 + LIMIT_RTOL) + 1e-12

    @property
    def worst_excess(self) -> float:
        if not math.isfinite(self.limit):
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
    """Uniform grid over the trajectory plus points just inside each side of every boundary
    (for plots and sampled re-checks; the checks here are exact)."""
    t0, t1 = traj.breaks[0], traj.breaks[-1]
    n = int(min(max(samples, 8 * traj.pieces), _MAX_DENSE))
    grid = np.linspace(t0, t1, n)
    b = traj.breaks
    eps = 1e-9 * max(1.0, t1)
    h = np.diff(b)
    inner_left = b[1:] - np.minimum(eps, h / 4)
    inner_right = b[:-1] + np.minimum(eps, h / 4)
    return np.unique(np.concatenate([grid, inner_left, inner_right, b]))


class Measured:
    """The exact joint peaks, the values at every piece's two ends and the boundary jumps of
    one trajectory, each computed once and shared by :func:`check_limits` and
    :func:`continuity`."""

    def __init__(self, traj: Trajectory) -> None:
        self.traj = traj
        self._peaks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._ends: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._jumps: dict[int, np.ndarray] = {}
        self._position_scale: np.ndarray | None = None
        self._end_states: dict[tuple, list] = {}
        self._jump_tols: dict[int, np.ndarray] = {}

    def peaks(self, derivative: int) -> tuple[np.ndarray, np.ndarray]:
        if derivative not in self._peaks:
            wanted = tuple(sorted({derivative, 1, 2, 3} - set(self._peaks)))
            for d, found in zip(wanted, joint_peaks_of(self.traj, wanted), strict=True):
                self._peaks[d] = found
        return self._peaks[derivative]

    def ends(self, derivative: int) -> tuple[np.ndarray, np.ndarray]:
        """A derivative at the start and at the end of every piece, (pieces, dof) each.
        Without a harmonic term and up to ``_STACKED_ENDS_CELLS`` cells, positions,
        velocities and accelerations are found together (what the checks read)."""
        if derivative not in self._ends:
            traj = self.traj
            n, k, dof = traj.poly.shape
            h = traj.breaks[1:] - traj.breaks[:-1]
            if traj.harmonic is not None or n * dof > _STACKED_ENDS_CELLS:
                start = (traj.piece_values(None, np.zeros(n), derivative)
                         if traj.harmonic is not None else _poly_start(traj.poly, derivative))
                self._ends[derivative] = start, traj.piece_values(None, h, derivative)
                return self._ends[derivative]
            wanted = sorted({derivative, 0, 1, 2} - set(self._ends))
            for d, end in zip(wanted, _piece_end_values(traj.poly, h, wanted), strict=True):
                self._ends[d] = _poly_start(traj.poly, d), end
        return self._ends[derivative]

    def jumps(self, derivative: int) -> np.ndarray:
        if derivative not in self._jumps:
            self._jumps[derivative] = _jumps_of(self.traj, *self.ends(derivative))
        return self._jumps[derivative]

    def jump_tol(self, derivative: int) -> np.ndarray:
        """:func:`_jump_tol`, once per derivative."""
        if derivative not in self._jump_tols:
            self._jump_tols[derivative] = _jump_tol(self, derivative)
        return self._jump_tols[derivative]

    def scale(self, derivative: int) -> np.ndarray:
        """Per joint, the size of a derivative: its exact peak (positions: the largest
        value at a piece end, enough for a tolerance)."""
        if derivative == 0:
            if self._position_scale is None:
                self._position_scale = np.abs(np.concatenate(self.ends(0))).max(axis=0)
            return self._position_scale
        return self.peaks(derivative)[0]

    def end_states(self, start_velocity, end_velocity) -> list:
        """:func:`_end_states` of the trajectory, from the piece end values."""
        key = tuple(None if v is None else np.asarray(v, dtype=float).tobytes()
                    for v in (start_velocity, end_velocity))
        if key not in self._end_states:
            self._end_states[key] = _end_states(self.traj, start_velocity, end_velocity, self)
        return self._end_states[key]


def jumps(traj: Trajectory, derivative: int) -> np.ndarray:
    """Per interior boundary and joint, |right limit - left limit| of a derivative.

    Shape (pieces - 1, dof). Zero-length pieces are skipped (treated as no jump).
    """
    return Measured(traj).jumps(derivative)


#: up to this many (piece, joint) cells the end values of several derivatives are found in
#: one stacked pass (fewer numpy calls); above, one derivative at a time (less memory traffic)
_STACKED_ENDS_CELLS = 4096


def _poly_start(poly: np.ndarray, derivative: int) -> np.ndarray:
    """A derivative of every polynomial piece at its start: Horner's scheme at 0 leaves one
    term (up to a zero sign). (pieces, dof)."""
    n, k, dof = poly.shape
    if derivative < k:
        return poly[:, derivative, :] * (factorial(derivative) / factorial(0))
    return np.zeros((n, dof))


def _piece_end_values(poly: np.ndarray, h: np.ndarray, derivatives) -> list[np.ndarray]:
    """Each derivative of every piece at its end (local time h), (pieces, dof) each: the
    arithmetic of :meth:`Trajectory.piece_values` (Horner on the differentiated
    coefficients), every derivative in one pass (each one's coefficients in a row of its
    own, aligned on their powers; the leading zeros of the shorter rows leave them zero)."""
    n, k, dof = poly.shape
    rows = np.zeros((len(derivatives), n, k, dof))
    for i, d in enumerate(derivatives):
        if d < k:
            rows[i, :, :k - d] = poly[:, d:] * np.array(
                [factorial(p + d) / factorial(p) for p in range(k - d)])[:, None]
    out = np.zeros((len(derivatives), n, dof))
    t = h[:, None]
    for p in range(k - 1, -1, -1):
        out = out * t + rows[:, :, p]
    return list(out)


def _jumps_of(traj: Trajectory, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """:func:`jumps` from the piece start and end values of the derivative."""
    out = np.zeros((max(traj.pieces - 1, 0), traj.dof))
    if traj.pieces < 2:
        return out
    h = traj.breaks[1:] - traj.breaks[:-1]
    real = (h[:-1] > 0) & (h[1:] > 0)
    out[real] = np.abs(starts[1:] - ends[:-1])[real]
    return out


def _jump_tol(measured: Measured, derivative: int) -> np.ndarray:
    """Tolerance for calling a jump real: relative to the derivative's own (exact) scale."""
    return 1e-6 * np.maximum(measured.scale(derivative), 1.0) + 1e-9


def _end_states(traj: Trajectory, start_velocity, end_velocity,
                measured: Measured | None = None):
    """(time, velocity, acceleration, velocity at rest) at each end with a rest state given:
    the right limit at the start (the last piece starting there) and the left limit at the
    end (the last piece)."""
    out = []
    if traj.duration <= 0:
        return out
    measured = measured or Measured(traj)
    first = min(max(int(np.searchsorted(traj.breaks, traj.breaks[0], side="right")) - 1, 0),
                traj.pieces - 1)
    for when, side, v_rest in ((traj.breaks[0], 0, start_velocity),
                               (traj.breaks[-1], 1, end_velocity)):
        if v_rest is not None:
            row = first if side == 0 else traj.pieces - 1
            out.append((when, measured.ends(1)[side][row], measured.ends(2)[side][row],
                        np.asarray(v_rest, dtype=float)))
    return out


def continuity(traj: Trajectory, start_velocity: np.ndarray | None = None,
               end_velocity: np.ndarray | None = None,
               measured: Measured | None = None) -> str:
    """'DISCONTINUOUS', 'C0', 'C1' or 'C2', the class of every joint together.

    Measured at the interior piece boundaries; with ``start_velocity`` / ``end_velocity``
    given, a trajectory whose velocity at an end differs from them (the robot being in that
    state before the start and after the end) is C0 too. End accelerations are not part of
    the request, so they do not count here (the jerk check reports them).
    """
    measured = measured or Measured(traj)
    for d, name in ((0, "DISCONTINUOUS"), (1, "C0"), (2, "C1")):
        if traj.pieces > 1 and np.any(measured.jumps(d) > measured.jump_tol(d)):
            return name
        if d == 1:
            tol = measured.jump_tol(1)
            for _, v, _, v_rest in measured.end_states(start_velocity, end_velocity):
                if np.any(np.abs(v - v_rest) > tol):
                    return name
    return "C2"


def check_limits(traj: Trajectory, limits: Limits, start_velocity: np.ndarray | None = None,
                 end_velocity: np.ndarray | None = None,
                 measured: Measured | None = None) -> list[JointCheck]:
    """Exact check of every joint against its limits.

    A jump of velocity (acceleration) at a boundary makes acceleration and jerk (jerk)
    unbounded there: reported with ``unbounded=True`` and the time of the first such
    boundary. With ``start_velocity`` / ``end_velocity`` given, the robot is taken to be in
    that state (zero acceleration) before the start and after the end, so a trajectory that
    starts or ends with another velocity or a non-zero acceleration is caught too.
    """
    measured = measured or Measured(traj)
    times = [traj.breaks[1:-1]]
    jump_v = [measured.jumps(1)]
    jump_a = [measured.jumps(2)]
    for when, v, a, v_rest in measured.end_states(start_velocity, end_velocity):
        jump_v.append(np.abs(v - v_rest)[None, :])
        jump_a.append(np.abs(a)[None, :])
        times.append(np.array([when], dtype=float))
    jv = np.concatenate(jump_v) > measured.jump_tol(1)
    ja = np.concatenate(jump_a) > measured.jump_tol(2)
    impulses = {2: jv, 3: jv | ja}
    caps = (limits.max_velocity, limits.max_acceleration, limits.max_jerk)
    at_boundary = np.concatenate(times)
    per_quantity = []  # per derivative: (limit, peak, time, unbounded) of every joint
    for d, cap in enumerate(caps, start=1):
        peak, at = measured.peaks(d)
        unbounded = np.zeros(traj.dof, dtype=bool)
        hits = impulses.get(d)
        if hits is not None and hits.shape[0]:
            unbounded = hits.any(axis=0)
            at = np.where(unbounded, at_boundary[np.argmax(hits, axis=0)], at)
        per_quantity.append(list(zip(np.asarray(cap, dtype=float).tolist(), peak.tolist(),
                                     at.tolist(), unbounded.tolist(), strict=True)))
    return [JointCheck(*(LimitCheck(*q[joint]) for q in per_quantity))
            for joint in range(traj.dof)]


def passes_through(traj: Trajectory, times: np.ndarray, positions: np.ndarray,
                   atol: float = 1e-9) -> bool:
    """True when the trajectory is at ``positions`` (n, dof) at ``times`` (n,)."""
    if times is None or len(times) != len(positions):
        return False
    q = traj.evaluate(np.asarray(times, dtype=float))
    scale = max(1.0, float(np.max(np.abs(positions))) if positions.size else 1.0)
    return bool(np.all(np.abs(q - positions) <= atol * scale))
