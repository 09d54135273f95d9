"""The time law s(t) of a Cartesian path: when the tool is where along the path.

The requested Cartesian trajectory is ``x(t) = path(s(t))``: the path geometry (eq. 3, arcs,
eq. 4-7 for the orientation) composed with a monotone time law s(t), s(0) = 0, s(T) = 1.

- Times given on the points (``CartesianPoint.time``): s(t) is the cubic Hermite through
  ``(t_i, S_i)`` (S_i the points' path parameters) with Fritsch-Carlson (PCHIP) slopes, so it
  is monotone: between two points the tool moves along the arc length in the given time.
  The slope is zero at the start, at the end and at every corner of the path (a waypoint
  where the direction jumps, where any robot has to stop).
- No times: derived from the joint limits (the slowest joint decides, as in
  :mod:`solvers.timing`): each run between corners is a rest-to-rest three-segment
  (trapezoidal, eq. 13) profile in s whose speed and acceleration keep
  ``|q'(s) s_dot| <= margin V`` and ``|q''(s) s_dot^2 + q'(s) s_ddot| <= margin A`` on the
  dense IK sample of the path (jerk is not bounded by this law).

Everything is a :class:`scipy.interpolate.PPoly` in t; :meth:`TimeLaw.time_of` inverts it
by bisection (s is monotone).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator, PPoly

from solvers.interpolants.trapezoid import trapezoid_time
from solvers.problem import Reason, SolverError


class TimeLaw:
    """A monotone s(t) on [0, T] as a piecewise polynomial."""

    def __init__(self, pp: PPoly, note: str, exact_s=(), exact_t=()) -> None:
        self.pp = pp
        # (s, t) pairs known exactly (points with given times, ends of runs): time_of
        # returns these instead of a bisection, which is imprecise where the tool is at rest
        self.exact_s = np.asarray(exact_s, dtype=float)
        self.exact_t = np.asarray(exact_t, dtype=float)
        self.d1 = pp.derivative(1)
        self.d2 = pp.derivative(2)
        self.duration = float(pp.x[-1])
        self.note = note

    # (np.minimum / np.maximum rather than np.clip: the same, cheaper on the short arrays of
    # the knot search, which calls these on every sample)
    def _inside(self, t) -> np.ndarray:
        return np.minimum(np.maximum(np.asarray(t, dtype=float), 0.0), self.duration)

    def s(self, t: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(self.pp(self._inside(t)), 0.0), 1.0)

    def s_dot(self, t: np.ndarray) -> np.ndarray:
        return self.d1(self._inside(t))

    def s_ddot(self, t: np.ndarray) -> np.ndarray:
        return self.d2(self._inside(t))

    def time_of(self, s: np.ndarray, iterations: int = 64) -> np.ndarray:
        """t with s(t) = s, (m,) -> (m,).

        The piece holding each s is found from the values at the breaks (s is monotone);
        on pieces of degree <= 2 (the trapezoidal law) the root is taken in closed form;
        otherwise a safeguarded Newton iteration on the piece's own polynomial (a bisection
        step whenever Newton leaves the bracket), from where the chord between the piece's
        end values reaches s, runs until the bracket or the step is at rounding level, at
        most ``iterations`` steps.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        x, c = self.pp.x, self.pp.c  # c: (order, pieces), highest power first
        if not hasattr(self, "_s_breaks"):
            self._s_breaks = np.maximum.accumulate(self.pp(x))
        j = np.clip(np.searchsorted(self._s_breaks, s, side="left") - 1, 0, len(x) - 2)
        coef = c[:, j]  # (order, m)
        if c.shape[0] <= 3:  # pieces of degree <= 2 (the trapezoidal law): in closed form
            return self._finish(s, x[j] + _quadratic_root(coef, s, x[j + 1] - x[j]))
        dcoef = coef[:-1] * np.arange(c.shape[0] - 1, 0, -1)[:, None]
        lo = np.zeros_like(s)
        hi = x[j + 1] - x[j]
        # start where the chord between the piece's end values reaches s
        rise = self._s_breaks[j + 1] - self._s_breaks[j]
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(rise > 0.0, (s - self._s_breaks[j]) / rise, 0.5)
        tau = hi * np.clip(frac, 0.0, 1.0)
        eps = 4.0 * np.finfo(float).eps * max(1.0, self.duration)
        done = np.zeros(s.shape, dtype=bool)
        for _ in range(iterations):
            val = coef[0].copy()
            for row in coef[1:]:
                val = val * tau + row
            der = dcoef[0].copy() if len(dcoef) else np.zeros_like(s)
            for row in dcoef[1:]:
                der = der * tau + row
            f = val - s
            lo = np.where(f < 0.0, tau, lo)
            hi = np.where(f > 0.0, tau, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                nxt = tau - f / der
            bad = ~np.isfinite(nxt) | (nxt < lo) | (nxt > hi)
            nxt = np.where(bad, 0.5 * (lo + hi), nxt)
            nxt = np.where(done | (f == 0.0), tau, nxt)
            done |= (np.abs(nxt - tau) <= eps) | (hi - lo <= eps)
            tau = nxt
            if np.all(done):
                break
        return self._finish(s, x[j] + tau)

    def _finish(self, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """t clipped to the law, the ends and the exactly known (s, t) pairs imposed."""
        t = self._inside(t)
        t[s <= 0.0] = 0.0
        t[s >= 1.0] = self.duration
        if self.exact_s.size:
            k = np.clip(np.searchsorted(self.exact_s, s), 0, self.exact_s.size - 1)
            hit = self.exact_s[k] == s
            t[hit] = self.exact_t[k[hit]]
        return t


def _quadratic_root(coef: np.ndarray, s: np.ndarray, width: np.ndarray) -> np.ndarray:
    """tau in [0, width] with a tau^2 + b tau + c = s on increasing pieces of degree <= 2
    (coef: (order <= 3, m), highest power first): tau = 2 d / (b + sqrt(b^2 + 4 a d)) with
    d = s - c, the form without cancellation, exact from rest (b = 0) and on a linear piece
    (a = 0)."""
    coef = np.concatenate([np.zeros((3 - coef.shape[0], coef.shape[1])), coef])
    a, b, c = coef
    d = np.maximum(s - c, 0.0)
    root = np.sqrt(np.maximum(b * b + 4.0 * a * d, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(b + root > 0.0, 2.0 * d / (b + root), 0.0)
    return np.clip(tau, 0.0, width)


def from_point_times(times: np.ndarray, boundaries: np.ndarray, stops: np.ndarray) -> TimeLaw:
    """The law through the caller's point times.

    times : (n,) s, first 0, strictly increasing; boundaries : (n,) path parameters;
    stops : indices of interior points where the tool must stop (corners).
    """
    times = np.asarray(times, dtype=float)
    if times.shape != boundaries.shape:
        raise SolverError(Reason.INVALID_PATH, "give a time on every Cartesian point or on none")
    if abs(times[0]) > 1e-12 or np.any(np.diff(times) <= 0.0):
        bad = int(np.argmax(np.diff(times) <= 0.0)) + 1 if abs(times[0]) <= 1e-12 else 0
        raise SolverError(Reason.INVALID_PATH, f"point {bad}: point times must start at 0 and "
                          "increase strictly")
    slopes = PchipInterpolator(times, boundaries).derivative()(times)
    slopes[0] = slopes[-1] = 0.0
    slopes[np.asarray(stops, dtype=int)] = 0.0
    pp = PPoly.from_bernstein_basis(_hermite_bernstein(times, boundaries, slopes))
    return TimeLaw(pp, "given point times, arc length interpolated by a monotone cubic "
                   "(PCHIP slopes; at rest at the ends and corners)", boundaries, times)


def _hermite_bernstein(x, y, dy):
    from scipy.interpolate import BPoly

    return BPoly.from_derivatives(x, np.stack([y, dy], axis=1))


def from_limits(s_grid: np.ndarray, q_grid: np.ndarray, runs: list[tuple[float, float]],
                max_velocity: np.ndarray, max_acceleration: np.ndarray,
                margin: float = 0.8) -> TimeLaw:
    """Rest-to-rest trapezoidal law per run, fast as the slowest joint allows.

    s_grid : (m,) increasing path parameters with q_grid : (m, dof) the IK joint path there
    (dense enough to estimate q'(s) and q''(s) by finite differences);
    runs : [(s_start, s_end)] between stops, covering [0, 1].
    """
    dq = np.gradient(q_grid, s_grid, axis=0)
    ddq = np.gradient(dq, s_grid, axis=0)
    vmax = np.asarray(max_velocity, dtype=float) * margin
    amax = np.asarray(max_acceleration, dtype=float) * margin
    xs, coeffs = [0.0], []
    t = 0.0
    exact_s, exact_t = [0.0], [0.0]
    for a, b in runs:
        sel = (s_grid >= a - 1e-12) & (s_grid <= b + 1e-12)
        g = np.max(np.abs(dq[sel]), axis=0)  # max |dq/ds| per joint
        h = np.max(np.abs(ddq[sel]), axis=0)
        moving = g > 1e-12
        if not np.any(moving):  # no joint moves (e.g. an uncontrolled re-orientation)
            v_s, a_s = 1.0, 1.0
        else:
            if not (np.all(np.isfinite(vmax[moving])) and np.all(np.isfinite(amax[moving]))):
                raise SolverError(Reason.MISSING_LIMIT, "the Cartesian path has no point times "
                                  "and some moving joints have no finite velocity or "
                                  "acceleration limit: give times or limits")
            v_s = float(np.min(vmax[moving] / g[moving]))
            curved = h > 1e-12
            if np.any(curved):  # leave half the acceleration for the centripetal term
                v_s = min(v_s, float(np.min(np.sqrt(0.5 * amax[curved] / h[curved]))))
            a_s = float(np.min((amax[moving] - h[moving] * v_s**2) / g[moving]))
        dist = b - a
        duration = float(trapezoid_time(np.array([dist]), np.array([v_s]), np.array([a_s]))[0])
        if not np.isfinite(duration) or duration <= 0.0:
            raise SolverError(Reason.SINGULAR_PATH, "cannot time the path from the joint limits "
                              f"(path parameters {a:.4g}..{b:.4g})")
        # pieces: accelerate, cruise, decelerate (cruise may vanish: triangular)
        if a_s * dist >= v_s * v_s:
            tau, v = v_s / a_s, v_s
        else:
            v = float(np.sqrt(a_s * dist))
            tau = v / a_s
        cruise = duration - 2.0 * tau
        s0 = a
        # accelerate: s = s0 + a t^2 / 2
        xs.append(t + tau)
        coeffs.append([0.5 * a_s, 0.0, s0])
        s1 = s0 + 0.5 * a_s * tau * tau
        if cruise > 1e-12:
            xs.append(t + tau + cruise)
            coeffs.append([0.0, v, s1])
            s1 = s1 + v * cruise
        xs.append(t + duration)
        coeffs.append([-0.5 * a_s, v, s1])
        t += duration
        exact_s.append(b)
        exact_t.append(t)
    pp = PPoly(np.array(coeffs).T, np.array(xs))
    return TimeLaw(pp, f"derived from the joint limits: rest-to-rest trapezoid in the path "
                   f"parameter per run between corners, at {margin:g} of the velocity and "
                   "acceleration limits on the dense IK sample (jerk not bounded)",
                   exact_s, exact_t)
