"""Exact peaks (solvers.peaks) against independent oracles: the real roots scipy's PPoly
finds, and a dense sample at 10^6 points (the sampled maximum can only be lower, by at most
the next derivative's peak times half the spacing)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PPoly

from solvers import peaks
from solvers.methods import METHODS
from solvers.problem import Limits, Problem
from solvers.trajectory import Trajectory

DENSE = 1_000_000


def _random_poly(rng, pieces: int, order: int, dof: int) -> Trajectory:
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 2.0, pieces))])
    return Trajectory(breaks, rng.normal(size=(pieces, order, dof)))


def _ppoly_peaks(traj: Trajectory, derivative: int) -> np.ndarray:
    """Per piece and joint, max |q^(d)| over the piece ends and the real roots of q^(d+1)
    that scipy finds inside (PPoly.roots)."""
    out = np.zeros((traj.pieces, traj.dof))
    h = np.diff(traj.breaks)
    for j in range(traj.dof):
        pp = PPoly(traj.poly[:, ::-1, j].T, traj.breaks).derivative(derivative)
        for i in range(traj.pieces):
            one = PPoly(pp.c[:, i:i + 1], traj.breaks[i:i + 2])
            ends = np.abs(np.polyval(pp.c[:, i], [0.0, h[i]]))
            best = ends.max()
            if one.c.shape[0] > 1:
                r = one.derivative().roots(discontinuity=False, extrapolate=False)
                r = r[np.isfinite(r)]
                if len(r):
                    best = max(best, float(np.max(np.abs(one(r)))))
            out[i, j] = best
    return out


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 7))
def test_piece_peaks_equal_the_ppoly_roots_oracle(seed, order):
    rng = np.random.default_rng(seed)
    traj = _random_poly(rng, int(rng.integers(1, 12)), order, int(rng.integers(1, 4)))
    for d in (1, 2, 3):
        found, at = peaks.piece_peaks(traj, d)
        want = _ppoly_peaks(traj, d)
        np.testing.assert_allclose(found, want, rtol=1e-9, atol=1e-12)
        # the reported time is where the value is reached
        idx = np.repeat(np.arange(traj.pieces)[:, None], traj.dof, axis=1)
        vals = np.abs(traj.piece_values(idx.ravel(), (at - traj.breaks[idx]).ravel(), d))
        np.testing.assert_allclose(vals.reshape(-1, traj.dof, traj.dof)[
            :, np.arange(traj.dof), np.arange(traj.dof)], found, rtol=1e-9, atol=1e-12)
        # the pruned per-joint search finds the same joint maxima
        jp, jt = peaks.joint_peaks(traj, d)
        np.testing.assert_allclose(jp, want.max(axis=0), rtol=1e-12, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 7))
def test_peaks_of_several_derivatives_at_once_equal_the_ppoly_roots_oracle(seed, order):
    """One root search for velocity, acceleration and jerk together (mixed degrees) gives
    each its PPoly-oracle peaks, per piece and per joint."""
    rng = np.random.default_rng(seed)
    traj = _random_poly(rng, int(rng.integers(1, 12)), order, int(rng.integers(1, 4)))
    each_piece = peaks.piece_peaks_of(traj, (1, 2, 3))
    each_joint = peaks.joint_peaks_of(traj, (1, 2, 3))
    for d, (found, _), (jp, _) in zip((1, 2, 3), each_piece, each_joint, strict=True):
        want = _ppoly_peaks(traj, d)
        np.testing.assert_allclose(found, want, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(jp, want.max(axis=0), rtol=1e-12, atol=1e-12)


def _dense_max(traj: Trajectory, derivative: int) -> tuple[np.ndarray, float]:
    """Max |q^(d)| per joint on 10^6 samples spread over the pieces by length, each piece
    sampled on its own from end to end (one-sided at its boundaries); the largest spacing."""
    h = np.diff(traj.breaks)
    per = np.maximum(2, np.round(DENSE * h / max(traj.duration, 1e-300)).astype(int))
    idx = np.repeat(np.arange(traj.pieces), per)
    start = np.repeat(np.cumsum(per) - per, per)
    frac = (np.arange(len(idx)) - start) / np.repeat(per - 1, per)
    tau = frac * h[idx]
    out = np.zeros(traj.dof)
    for part in np.array_split(np.arange(len(idx)), 10):
        out = np.maximum(out, np.abs(traj.piece_values(idx[part], tau[part], derivative))
                         .max(axis=0))
    return out, float(np.max(h / (per - 1)))


def _against_dense(traj: Trajectory) -> None:
    """Exact >= sampled, and exceeds it by no more than the next derivative allows."""
    for d in (1, 2, 3):
        found, at = peaks.joint_peaks(traj, d)
        sampled, dt = _dense_max(traj, d)
        slope = peaks.joint_peaks(traj, d + 1)[0]
        assert np.all(found >= sampled * (1 - 1e-12) - 1e-12), (d, found, sampled)
        assert np.all(found <= sampled + slope * dt / 2 * (1 + 1e-9) + 1e-12), \
            (d, found, sampled)
        inside = (at >= traj.breaks[0]) & (at <= traj.breaks[-1])
        assert inside.all()


def _problem(n: int = 8, seed: int = 3) -> Problem:
    rng = np.random.default_rng(seed)
    lim = Limits(np.array([2.0, 2.0, 2.5, 3.0]), np.array([4.0, 4.0, 5.0, 8.0]),
                 np.array([20.0, 20.0, 25.0, 40.0]))
    return Problem(tuple(f"j{i}" for i in range(4)), rng.uniform(-1.5, 1.5, (n, 4)), lim)


@pytest.mark.parametrize("name", ["linear", "cubic_heuristic", "cubic_spline", "trapezoid",
                                  "parabolic_blend", "sinusoidal", "toppra", "ruckig"])
def test_method_outputs_against_a_dense_sample_of_a_million_points(name):
    method = METHODS[name]
    p = _problem()
    from dataclasses import replace

    traj = method.solve(replace(p, options=method.option_defaults())).trajectory
    _against_dense(traj)


def test_harmonic_on_a_cubic_is_found_by_the_bracketed_search():
    # q = t^3 / 3 - t + 0.2 sin(7 t) + 0.1 cos(7 t) on [0, 3] in two pieces
    w = 7.0
    poly = np.zeros((2, 4, 1))
    poly[0, :, 0] = [0.0, -1.0, 0.0, 1.0 / 3.0]
    # second piece: the same function re-expanded about t = 1.3
    c = poly[0, :, 0]
    from solvers.trajectory import _shift_harmonic, shift_coefficients

    poly[1] = shift_coefficients(poly[:1], np.array([1.3]))[0]
    harm = np.zeros((2, 3, 1))
    harm[0, :, 0] = [0.2, 0.1, w]
    harm[1] = _shift_harmonic(harm[:1], np.array([1.3]))[0]
    traj = Trajectory(np.array([0.0, 1.3, 3.0]), poly, harm)
    assert c[3] != 0.0
    _against_dense(traj)


def test_cycloid_peaks_are_the_closed_forms():
    # q = d (t/T - sin(2 pi t / T) / (2 pi)): peaks 2d/T, 2 pi d/T^2, 4 pi^2 d/T^3
    d, T = 0.8, 1.7
    traj = Trajectory(np.array([0.0, T]), np.array([[[0.0], [d / T]]]),
                      np.array([[[-d / (2 * np.pi)], [0.0], [2 * np.pi / T]]]))
    found = [peaks.joint_peaks(traj, k)[0][0] for k in (1, 2, 3)]
    np.testing.assert_allclose(found, [2 * d / T, 2 * np.pi * d / T**2,
                                       4 * np.pi**2 * d / T**3], rtol=1e-13)
    np.testing.assert_allclose(peaks.joint_peaks(traj, 1)[1], [T / 2], rtol=1e-13)


def test_real_roots_of_batched_quartics_match_numpy_roots():
    rng = np.random.default_rng(5)
    g = rng.normal(size=(200, 5))
    found = np.sort(peaks.real_roots(g), axis=1)
    for row, f in zip(g, found, strict=True):
        want = np.sort(np.roots(row[::-1]).real)
        np.testing.assert_allclose(f, want, rtol=1e-8, atol=1e-10)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_peaks_of_several_trajectories_together_equal_the_ppoly_roots_oracle(seed):
    """One search over trajectories of mixed orders, piece counts and a harmonic one (what a
    Plan's checks hand over together) gives each its own oracle peaks per joint."""
    rng = np.random.default_rng(seed)
    dof = int(rng.integers(1, 4))
    trajs = [_random_poly(rng, int(rng.integers(1, 12)), int(rng.integers(2, 8)), dof)
             for _ in range(int(rng.integers(2, 6)))]
    T, w = float(rng.uniform(0.5, 3.0)), float(rng.uniform(1.0, 9.0))
    cycloid = Trajectory(np.array([0.0, T]), np.tile(rng.normal(size=(1, 2, 1)), (1, 1, dof)),
                         np.tile(np.array([[[rng.normal()], [rng.normal()], [w]]]),
                                 (1, 1, dof)))
    at = int(rng.integers(0, len(trajs) + 1))
    trajs.insert(at, cycloid)
    together = peaks.joint_peaks_many(trajs, (1, 2, 3))
    for k, (traj, found) in enumerate(zip(trajs, together, strict=True)):
        for d, (jp, _) in zip((1, 2, 3), found, strict=True):
            if k == at:  # the harmonic one: against a dense sample (one piece)
                t = np.linspace(0.0, T, 20_001)
                sampled, dt = np.abs(traj.evaluate(t, d)).max(axis=0), T / 20_000
                slope = peaks.joint_peaks(traj, d + 1)[0]
                assert np.all(jp >= sampled * (1 - 1e-12) - 1e-12)
                assert np.all(jp <= sampled + slope * dt / 2 * (1 + 1e-9) + 1e-12)
            else:
                want = _ppoly_peaks(traj, d).max(axis=0)
                np.testing.assert_allclose(jp, want, rtol=1e-12, atol=1e-12)
