"""Exact extrema of a :class:`~solvers.trajectory.Trajectory`, all pieces and joints at once.

Every piece is a polynomial plus at most one harmonic term, so the peak of |a derivative|
on a piece lies at one of its ends or at a real root of the next derivative inside it. The
roots come from closed forms up to degree 2 and batched companion-matrix eigenvalues above
(toppra's degree-6 pieces: velocity peaks need the roots of a quartic); the cycloid's
harmonic term (on an at most linear polynomial) has them in closed form; a harmonic term on
a non-linear polynomial gets a bracketed search. For the peak of a joint over the whole
trajectory, pieces whose Bernstein bound (an upper bound of the piece, convex hull
property) cannot reach the joint's largest end value are not searched: the result is the
same, the work a fraction.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb, factorial

import numpy as np

from solvers.trajectory import Trajectory

#: harmonic pieces on a non-linear polynomial: derivative samples per half-period
_HARMONIC_SAMPLES = 16

_QUARTER_TURN = ((1, 0), (0, 1), (-1, 0), (0, -1))  # (cos, sin) of d pi / 2


def _cells(traj: Trajectory, derivative: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The ``derivative``-th derivative of every (piece, joint) cell, cell m = piece * dof +
    joint, in the piece's unit time x = tau / h: polynomial coefficients (M, k') lowest
    order first (values unchanged; d/dx = h d/dtau), h (M,), and the harmonic term as
    ``[S, C, theta]`` (M, 3) with f(x) += S sin(theta x) + C cos(theta x), theta = w h >= 0
    (None when there is none; a zero frequency is folded into the constant)."""
    n, k, dof = traj.poly.shape
    c = np.moveaxis(traj.poly, 2, 1).reshape(n * dof, k)
    h = np.repeat(np.diff(traj.breaks), dof)
    if derivative >= k:
        f = np.zeros((n * dof, 1))
    else:
        i = np.arange(k - derivative)
        fac = np.array([factorial(j + derivative) / factorial(j) for j in i])
        f = c[:, derivative:] * fac * h[:, None] ** i
    if traj.harmonic is None:
        return f, h, None
    hm = np.moveaxis(traj.harmonic, 2, 1).reshape(n * dof, 3)
    s, co, w = hm[:, 0], hm[:, 1], hm[:, 2]
    s = np.where(w < 0.0, -s, s)
    w = np.abs(w)
    cq, sq = _QUARTER_TURN[derivative % 4]
    wd = w**derivative
    big_s, big_c = wd * (s * cq - co * sq), wd * (s * sq + co * cq)
    still = w == 0.0
    f = f.copy()
    f[still, 0] += big_c[still]
    big_s, big_c = np.where(still, 0.0, big_s), np.where(still, 0.0, big_c)
    return f, h, np.stack([big_s, big_c, w * h], axis=1)


def _horner(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Polynomials c (M, k) (lowest order first) at x (M, C)."""
    out = np.zeros_like(x)
    for i in range(c.shape[1] - 1, -1, -1):
        out = out * x + c[:, i:i + 1]
    return out


@lru_cache(maxsize=16)
def _bernstein(k: int) -> np.ndarray:
    """B (k, k): power coefficients on [0, 1] @ B = Bernstein coefficients."""
    p = k - 1
    return np.array([[comb(j, i) / comb(p, i) if i <= j else 0.0 for j in range(k)]
                     for i in range(k)])


def real_roots(g: np.ndarray) -> np.ndarray:
    """Real parts of the roots of the polynomials g (M, k) (lowest order first), NaN-padded,
    shape (M, k - 1). Highest coefficients below 1e-14 of a row's largest are dropped (their
    roots lie far away); closed forms up to degree 2, batched companion-matrix eigenvalues
    above. A complex pair gives its real part: evaluating there never raises a maximum, and
    a near-double real root is not lost."""
    m, k = g.shape
    out = np.full((m, max(k - 1, 0)), np.nan)
    if k < 2 or m == 0:
        return out
    big = np.abs(g) > 1e-14 * np.max(np.abs(g), axis=1, keepdims=True)
    deg = np.where(big.any(axis=1), k - 1 - np.argmax(big[:, ::-1], axis=1), 0)
    one = deg == 1
    out[one, 0] = -g[one, 0] / g[one, 1]
    two = deg == 2
    if two.any():
        a, b, c = g[two, 2], g[two, 1], g[two, 0]
        disc = b * b - 4.0 * a * c
        real = disc >= 0.0
        half = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = np.where(real, half / a, -b / (2.0 * a))
            r2 = np.where(real & (half != 0.0), c / half, r1)
        out[two, 0], out[two, 1] = r1, r2
    for d in range(3, k):
        rows = np.flatnonzero(deg == d)
        if len(rows):
            comp = np.zeros((len(rows), d, d))
            comp[:, 1:, :-1] = np.eye(d - 1)
            comp[:, :, -1] = -g[rows, :d] / g[rows, d:d + 1]
            out[rows, :d] = np.linalg.eigvals(comp).real
    return out


def _best(values: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = np.argmax(values, axis=1)
    r = np.arange(len(k))
    return values[r, k], x[r, k]


def _poly_peaks(f: np.ndarray, floor: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Max |f| on [0, 1] of the polynomials f (M, k) and where (x): the ends and the real
    roots of f' inside. With ``floor`` (M,), a cell whose Bernstein bound (an upper bound
    of |f| on [0, 1]) does not exceed it is not searched (its end value is kept)."""
    m, k = f.shape
    x_end = np.stack([np.zeros(m), np.ones(m)], axis=1)
    peak, at = _best(np.stack([np.abs(f[:, 0]), np.abs(f.sum(axis=1))], axis=1), x_end)
    if k < 3:
        return peak, at
    rows = np.arange(m)
    if floor is not None:
        bound = np.max(np.abs(f @ _bernstein(k)), axis=1)
        rows = np.flatnonzero(bound > np.maximum(floor, peak))
    if len(rows):
        fr = f[rows]
        x = real_roots(fr[:, 1:] * np.arange(1, k))
        inside = (x > 0.0) & (x < 1.0)
        x = np.where(inside, x, 0.0)
        v, xv = _best(np.where(inside, np.abs(_horner(fr, x)), -1.0), x)
        better = v > peak[rows]
        peak[rows[better]], at[rows[better]] = v[better], xv[better]
    return peak, at


def _harmonic_peaks(f: np.ndarray, harm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max |f(x) + S sin(theta x) + C cos(theta x)| on [0, 1] and where, for cells with a
    harmonic term. The derivative is f'(x) + theta (S cos - C sin)(theta x): where f' is
    zero (the cycloid: f at most linear) its roots are theta x = atan2(S, C) + j pi;
    otherwise a bracketed search: sign changes on a uniform sample (16 points per
    half-period and per polynomial degree at least), each bisected to rounding."""
    m, k = f.shape
    s, c, theta = harm[:, 0], harm[:, 1], harm[:, 2]
    df = f[:, 1:] * np.arange(1, k) if k > 1 else np.zeros((m, 1))

    def part(rows: np.ndarray, x: np.ndarray, poly: np.ndarray, sign: float) -> np.ndarray:
        th = theta[rows, None] * x
        if sign > 0:  # the function
            return _horner(poly[rows], x) + s[rows, None] * np.sin(th) \
                + c[rows, None] * np.cos(th)
        return _horner(poly[rows], x) + theta[rows, None] * (
            s[rows, None] * np.cos(th) - c[rows, None] * np.sin(th))

    cand = [np.zeros((m, 1)), np.ones((m, 1))]
    pure = ~np.any(df != 0.0, axis=1)
    if pure.any():
        phi = np.arctan2(s[pure], c[pure])
        j0 = np.ceil(-phi / np.pi)
        count = max(int(np.max(np.floor((theta[pure] - phi) / np.pi) - j0)) + 1, 0)
        xs = np.full((m, count), np.nan)
        if count:
            with np.errstate(divide="ignore", invalid="ignore"):
                xs[pure] = (phi[:, None] + (j0[:, None] + np.arange(count)) * np.pi) \
                    / theta[pure, None]
        cand.append(xs)
    rows = np.flatnonzero(~pure)
    if len(rows):
        n = int(min(4096, _HARMONIC_SAMPLES * max(k, int(np.ceil(np.max(theta[rows]) / np.pi)))))
        grid = np.broadcast_to(np.linspace(0.0, 1.0, n + 1), (len(rows), n + 1))
        g = part(rows, grid, df, -1.0)
        ri, ci = np.nonzero(np.sign(g[:, :-1]) * np.sign(g[:, 1:]) < 0)
        lo, hi, glo = grid[ri, ci], grid[ri, ci + 1], g[ri, ci]
        who = rows[ri]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            gm = part(who, mid[:, None], df, -1.0)[:, 0]
            same = np.sign(gm) == np.sign(glo)
            lo, glo, hi = np.where(same, mid, lo), np.where(same, gm, glo), \
                np.where(same, hi, mid)
        xs = np.full((m, n + 1), np.nan)
        xs[rows] = grid  # the samples themselves (lower bounds, never above the peak)
        width = int(np.bincount(who, minlength=m).max(initial=0))
        roots = np.full((m, width), np.nan)
        if width:
            rank = np.arange(len(who)) - np.searchsorted(who, who)  # who is sorted
            roots[who, rank] = 0.5 * (lo + hi)
        cand += [xs, roots]
    x = np.concatenate(cand, axis=1)
    inside = np.isfinite(x) & (x >= 0.0) & (x <= 1.0)
    x = np.where(inside, x, 0.0)
    return _best(np.where(inside, np.abs(part(np.arange(m), x, f, 1.0)), -1.0), x)


def _cell_peaks(traj: Trajectory, derivative: int, per_joint: bool
                ) -> tuple[np.ndarray, np.ndarray]:
    """Peak |derivative| per cell (pieces, dof) and its time. ``per_joint``: only the joint
    maxima need be exact (pieces that cannot reach them keep their end values)."""
    f, h, harm = _cells(traj, derivative)
    n, dof = traj.pieces, traj.dof
    has_h = np.zeros(len(h), dtype=bool) if harm is None else (harm[:, 0] != 0) | (harm[:, 1] != 0)
    peak = np.zeros(len(h))
    x = np.zeros(len(h))
    plain = np.flatnonzero(~has_h)
    floor = None
    if per_joint:
        ends = np.maximum(np.abs(f[:, 0]), np.abs(f.sum(axis=1)))
        if harm is not None:
            ends = np.where(has_h, np.maximum(
                np.abs(f[:, 0] + harm[:, 1]),
                np.abs(f.sum(axis=1) + harm[:, 0] * np.sin(harm[:, 2])
                       + harm[:, 1] * np.cos(harm[:, 2]))), ends)
        floor = np.tile(ends.reshape(n, dof).max(axis=0), n)[plain]
    peak[plain], x[plain] = _poly_peaks(f[plain], floor)
    if has_h.any():
        peak[has_h], x[has_h] = _harmonic_peaks(f[has_h], harm[has_h])
    times = np.repeat(traj.breaks[:-1], dof) + x * h
    return peak.reshape(n, dof), times.reshape(n, dof)


def piece_peaks(traj: Trajectory, derivative: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact peak |d^derivative q / dt^derivative| on every piece, per joint, and its time.
    Shapes (pieces, dof) x2."""
    return _cell_peaks(traj, derivative, per_joint=False)


def joint_peaks(traj: Trajectory, derivative: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact peak |d^derivative q / dt^derivative| per joint over the whole trajectory, and
    its time. Shapes (dof,) x2."""
    vals, times = _cell_peaks(traj, derivative, per_joint=True)
    k = np.argmax(vals, axis=0)
    j = np.arange(traj.dof)
    return vals[k, j], times[k, j]
