"""Exact extrema of a :class:`~solvers.trajectory.Trajectory`, all pieces and joints at once.

Every piece is a polynomial plus at most one harmonic term, so the peak of |a derivative|
on a piece lies at one of its ends or at a real root of the next derivative inside it. The
roots come from closed forms up to degree 2 and batched companion-matrix eigenvalues above
(toppra's degree-6 pieces: velocity peaks need the roots of a quartic); the cycloid's
harmonic term (on an at most linear polynomial) has them in closed form; a harmonic term on
a non-linear polynomial gets a bracketed search (both in :mod:`solvers.harmonic_peaks`).
For the peak of a joint over the whole trajectory, pieces whose Bernstein bound (an upper
bound of the piece, convex hull property) cannot reach the joint's largest end value are not
searched: the result is the same, the work a fraction.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb, factorial

import numpy as np

from solvers.harmonic_peaks import harmonic_peaks, pure, pure_harmonic_peaks
from solvers.trajectory import Trajectory

_QUARTER_TURN = ((1, 0), (0, 1), (-1, 0), (0, -1))  # (cos, sin) of d pi / 2


class _Powers:
    """What every derivative's cells of one trajectory share: the coefficients (k, M) with
    one contiguous row per power, h (M,) and its powers h^i (k, M), and the harmonic
    term's amplitudes and frequency, built once."""

    def __init__(self, traj: Trajectory) -> None:
        n, k, dof = traj.poly.shape
        self.traj = traj
        b = traj.breaks
        self.h = np.repeat(b[1:] - b[:-1], dof)
        self.coeffs = traj.poly.transpose(1, 0, 2).reshape(k, n * dof)
        self.h_pow = np.empty((k, n * dof))
        self.h_pow[0] = 1.0
        for i in range(1, k):  # h^i by repeated products
            self.h_pow[i] = self.h_pow[i - 1] * self.h
        self.harmonic = None  # (S, C, w) per cell, w >= 0 (the sign folded into S)
        if traj.harmonic is not None:
            hm = np.moveaxis(traj.harmonic, 2, 1).reshape(n * dof, 3)
            s, w = hm[:, 0], hm[:, 2]
            self.harmonic = np.where(w < 0.0, -s, s), hm[:, 1], np.abs(w)


def _cells(traj: Trajectory, derivative: int, powers: _Powers | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The ``derivative``-th derivative of every (piece, joint) cell, cell m = piece * dof +
    joint, in the piece's unit time x = tau / h: polynomial coefficients (k', M), lowest
    order first, one contiguous row per power (values unchanged; d/dx = h d/dtau), h (M,),
    and the harmonic term as ``[S, C, theta]`` (M, 3) with f(x) += S sin(theta x) +
    C cos(theta x), theta = w h >= 0 (None when there is none; a zero frequency is folded
    into the constant). ``powers``: the trajectory's shared :class:`_Powers`."""
    n, k, dof = traj.poly.shape
    powers = powers or _Powers(traj)
    h = powers.h
    if derivative >= k:
        f = np.zeros((1, n * dof))
    else:
        f = powers.coeffs[derivative:] * _falling(k, derivative) * powers.h_pow[:k - derivative]
    if traj.harmonic is None:
        return f, h, None
    s, co, w = powers.harmonic
    cq, sq = _QUARTER_TURN[derivative % 4]
    wd = w**derivative
    big_s, big_c = wd * (s * cq - co * sq), wd * (s * sq + co * cq)
    still = w == 0.0
    f[0] = f[0] + np.where(still, big_c, 0.0)
    big_s, big_c = np.where(still, 0.0, big_s), np.where(still, 0.0, big_c)
    return f, h, np.stack([big_s, big_c, w * h], axis=1)


@lru_cache(maxsize=64)
def _falling(k: int, derivative: int) -> np.ndarray:
    """(i + derivative)! / i! for the powers i < k - derivative, a column (k - derivative, 1):
    what differentiating ``derivative`` times multiplies each coefficient by."""
    out = np.array([factorial(i + derivative) / factorial(i) for i in range(k - derivative)])
    out.flags.writeable = False
    return out[:, None]


def _horner_rows(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Polynomials c (k, M) (lowest order first) at x (..., M)."""
    out = np.zeros_like(x)
    for i in range(c.shape[0] - 1, -1, -1):
        out = out * x + c[i]
    return out


@lru_cache(maxsize=16)
def _bernstein(k: int) -> np.ndarray:
    """B (k, k): Bernstein coefficients = B @ power coefficients (rows), on [0, 1]."""
    p = k - 1
    return np.array([[comb(j, i) / comb(p, i) if i <= j else 0.0 for i in range(k)]
                     for j in range(k)])


def real_roots(g: np.ndarray) -> np.ndarray:
    """Real parts of the roots of the polynomials g (M, k) (lowest order first), NaN-padded,
    shape (M, k - 1); see :func:`_roots`."""
    return _roots(np.ascontiguousarray(np.asarray(g, dtype=float).T)).T


def _roots(g: np.ndarray) -> np.ndarray:
    """Real parts of the roots of the polynomials g (k, M) (rows: powers), NaN-padded, shape
    (k - 1, M). Highest coefficients below 1e-14 of a column's largest are dropped (their
    roots lie far away); closed forms up to degree 2, batched companion-matrix eigenvalues
    above. A complex pair gives its real part: evaluating there never raises a maximum, and
    a near-double real root is not lost."""
    k, m = g.shape
    if k == 2:  # linear: the closed form of the general case below, directly
        mag = np.abs(g)
        one = mag[1] > 1e-14 * np.maximum(mag[0], mag[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(one, -g[0] / g[1], np.nan)[None, :]
    out = np.full((max(k - 1, 0), m), np.nan)
    if k < 2 or m == 0:
        return out
    big = np.abs(g) > 1e-14 * np.abs(g).max(axis=0)
    deg = np.where(big.any(axis=0), k - 1 - np.argmax(big[::-1], axis=0), 0)
    one = deg == 1
    with np.errstate(divide="ignore", invalid="ignore"):
        out[0] = np.where(one, -g[0] / g[1], np.nan)
    two = np.flatnonzero(deg == 2)
    if len(two):
        a, b, c = g[2, two], g[1, two], g[0, two]
        disc = b * b - 4.0 * a * c
        real = disc >= 0.0
        half = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = np.where(real, half / a, -b / (2.0 * a))
            r2 = np.where(real & (half != 0.0), c / half, r1)
        out[0, two], out[1, two] = r1, r2
    for d in range(3, k):
        cols = np.flatnonzero(deg == d)
        if len(cols):
            comp = np.zeros((len(cols), d, d))
            comp[:, 1:, :-1] = np.eye(d - 1)
            comp[:, :, -1] = -(g[:d, cols] / g[d, cols]).T
            out[:d, cols] = np.linalg.eigvals(comp).real.T
    return out


def _poly_peaks_many(fs: list[np.ndarray], floors: list[np.ndarray | None]
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Max |f| on [0, 1] of the polynomials f (k, M) (rows: powers) and where (x), for
    several groups of cells (e.g. the velocity, acceleration and jerk of one trajectory):
    the ends and the real roots of f' inside, one root search for all. With a group's
    ``floor`` (M,), a cell whose Bernstein bound (an upper bound of |f| on [0, 1]) does not
    exceed it is not searched (its end value is kept); each group's cells to search are
    chosen on the group's own degree, then zero-padded to the largest degree searched (a
    zero leading coefficient is dropped by :func:`_roots` and adds nothing in Horner's
    scheme, so every value is the one the group alone gives; a single group is searched as
    it is)."""
    out, searched = [], []
    for f, floor in zip(fs, floors, strict=True):
        start, end = np.abs(f[0]), np.abs(f.sum(axis=0))
        peak = np.maximum(start, end)
        at = (end > start).astype(float)
        out.append((peak, at))
        if f.shape[0] < 3:
            continue  # at most linear: the peak is at an end
        if floor is None:
            cols = None  # every cell
        else:
            bound = np.abs(_bernstein(f.shape[0]) @ f).max(axis=0)
            cols = np.flatnonzero(bound > np.maximum(floor, peak))
            if len(cols) == 0:
                continue
        searched.append((peak, at, f if cols is None else f[:, cols], cols))
    if not searched:
        return out
    if len(searched) == 1:
        f = searched[0][2]
    else:
        k = max(g.shape[0] for _, _, g, _ in searched)
        f = np.concatenate([g if g.shape[0] == k else np.concatenate(
            [g, np.zeros((k - g.shape[0], g.shape[1]))]) for _, _, g, _ in searched], axis=1)
    k = f.shape[0]
    x = _roots(f[1:] * np.arange(1, k)[:, None])
    if k == 3:  # one candidate per cell
        inside = (x[0] > 0.0) & (x[0] < 1.0)
        where = np.where(inside, x[0], 0.0)
        best = np.where(inside, np.abs(_horner_rows(f, where)), -1.0)
    else:
        best, where = np.full(f.shape[1], -1.0), np.zeros(f.shape[1])
        for r in x:  # at most k - 2 candidates per cell
            inside = (r > 0.0) & (r < 1.0)
            r = np.where(inside, r, 0.0)
            v = np.where(inside, np.abs(_horner_rows(f, r)), -1.0)
            better = v > best
            best, where = np.where(better, v, best), np.where(better, r, where)
    at_col = 0
    for peak, at, g, cols in searched:
        m = g.shape[1]
        b, w = best[at_col:at_col + m], where[at_col:at_col + m]
        at_col += m
        if cols is None:
            better = b > peak
            peak[better], at[better] = b[better], w[better]
        else:
            better = b > peak[cols]
            peak[cols[better]], at[cols[better]] = b[better], w[better]
    return out


def _floor(f: np.ndarray, harm: np.ndarray | None, has_h: np.ndarray | None, n: int,
           dof: int) -> np.ndarray:
    """Per cell, its joint's largest |value| at a piece end (what a piece must exceed to
    matter for the joint's peak)."""
    ends = np.maximum(np.abs(f[0]), np.abs(f.sum(axis=0)))
    if has_h is not None:
        ends = np.where(has_h, np.maximum(
            np.abs(f[0] + harm[:, 1]),
            np.abs(f.sum(axis=0) + harm[:, 0] * np.sin(harm[:, 2])
                   + harm[:, 1] * np.cos(harm[:, 2]))), ends)
    return (ends.reshape(n, dof).max(axis=0) + np.zeros((n, 1))).reshape(-1)  # (>= +0)


def _cell_peaks(traj: Trajectory, derivatives: tuple[int, ...], per_joint: bool
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Peak |derivative| per cell (pieces, dof) and its time, for each of ``derivatives``.
    ``per_joint``: only the joint maxima need be exact (pieces that cannot reach them keep
    their end values). See :func:`_cell_peaks_many`."""
    return _cell_peaks_many([traj], derivatives, per_joint)[0]


def _cell_peaks_many(trajs: list[Trajectory], derivatives: tuple[int, ...], per_joint: bool
                     ) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """:func:`_cell_peaks` of several trajectories, found together: one root search serves
    the polynomial cells of every derivative of every trajectory (each group's cells chosen
    on its own, see :func:`_poly_peaks_many`), one closed form the harmonic cells with a
    constant polynomial part (the cycloid's); the values each trajectory alone gives."""
    plain: list[tuple[int, int, np.ndarray | None, np.ndarray, np.ndarray | None]] = []
    flat_cells: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
    found_all: list[list] = []  # per trajectory, (peak, x) per derivative
    steps: list[np.ndarray] = []
    for t, traj in enumerate(trajs):
        n, dof = traj.pieces, traj.dof
        powers = _Powers(traj)
        cells = [_cells(traj, d, powers) for d in derivatives]
        h = cells[0][1]
        steps.append(h)
        found: list = [None] * len(cells)  # filled group by group
        found_all.append(found)
        for i, (f, _, harm) in enumerate(cells):
            has_h = None
            if harm is not None:
                has_h = (harm[:, 0] != 0) | (harm[:, 1] != 0)
                if not has_h.any():
                    has_h = None
            # (a floor only where a search can follow: at most linear, the ends are the peak)
            floor = _floor(f, harm, has_h, n, dof) if per_joint and len(f) >= 3 else None
            if has_h is None:
                plain.append((t, i, None, f, floor))
                continue
            found[i] = np.zeros(len(h)), np.zeros(len(h))
            cols = np.flatnonzero(~has_h)
            plain.append((t, i, cols, f[:, cols], None if floor is None else floor[cols]))
            which = np.flatnonzero(has_h)
            f_h, harm_h = np.ascontiguousarray(f[:, which].T), harm[which]
            flat = pure(f_h)
            rest = np.flatnonzero(~flat)
            if len(rest):  # a bracketed search, on this derivative's cells alone
                peak, x = found[i]
                peak[which[rest]], x[which[rest]] = harmonic_peaks(f_h[rest], harm_h[rest])
            if flat.any():
                flat_cells.append((t, i, which[flat], f_h[flat], harm_h[flat]))
    for (t, i, cols, _, _), got in zip(plain, _poly_peaks_many([g[3] for g in plain],
                                                               [g[4] for g in plain]),
                                       strict=True):
        if cols is None:
            found_all[t][i] = got
        else:
            found_all[t][i][0][cols], found_all[t][i][1][cols] = got
    if flat_cells:
        k = max(g[3].shape[1] for g in flat_cells)
        peak, x = pure_harmonic_peaks(
            np.concatenate([g[3] if g[3].shape[1] == k else np.concatenate(
                [g[3], np.zeros((len(g[3]), k - g[3].shape[1]))], axis=1) for g in flat_cells]),
            np.concatenate([g[4] for g in flat_cells]))
        at = 0
        for t, i, which, _, _ in flat_cells:
            found_all[t][i][0][which] = peak[at:at + len(which)]
            found_all[t][i][1][which] = x[at:at + len(which)]
            at += len(which)
    out = []
    for traj, found, h in zip(trajs, found_all, steps, strict=True):
        n, dof = traj.pieces, traj.dof
        starts = np.repeat(traj.breaks[:-1], dof)
        out.append([(peak.reshape(n, dof), (starts + x * h).reshape(n, dof))
                    for peak, x in found])
    return out


def piece_peaks(traj: Trajectory, derivative: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact peak |d^derivative q / dt^derivative| on every piece, per joint, and its time.
    Shapes (pieces, dof) x2."""
    return _cell_peaks(traj, (derivative,), per_joint=False)[0]


def piece_peaks_of(traj: Trajectory, derivatives: tuple[int, ...]
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`piece_peaks` of each of ``derivatives``, found together."""
    return _cell_peaks(traj, tuple(derivatives), per_joint=False)


def joint_peaks(traj: Trajectory, derivative: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact peak |d^derivative q / dt^derivative| per joint over the whole trajectory, and
    its time. Shapes (dof,) x2."""
    return joint_peaks_of(traj, (derivative,))[0]


def joint_peaks_of(traj: Trajectory, derivatives: tuple[int, ...]
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`joint_peaks` of each of ``derivatives``, found together."""
    return joint_peaks_many([traj], derivatives)[0]


def joint_peaks_many(trajs: list[Trajectory], derivatives: tuple[int, ...]
                     ) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """:func:`joint_peaks_of` of several trajectories, found together (one root search)."""
    out = []
    for traj, cells in zip(trajs, _cell_peaks_many(trajs, tuple(derivatives), per_joint=True),
                           strict=True):
        j = np.arange(traj.dof)
        found = []
        for vals, times in cells:
            k = np.argmax(vals, axis=0)
            found.append((vals[k, j], times[k, j]))
        out.append(found)
    return out
