"""Exact extrema of pieces with a harmonic term: f(x) + S sin(theta x) + C cos(theta x) on
the unit piece x in [0, 1] (f a polynomial, the cell layout of :mod:`solvers.peaks`).

Where f is at most linear (the cycloid of eq. 16 and its derivatives: the derivative's
polynomial part is constant) the critical points are theta x = atan2(S, C) + j pi in closed
form; otherwise a bracketed search finds them (sign changes of the derivative on a uniform
sample, each bisected to rounding).
"""

from __future__ import annotations

import numpy as np

#: harmonic pieces on a non-linear polynomial: derivative samples per half-period
_HARMONIC_SAMPLES = 16


def _horner(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Polynomials c (M, k) (lowest order first) at x (M, C)."""
    out = np.zeros_like(x)
    for i in range(c.shape[1] - 1, -1, -1):
        out = out * x + c[:, i:i + 1]
    return out


def _best(values: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = np.argmax(values, axis=1)
    r = np.arange(len(k))
    return values[r, k], x[r, k]


def _parts(f: np.ndarray, harm: np.ndarray):
    """The evaluation helpers of :func:`harmonic_peaks` for cells f (M, k), harm (M, 3):
    ``part(rows, x, poly, sign)`` (the function, sign > 0, or its derivative with the
    polynomial ``poly``) and ``best(rows, x)`` (the largest |value| over the candidates x
    and both ends, and where)."""
    s, c, theta = harm[:, 0], harm[:, 1], harm[:, 2]

    def part(rows: np.ndarray, x: np.ndarray, poly: np.ndarray, sign: float) -> np.ndarray:
        th = theta[rows, None] * x
        if sign > 0:  # the function
            return _horner(poly[rows], x) + s[rows, None] * np.sin(th) \
                + c[rows, None] * np.cos(th)
        return _horner(poly[rows], x) + theta[rows, None] * (
            s[rows, None] * np.cos(th) - c[rows, None] * np.sin(th))

    def best(rows: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The largest |value| of cells ``rows`` over their candidates x (and both ends)."""
        x = np.concatenate([np.zeros((len(rows), 1)), np.ones((len(rows), 1)), x], axis=1)
        inside = np.isfinite(x) & (x >= 0.0) & (x <= 1.0)
        x = np.where(inside, x, 0.0)
        return _best(np.where(inside, np.abs(part(rows, x, f, 1.0)), -1.0), x)

    return part, best


def pure(f: np.ndarray) -> np.ndarray:
    """Cells f (M, k) whose polynomial part is at most a constant (f' = 0)."""
    return ~np.any(f[:, 1:] != 0.0, axis=1) if f.shape[1] > 1 else np.ones(len(f), bool)


def pure_harmonic_peaks(f: np.ndarray, harm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`harmonic_peaks` of cells whose polynomial part is constant (the cycloid's
    derivatives): the critical points theta x = atan2(S, C) + j pi in closed form. Cells
    may be stacked from several derivatives, f zero-padded to a common length (Horner's
    scheme gives the same values; a cell's candidates past its own count lie beyond 1)."""
    s, c, theta = harm[:, 0], harm[:, 1], harm[:, 2]
    rows = np.arange(len(f))
    phi = np.arctan2(s, c)
    j0 = np.ceil(-phi / np.pi)
    count = max(int(np.max(np.floor((theta - phi) / np.pi) - j0)) + 1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = (phi[:, None] + (j0[:, None] + np.arange(count)) * np.pi) / theta[:, None]
    return _parts(f, harm)[1](rows, xs)


def harmonic_peaks(f: np.ndarray, harm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max |f(x) + S sin(theta x) + C cos(theta x)| on [0, 1] and where, for cells with a
    harmonic term. The derivative is f'(x) + theta (S cos - C sin)(theta x): where f' is
    zero (the cycloid: f at most linear) its roots are theta x = atan2(S, C) + j pi
    (:func:`pure_harmonic_peaks`); otherwise a bracketed search: sign changes on a uniform
    sample (16 points per half-period and per polynomial degree at least), each bisected to
    rounding."""
    m, k = f.shape
    theta = harm[:, 2]
    df = f[:, 1:] * np.arange(1, k) if k > 1 else np.zeros((m, 1))
    part, best = _parts(f, harm)
    peak, at = np.zeros(m), np.zeros(m)
    flat = pure(f)
    rows = np.flatnonzero(flat)
    if len(rows):
        peak[rows], at[rows] = pure_harmonic_peaks(f[rows], harm[rows])
    rows = np.flatnonzero(~flat)
    if len(rows):
        n = int(min(4096, _HARMONIC_SAMPLES * max(k, int(np.ceil(np.max(theta[rows]) / np.pi)))))
        block = max(1, 1_000_000 // (n + 1))  # cells per block of samples
        for i in range(0, len(rows), block):
            peak[rows[i:i + block]], at[rows[i:i + block]] = _bracketed(
                rows[i:i + block], n, part, df, best)
    return peak, at


def _bracketed(rows: np.ndarray, n: int, part, df: np.ndarray, best):
    """Critical points of cells ``rows`` by sign changes of the derivative on n + 1 uniform
    samples, each bisected to rounding; the samples themselves are candidates too."""
    grid = np.broadcast_to(np.linspace(0.0, 1.0, n + 1), (len(rows), n + 1))
    g = part(rows, grid, df, -1.0)
    ri, ci = np.nonzero(np.sign(g[:, :-1]) * np.sign(g[:, 1:]) < 0)
    lo, hi, glo = grid[ri, ci], grid[ri, ci + 1], g[ri, ci]
    who = rows[ri]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        gm = part(who, mid[:, None], df, -1.0)[:, 0]
        same = np.sign(gm) == np.sign(glo)
        lo, glo, hi = np.where(same, mid, lo), np.where(same, gm, glo), np.where(same, hi, mid)
    width = int(np.bincount(ri, minlength=len(rows)).max(initial=0))
    roots = np.full((len(rows), width), np.nan)
    if width:
        rank = np.arange(len(ri)) - np.searchsorted(ri, ri)  # ri is sorted
        roots[ri, rank] = 0.5 * (lo + hi)
    return best(rows, np.concatenate([grid, roots], axis=1))
