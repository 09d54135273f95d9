"""Honesty checks run on every returned trajectory.

- the limit check: the exact peak |velocity|, |acceleration|, |jerk| per joint
  (:mod:`solvers.peaks`: at piece ends or real roots of the next derivative, all pieces and
  joints at once), the worst excess, and impulses at discontinuities reported as unbounded
  rather than hidden;
- the continuity class (C0 / C1 / C2) measured at the piece boundaries, and at the two ends
  against the requested start / end velocity;
- whether the trajectory passes through the waypoints at the times it claims.

:class:`Measured` computes the peaks and piece end values of one trajectory once for all of
these; :func:`check_many` checks the trajectories of a Plan's methods together, every
boundary of every one in one pass (:func:`check_limits` and :func:`continuity` are the same
check of one trajectory).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from math import factorial

import numpy as np

from solvers.peaks import joint_peaks_many, joint_peaks_of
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
    """The exact joint peaks and the values at every piece's two ends of one trajectory,
    each computed once and shared by the checks (see :func:`check_many`)."""

    def __init__(self, traj: Trajectory) -> None:
        self.traj = traj
        self._peaks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._ends: dict[int, tuple[np.ndarray, np.ndarray]] = {}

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
        """:func:`jumps` of the trajectory."""
        starts, ends = self.ends(derivative)
        out = np.zeros((max(self.traj.pieces - 1, 0), self.traj.dof))
        if self.traj.pieces < 2:
            return out
        h = self.traj.breaks[1:] - self.traj.breaks[:-1]
        real = (h[:-1] > 0) & (h[1:] > 0)
        out[real] = np.abs(starts[1:] - ends[:-1])[real]
        return out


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


def _fill_ends(measured: Sequence[Measured]) -> None:
    """The position, velocity and acceleration at both ends of every piece, for the
    trajectories without a harmonic term whose ends are not known yet and that are small
    enough for the stacked pass: one :func:`_piece_end_values` pass over the pieces of all
    those of the same order (the values each alone gives)."""
    groups: dict[tuple[int, int], list[Measured]] = {}
    for m in measured:
        traj = m.traj
        if traj.harmonic is None and not m._ends and traj.pieces * traj.dof <= _STACKED_ENDS_CELLS:
            groups.setdefault(traj.poly.shape[1:], []).append(m)
    for todo in groups.values():
        if len(todo) < 2:
            continue
        poly = np.concatenate([m.traj.poly for m in todo])
        h = np.concatenate([m.traj.breaks[1:] - m.traj.breaks[:-1] for m in todo])
        cut = np.cumsum([m.traj.pieces for m in todo])[:-1]
        ends = _piece_end_values(poly, h, (0, 1, 2))
        for d in (0, 1, 2):
            start = _poly_start(poly, d)
            for m, s, e in zip(todo, np.split(start, cut), np.split(ends[d], cut), strict=True):
                m._ends[d] = s, e


def _fill_peaks(measured: Sequence[Measured]) -> None:
    """The exact joint peaks of velocity, acceleration and jerk of the trajectories whose
    peaks are not known yet, found together (:func:`solvers.peaks.joint_peaks_many`)."""
    todo = [m for m in measured if not m._peaks]
    if len(todo) < 2:
        return
    for m, found in zip(todo, joint_peaks_many([m.traj for m in todo], (1, 2, 3)),
                        strict=True):
        m._peaks.update(zip((1, 2, 3), found, strict=True))


@dataclass
class Checked:
    """The limit check and the continuity class of one trajectory (:func:`check_many`)."""

    joint_checks: list[JointCheck]
    continuity: str


def check_many(trajs: Sequence[Trajectory], limits: Limits,
               start_velocity: np.ndarray | None = None,
               end_velocity: np.ndarray | None = None,
               measured: Sequence[Measured | None] | None = None) -> list[Checked]:
    """:func:`check_limits` and :func:`continuity` of several trajectories of the same
    joints, every boundary of every trajectory in one pass. ``measured``: each one's
    :class:`Measured` where known (None: made here).

    Per trajectory: the jumps of position, velocity and acceleration at its interior piece
    boundaries (zero-length pieces skipped), each called real above a tolerance relative to
    the derivative's own exact scale (:func:`_jump_tols`); with ``start_velocity`` /
    ``end_velocity`` given, the robot is in that state (zero acceleration) before the start
    and after the end, so the two ends are boundaries too.
    """
    if not trajs:
        return []
    given = list(measured) if measured is not None else [None] * len(trajs)
    ms = [m if isinstance(m, Measured) and m.traj is t else Measured(t)
          for t, m in zip(trajs, given, strict=True)]
    _fill_ends(ms)
    _fill_peaks(ms)
    count = len(trajs)
    pieces = np.array([t.pieces for t in trajs])
    off = np.concatenate([[0], np.cumsum(pieces)])
    starts = np.stack([np.concatenate([m.ends(d)[0] for m in ms]) for d in (0, 1, 2)])
    ends = np.stack([np.concatenate([m.ends(d)[1] for m in ms]) for d in (0, 1, 2)])
    h = np.concatenate([t.breaks[1:] - t.breaks[:-1] for t in trajs])
    # the jumps at the interior boundaries (N - 1 rows; the row between two trajectories
    # is not a boundary): (3, N - 1, dof)
    real = (h[:-1] > 0) & (h[1:] > 0)
    real[off[1:-1] - 1] = False
    jump = np.where(real[None, :, None], np.abs(starts[:, 1:] - ends[:, :-1]), 0.0)
    owner = np.repeat(np.arange(count), pieces)[:-1]  # the trajectory of each boundary row
    tol = _jump_tols(ms, starts[0], ends[0], off)  # (3, count, dof)
    over = jump > tol[:, owner]  # (3, N - 1, dof)
    # the two ends: the right limit at the start (the last piece starting there), the left
    # limit at the end; only with a rest state given and a positive duration
    first = off[:-1] + np.array([min(max(int(np.searchsorted(t.breaks, t.breaks[0],
                                                                side="right")) - 1, 0),
                                     t.pieces - 1) for t in trajs])
    moving = np.array([t.duration > 0 for t in trajs])
    sides = []  # per end: the velocity and the acceleration excess, (count, dof) each
    for rows, side, v_rest in ((first, 0, start_velocity), (off[1:] - 1, 1, end_velocity)):
        if v_rest is None:
            none = np.zeros((count, trajs[0].dof), bool)
            sides.append((none, none))
            continue
        values = starts if side == 0 else ends
        dv = np.abs(values[1, rows] - np.asarray(v_rest, dtype=float))
        sides.append((moving[:, None] & (dv > tol[1]),
                      moving[:, None] & (np.abs(values[2, rows]) > tol[2])))
    (v_start, a_start), (v_end, a_end) = sides
    # continuity: the first derivative that jumps anywhere (velocity: at the ends too)
    bad = [np.bincount(owner[over[d].any(axis=1)], minlength=count) > 0 for d in (0, 1, 2)]
    bad[1] = bad[1] | v_start.any(axis=1) | v_end.any(axis=1)
    names = np.where(bad[0], "DISCONTINUOUS", np.where(
        bad[1], "C0", np.where(bad[2], "C1", "C2"))).tolist()
    # impulses: a velocity jump makes acceleration and jerk unbounded, an acceleration jump
    # the jerk; reported at the first interior boundary with one, else the start, else the
    # end
    when = np.concatenate([b for t in trajs for b in (t.breaks[1:-1], t.breaks[:1])])
    impulses = {2: (over[1], v_start, v_end),
                3: (over[1] | over[2], v_start | a_start, v_end | a_end)}
    caps = [np.asarray(c, dtype=float).tolist() for c in
            (limits.max_velocity, limits.max_acceleration, limits.max_jerk)]
    per_quantity = []  # per derivative: per trajectory, (peak, time, unbounded) rows
    for d in (1, 2, 3):
        peak = np.stack([m.peaks(d)[0] for m in ms])
        at = np.stack([m.peaks(d)[1] for m in ms])
        unbounded = np.zeros(peak.shape, bool)
        if d in impulses:
            inner, at_start, at_end = impulses[d]
            # per trajectory and joint, the first hit row: the interior rows, the start in
            # the row between trajectories (never a boundary), the end after
            hit = np.concatenate([inner, np.zeros((1, peak.shape[1]), bool)])
            hit[off[1:] - 1] = at_start
            index = np.where(hit, np.arange(len(hit))[:, None], len(hit))
            earliest = np.minimum.reduceat(index, off[:-1], axis=0)
            found = earliest < len(hit)
            unbounded = found | at_end
            end_time = np.array([t.breaks[-1] for t in trajs])[:, None]
            at = np.where(found, when[np.minimum(earliest, len(hit) - 1)],
                          np.where(at_end, end_time, at))
        per_quantity.append((peak.tolist(), at.tolist(), unbounded.tolist()))
    out = []
    for i in range(count):
        joints = [JointCheck(*(LimitCheck(cap[j], peak[i][j], at[i][j], unb[i][j])
                               for cap, (peak, at, unb) in zip(caps, per_quantity,
                                                                strict=True)))
                  for j in range(trajs[i].dof)]
        out.append(Checked(joints, names[i]))
    return out


def _jump_tols(ms: Sequence[Measured], start_pos: np.ndarray, end_pos: np.ndarray,
               off: np.ndarray) -> np.ndarray:
    """Per derivative (position, velocity, acceleration), trajectory and joint, the size of
    a jump called real: relative to the derivative's own exact scale, its peak (positions:
    the largest value at a piece end, enough for a tolerance). (3, trajectories, dof)."""
    scale = np.stack([
        np.maximum.reduceat(np.maximum(np.abs(start_pos), np.abs(end_pos)), off[:-1], axis=0),
        np.stack([m.peaks(1)[0] for m in ms]), np.stack([m.peaks(2)[0] for m in ms])])
    return 1e-6 * np.maximum(scale, 1.0) + 1e-9


def continuity(traj: Trajectory, start_velocity: np.ndarray | None = None,
               end_velocity: np.ndarray | None = None,
               measured: Measured | None = None) -> str:
    """'DISCONTINUOUS', 'C0', 'C1' or 'C2', the class of every joint together.

    Measured at the interior piece boundaries; with ``start_velocity`` / ``end_velocity``
    given, a trajectory whose velocity at an end differs from them (the robot being in that
    state before the start and after the end) is C0 too. End accelerations are not part of
    the request, so they do not count here (the jerk check reports them).
    """
    return check_many([traj], _UNLIMITED(traj.dof), start_velocity, end_velocity,
                      [measured])[0].continuity


def _UNLIMITED(dof: int) -> Limits:  # noqa: N802 - a constant per joint count
    return Limits(np.full(dof, np.inf), np.full(dof, np.inf), np.full(dof, np.inf))


def check_limits(traj: Trajectory, limits: Limits, start_velocity: np.ndarray | None = None,
                 end_velocity: np.ndarray | None = None,
                 measured: Measured | None = None) -> list[JointCheck]:
    """Exact check of every joint against its limits.

    A jump of velocity (acceleration) at a boundary makes acceleration and jerk (jerk)
    unbounded there: reported with ``unbounded=True`` and the time of the first such
    interior boundary, else of the start, else of the end. With ``start_velocity`` /
    ``end_velocity`` given, the robot is taken to be in that state (zero acceleration)
    before the start and after the end, so a trajectory that starts or ends with another
    velocity or a non-zero acceleration is caught too.
    """
    return check_many([traj], limits, start_velocity, end_velocity, [measured])[0].joint_checks


def passes_through(traj: Trajectory, times: np.ndarray, positions: np.ndarray,
                   atol: float = 1e-9) -> bool:
    """True when the trajectory is at ``positions`` (n, dof) at ``times`` (n,)."""
    if times is None or len(times) != len(positions):
        return False
    q = traj.evaluate(np.asarray(times, dtype=float))
    scale = max(1.0, float(np.abs(positions).max()) if positions.size else 1.0)
    return bool((np.abs(q - positions) <= atol * scale).all())
