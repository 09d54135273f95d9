"""The exact pieces of a ``topp_jerk`` solution and the peaks of their derivatives.

On every grid interval the path is one cubic of the spline and s(t) the quartic of
:mod:`solvers.optimal.topp_jerk_nlp`; q(s(t)) is then a degree-12 polynomial in the local time,
stored exactly (:func:`compose`). :func:`piece_peaks` measures how far its velocity,
acceleration and jerk go between the times the NLP constrains. It samples and refines rather
than calling the exact root search of :mod:`solvers.peaks` (which the plan's dense check
uses): on the benchmark's solutions both agree to 1e-15 relative, and the sampled measure,
run after every solve, takes about a tenth of the time (3.5 ms against 46 ms at 167 points).
"""

from __future__ import annotations

import numpy as np

from solvers.optimal.path import compose_cubic
from solvers.optimal.topp_jerk_nlp import quartic
from solvers.trajectory import Trajectory

#: samples per piece of the between-constrained-points peak measure (then Newton-refined)
PEAK_SAMPLES = 24


def compose(path, grid: np.ndarray, v: np.ndarray, a: np.ndarray, h: np.ndarray) -> Trajectory:
    """The exact q(s(t)): each interval's quartic composed with the spline's cubic there, a
    degree-12 polynomial in the local time."""
    c3, c4, _ = quartic(np.diff(grid), v, a, h)
    poly = compose_cubic(path, grid, np.stack([v[:-1], 0.5 * a[:-1], c3, c4], axis=1))
    return Trajectory(np.concatenate([[0.0], np.cumsum(h)]), poly)


def _derivative(coef: np.ndarray, order: int) -> np.ndarray:
    """Coefficients (lowest power first, along axis 1) of the order-th derivative."""
    k = np.arange(order, coef.shape[1])
    falling = np.prod([k - i for i in range(order)], axis=0) if order else np.ones(len(k))
    shape = [1] * coef.ndim
    shape[1] = len(k)
    return coef[:, order:] * falling.reshape(shape)


def _horner(coef: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """sum_k coef[:, k, ...] tau^k, ``tau`` broadcasting against coef[:, 0, ...]."""
    out = np.zeros(np.broadcast_shapes(coef[:, 0].shape, tau.shape))
    for k in range(coef.shape[1] - 1, -1, -1):
        out = out * tau + coef[:, k]
    return out


def piece_peaks(traj: Trajectory, samples: int = PEAK_SAMPLES) -> list[np.ndarray]:
    """Peak |q_dot|, |q_ddot|, |q_dddot| per piece and joint, three arrays (pieces, dof).

    ``samples`` points per piece (both ends, one-sided), then each piece's and joint's largest
    sample refined by Newton steps on the next derivative, kept within its neighbours.
    """
    n, dof = traj.pieces, traj.dof
    h = np.diff(traj.breaks)
    frac = np.linspace(0.0, 1.0, samples)
    tau = (h[:, None] * frac[None, :])[:, :, None]  # (n, samples, 1)
    flat = traj.poly.transpose(0, 2, 1).reshape(n * dof, -1)  # (piece, joint) rows
    step = np.repeat(h / (samples - 1), dof)
    h_flat = np.repeat(h, dof)
    out = []
    for d in (1, 2, 3):
        f = np.abs(_horner(_derivative(traj.poly, d)[:, :, None, :], tau))
        best = f.max(axis=1)
        t = (h[:, None] * frac[f.argmax(axis=1)]).ravel()
        lo, hi = np.maximum(t - step, 0.0), np.minimum(t + step, h_flat)
        c1, c2 = _derivative(flat, d + 1), _derivative(flat, d + 2)
        for _ in range(4):
            f1, f2 = _horner(c1, t), _horner(c2, t)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.clip(np.where(f2 != 0.0, t - f1 / f2, t), lo, hi)
        val = np.abs(_horner(_derivative(flat, d), t)).reshape(n, dof)
        out.append(np.maximum(best, val))
    return out
