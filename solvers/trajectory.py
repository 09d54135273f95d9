"""The one trajectory type every method returns.

A :class:`Trajectory` is piecewise in time. On piece ``i`` (``breaks[i] <= t < breaks[i+1]``),
in the local time ``tau = t - breaks[i]``, joint ``j`` moves as

    q_j(tau) = sum_k poly[i, k, j] * tau**k
               + harmonic[i, 0, j] * sin(w * tau) + harmonic[i, 1, j] * cos(w * tau),
    w = harmonic[i, 2, j]

Polynomials cover the lecture's linear, cubic, trapezoidal and parabolic-blend interpolants
(eq. 8-15), Ruckig's jerk-limited profiles (piecewise cubic) and TOPPRA's output composed
exactly with its path (degree 6); the harmonic term covers the sinusoidal interpolant
(eq. 16, ``q = a + b t + c sin(w t)``). Sampling at a controller period, the dense limit
check, the Cartesian check and the wire format all go through :meth:`Trajectory.evaluate`.

Outside ``[0, duration]`` the end points hold: the position is the end position and every
derivative is zero.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import comb, factorial

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """Piecewise polynomial (plus one harmonic per piece and joint) in time.

    Attributes
    ----------
    breaks : ndarray, shape (n + 1,)
        Piece boundaries in s, strictly increasing, ``breaks[0] == 0``.
    poly : ndarray, shape (n, k, dof)
        Coefficients, lowest order first, in the local time of each piece.
    harmonic : ndarray, shape (n, 3, dof), or None
        ``[sine amplitude, cosine amplitude, angular frequency (rad/s)]`` per piece and joint.
    """

    breaks: np.ndarray
    poly: np.ndarray
    harmonic: np.ndarray | None = None

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breaks, dtype=float)
        poly = np.asarray(self.poly, dtype=float)
        if poly.ndim != 3:
            raise ValueError(f"poly must have shape (pieces, order, dof), got {poly.shape}")
        if breaks.shape != (poly.shape[0] + 1,):
            raise ValueError(f"breaks shape {breaks.shape} does not match {poly.shape[0]} pieces")
        if poly.shape[0] < 1:
            raise ValueError("a trajectory needs at least one piece")
        if not (breaks[1:] - breaks[:-1] >= 0.0).all():  # np.diff, without its overhead
            raise ValueError("breaks must be non-decreasing")
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "poly", poly)
        if self.harmonic is not None:
            harmonic = np.asarray(self.harmonic, dtype=float)
            if harmonic.shape != (poly.shape[0], 3, poly.shape[2]):
                raise ValueError(f"harmonic shape {harmonic.shape} does not match {poly.shape}")
            if not np.any(harmonic[:, :2, :]):
                harmonic = None
            object.__setattr__(self, "harmonic", harmonic)

    # ------------------------------------------------------------------ properties
    @property
    def dof(self) -> int:
        return int(self.poly.shape[2])

    @property
    def pieces(self) -> int:
        return int(self.poly.shape[0])

    @property
    def duration(self) -> float:
        return float(self.breaks[-1] - self.breaks[0])

    @property
    def start_time(self) -> float:
        return float(self.breaks[0])

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """Evaluate the ``derivative``-th time derivative at times ``t``.

        Parameters
        ----------
        t : array_like, shape (m,) or scalar, in s
        derivative : 0 (position), 1 (velocity), 2 (acceleration), 3 (jerk), or higher

        Returns
        -------
        ndarray, shape (m, dof) (or (dof,) for a scalar t)
        """
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, dtype=float))
        t0, t1 = self.breaks[0], self.breaks[-1]
        inside = (t >= t0) & (t <= t1)
        tc = np.clip(t, t0, t1)
        idx = np.clip(np.searchsorted(self.breaks, tc, side="right") - 1, 0, self.pieces - 1)
        out = self.piece_values(idx, tc - self.breaks[idx], derivative)
        if derivative > 0:
            out[~inside] = 0.0
        return out[0] if scalar else out

    def piece_values(self, idx: np.ndarray | None, tau: np.ndarray,
                     derivative: int = 0) -> np.ndarray:
        """A derivative of piece ``idx[m]`` at its local time ``tau[m]``, shape (m, dof);
        ``idx`` None: every piece in order (``tau`` one per piece).

        No clamping: the one-sided value at a piece's end is ``tau`` = its length. The
        arithmetic of :meth:`evaluate` (Horner on the differentiated coefficients, then the
        harmonic term: d^n/dtau^n sin(w tau) = w^n sin(w tau + n pi/2), likewise cos).
        """
        coeffs = self.poly if idx is None else self.poly[idx]  # (m, k, dof)
        t = np.asarray(tau, dtype=float)[:, None]
        out = np.zeros((coeffs.shape[0], self.dof))
        for k in range(coeffs.shape[1] - 1, derivative - 1, -1):
            out = out * t + coeffs[:, k, :] * (factorial(k) / factorial(k - derivative))
        if self.harmonic is not None:
            h = self.harmonic if idx is None else self.harmonic[idx]  # (m, 3, dof)
            w = h[:, 2, :]
            phase = w * t + derivative * np.pi / 2.0
            out = out + w**derivative * (h[:, 0, :] * np.sin(phase) + h[:, 1, :] * np.cos(phase))
        return out

    def positions(self, t):
        return self.evaluate(t, 0)

    def velocities(self, t):
        return self.evaluate(t, 1)

    def accelerations(self, t):
        return self.evaluate(t, 2)

    def jerks(self, t):
        return self.evaluate(t, 3)

    def one_sided(self, t: float, derivative: int, side: str) -> np.ndarray:
        """Left (``side="left"``) or right limit of a derivative at an interior time ``t``.

        Used for continuity checks at the piece boundaries.
        """
        i = int(np.searchsorted(self.breaks, t, side="right") - 1)
        i = min(max(i - 1 if side == "left" else i, 0), self.pieces - 1)
        tau = min(max(t, self.breaks[i]), self.breaks[i + 1]) - self.breaks[i]
        return self.piece_values(np.array([i]), np.array([tau]), derivative)[0]

    # ------------------------------------------------------------------ sampling
    def sample_times(self, period: float) -> np.ndarray:
        """Times ``0, T, 2T, ...`` up to the end, the end time itself always included last.

        A last regular sample closer than ``period * 1e-6`` to the end is replaced by the end.
        """
        if not (period > 0.0 and np.isfinite(period)):
            raise ValueError(f"sample period must be positive and finite, got {period}")
        n = int(np.floor(self.duration / period + 1e-9))
        times = self.breaks[0] + period * np.arange(n + 1)
        end = self.breaks[-1]
        if end - times[-1] > period * 1e-6:
            times = np.append(times, end)
        else:
            times[-1] = end
        return times

    # ------------------------------------------------------------------ construction
    def shifted(self, offset: float) -> Trajectory:
        """The same motion, starting ``offset`` s later (breaks shifted)."""
        return Trajectory(self.breaks + offset, self.poly, self.harmonic)

    def with_order(self, order: int) -> Trajectory:
        """The same trajectory with coefficients zero-padded to ``order`` terms."""
        if order < self.poly.shape[1]:
            raise ValueError("cannot reduce the order")
        pad = np.zeros((self.pieces, order - self.poly.shape[1], self.dof))
        return Trajectory(self.breaks, np.concatenate([self.poly, pad], axis=1), self.harmonic)

    @staticmethod
    def concatenate(parts: Sequence[Trajectory]) -> Trajectory:
        """Chain trajectories in time: each part starts where the previous one ends.

        Each part's own time origin is ignored (only its duration counts).
        """
        if not parts:
            raise ValueError("nothing to concatenate")
        order = max(p.poly.shape[1] for p in parts)
        dof = parts[0].dof
        breaks = [np.array([0.0])]
        polys, harmonics = [], []
        t = 0.0
        any_harmonic = any(p.harmonic is not None for p in parts)
        for p in parts:
            if p.dof != dof:
                raise ValueError("parts have different DOF counts")
            p = p.with_order(order)
            breaks.append(t + (p.breaks[1:] - p.breaks[0]))
            t += p.duration
            polys.append(p.poly)
            if any_harmonic:
                harmonics.append(
                    p.harmonic if p.harmonic is not None else np.zeros((p.pieces, 3, dof))
                )
        return Trajectory(
            np.concatenate(breaks),
            np.concatenate(polys),
            np.concatenate(harmonics) if any_harmonic else None,
        )

    @staticmethod
    def stack_joints(parts: Sequence[Trajectory]) -> Trajectory:
        """Combine single-joint (or few-joint) trajectories side by side into one.

        Breakpoints are merged; a part that ends earlier holds its end position afterwards
        (one that starts later holds its start position before). Vectorised through
        :func:`stack_pieces`.
        """
        if not parts:
            raise ValueError("nothing to stack")
        end = max(float(p.breaks[-1]) for p in parts)
        breaks, polys, harmonics = [], [], []
        for p in parts:
            b, poly = p.breaks, p.poly
            harm = p.harmonic if p.harmonic is not None else np.zeros((p.pieces, 3, p.dof))
            if b[0] > 0.0:  # hold the start position from 0
                first = np.zeros((1,) + poly.shape[1:])
                first[0, 0] = p.evaluate(b[:1])[0]
                b = np.concatenate([[0.0], b])
                poly = np.concatenate([first, poly])
                harm = np.concatenate([np.zeros((1, 3, p.dof)), harm])
            if b[-1] < end:  # hold the end position until the end
                last = np.zeros((1,) + poly.shape[1:])
                last[0, 0] = p.evaluate(b[-1:])[0]
                b = np.concatenate([b, [end]])
                poly = np.concatenate([poly, last])
                harm = np.concatenate([harm, np.zeros((1, 3, p.dof))])
            for j in range(p.dof):
                breaks.append(b)
                polys.append(poly[:, :, j])
                harmonics.append(harm[:, :, j] if p.harmonic is not None else None)
        return stack_pieces(breaks, polys, harmonics)

    def reexpand(self, breaks: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients of this trajectory on a finer set of breaks (a superset of its own).

        Returns ``(poly, harmonic)`` with shapes ``(len(breaks)-1, order, dof)`` and
        ``(len(breaks)-1, 3, dof)``. Where the new breaks lie past this trajectory's end, the
        end position holds (before its start, the start position).
        """
        breaks = np.asarray(breaks, dtype=float)
        a = breaks[:-1]
        j = np.clip(np.searchsorted(self.breaks, a + 1e-12, side="right") - 1,
                    0, self.pieces - 1)
        shift = a - self.breaks[j]
        poly = np.zeros((len(a), order, self.dof))
        poly[:, : self.poly.shape[1], :] = shift_coefficients(self.poly[j], shift)
        harm = np.zeros((len(a), 3, self.dof))
        if self.harmonic is not None:
            harm[:] = _shift_harmonic(self.harmonic[j], shift)
        held = (a >= self.breaks[-1] - 1e-12) | (a < self.breaks[0] - 1e-12)
        if np.any(held):
            poly[held] = 0.0
            harm[held] = 0.0
            poly[held, 0, :] = self.evaluate(np.clip(a[held], self.breaks[0], self.breaks[-1]))
        return poly, harm


def merge_breaks(all_breaks: Sequence[np.ndarray], end: float) -> np.ndarray:
    """Sorted union of breaks, values closer than 1e-12 (relative) merged, last == ``end``."""
    b = np.sort(np.concatenate(list(all_breaks) + [np.array([0.0, end])]))
    tol = 1e-12 * max(1.0, abs(end))
    keep = np.concatenate([[True], np.diff(b) > tol])
    b = b[keep]
    if len(b) < 2:
        return np.array([b[0], b[0]])
    b[-1] = end
    if b[-1] - b[-2] <= tol:  # the end merged into the previous break
        b = np.delete(b, -2)
    return b


def shift_coefficients(coeffs: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Coefficients of p(tau + shift) from p(tau), row-wise (binomial re-expansion).

    coeffs (M, k) or (M, k, dof), lowest order first; shift (M,), s, or (M, dof) with
    (M, k, dof) coefficients: one shift per row and joint.
    """
    k = coeffs.shape[1]
    d = shift if np.ndim(shift) == 2 and coeffs.ndim == 3 else np.reshape(
        shift, np.shape(shift) + (1,) * (coeffs.ndim - 2))
    out = np.zeros_like(coeffs)
    for m in range(k):
        for n in range(m, k):
            out[:, m] += comb(n, m) * d ** (n - m) * coeffs[:, n]
    return out


def _shift_harmonic(h: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Harmonic terms ``[s, c, w]`` of h (M, 3, ...) re-expressed in tau + shift (M,):
    sin(w(tau+d)) = sin(w tau) cos(w d) + cos(w tau) sin(w d), and likewise for cos."""
    d = np.reshape(shift, np.shape(shift) + (1,) * (h.ndim - 2))
    s, c, w = h[:, 0], h[:, 1], h[:, 2]
    cd, sd = np.cos(w * d), np.sin(w * d)
    return np.stack([s * cd - c * sd, s * sd + c * cd, w], axis=1)


def stack_pieces(breaks: Sequence[np.ndarray], polys: Sequence[np.ndarray],
                 harmonics: Sequence[np.ndarray | None] | None = None) -> Trajectory:
    """One trajectory from per-joint pieces with their own breaks, without a Python loop
    over pieces (a 512-waypoint, 6-joint trajectory is assembled in milliseconds).

    Parameters
    ----------
    breaks : per joint, ndarray (m_j + 1,), non-decreasing, same first (0) and last value
    polys : per joint, ndarray (m_j, k_j), lowest order first, local time of each piece
    harmonics : per joint, ndarray (m_j, 3) or None

    Returns
    -------
    Trajectory with dof = len(breaks), on the merged breaks, each joint's coefficients
    re-expanded about the start of every merged piece.
    """
    dof = len(breaks)
    harmonics = list(harmonics) if harmonics is not None else [None] * dof
    end = max(float(b[-1]) for b in breaks)
    merged = merge_breaks(breaks, end)
    starts = merged[:-1]
    mids = 0.5 * (merged[:-1] + merged[1:])
    order = max(p.shape[1] for p in polys)
    # per joint, the piece each merged piece lies in and the time from that piece's start;
    # then every joint's coefficients re-expanded in one pass (joints on the last axis)
    gathered = np.zeros((len(starts), order, dof))
    shift = np.empty((len(starts), dof))
    index = []
    for j in range(dof):
        bj, pj = np.asarray(breaks[j], dtype=float), np.asarray(polys[j], dtype=float)
        idx = np.clip(np.searchsorted(bj, mids, side="right") - 1, 0, len(pj) - 1)
        shift[:, j] = starts - bj[idx]
        gathered[:, : pj.shape[1], j] = pj[idx]
        index.append(idx)
    poly = shift_coefficients(gathered, shift)
    harm = None
    if any(h is not None for h in harmonics):
        harm = np.zeros((len(starts), 3, dof))
        for j, hj in enumerate(harmonics):
            if hj is not None:
                harm[:, :, j] = _shift_harmonic(np.asarray(hj, dtype=float)[index[j]],
                                                shift[:, j])
    return Trajectory(merged, poly, harm)


def hold(position: np.ndarray, duration: float = 0.0) -> Trajectory:
    """A trajectory that stays at ``position`` for ``duration`` s (zero allowed)."""
    position = np.asarray(position, dtype=float)
    return Trajectory(np.array([0.0, float(duration)]), position[None, None, :])


def from_hermite(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> Trajectory:
    """Piecewise cubic Hermite through ``positions`` with ``velocities`` at ``times``.

    The cubic of lecture eq. 10 on each segment, from positions and velocities at both ends.
    Shapes: times (n,), positions (n, dof), velocities (n, dof).
    """
    times = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    h = (times[1:] - times[:-1])[:, None]
    dq = q[1:] - q[:-1]
    poly = np.empty((len(dq), 4, q.shape[1]))
    poly[:, 0], poly[:, 1] = q[:-1], v[:-1]
    if (h > 0).all():  # (the usual case: no zero-length segment to keep flat)
        poly[:, 2] = (3.0 * dq / h - 2.0 * v[:-1] - v[1:]) / h
        poly[:, 3] = (-2.0 * dq / h + v[:-1] + v[1:]) / h**2
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            poly[:, 2] = np.where(h > 0, (3.0 * dq / h - 2.0 * v[:-1] - v[1:]) / h, 0.0)
            poly[:, 3] = np.where(h > 0, (-2.0 * dq / h + v[:-1] + v[1:]) / h**2, 0.0)
    return Trajectory(times, poly)
