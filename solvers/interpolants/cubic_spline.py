"""Clamped cubic spline: continuous acceleration through the waypoints (lecture eq. 10-12).

The interior pass-through velocities solve the tridiagonal system of eq. 11, written with
the segment durations T^i = t^i - t^{i-1} (the lecture's t^i in eq. 11): for each interior
waypoint i,

    T^{i+1} qdot^{i-1} + 2 (T^i + T^{i+1}) qdot^i + T^i qdot^{i+1}
        = 3 / (T^i T^{i+1}) [ (T^i)^2 (q^{i+1} - q^i) + (T^{i+1})^2 (q^i - q^{i-1}) ],

closed by eq. 12 (qdot^1 = qdot^k = 0) or by the problem's end velocities (interior given
velocities are not used: the system sets them). This is the
clamped spline (same curve as ``scipy.interpolate.CubicSpline(bc_type=((1, v0), (1, vn)))``);
the system is solved here with a banded LU, one right-hand side per joint. Acceleration is
continuous (C2); it jumps at the two ends (from rest), so a finite jerk limit is reported as
unbounded there. Coordinated by construction (shared waypoint times); the axis-by-axis and
simultaneous motion types do not apply.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError, solve_banded
from scipy.linalg.lapack import dgtsv

from solvers.interpolants._knots import FIT_OPTIONS, hermite_through
from solvers.method import Method
from solvers.problem import Problem, Solution


def spline_velocities(times: np.ndarray, positions: np.ndarray, start_velocity: np.ndarray,
                      end_velocity: np.ndarray) -> np.ndarray:
    """Pass-through velocities of eq. 11-12. times (n,) strictly increasing, positions
    (n, dof); returns (n, dof) in rad/s."""
    q = np.asarray(positions, dtype=float)
    n = len(q)
    v = np.zeros_like(q)
    v[0], v[-1] = start_velocity, end_velocity
    if n <= 2:
        return v
    t = np.asarray(times, dtype=float)
    h = t[1:] - t[:-1]
    hl, hr = h[:-1], h[1:]  # segment into / out of each interior waypoint
    rhs = 3.0 / (hl * hr)[:, None] * (hl[:, None] ** 2 * (q[2:] - q[1:-1])
                                      + hr[:, None] ** 2 * (q[1:-1] - q[:-2]))
    rhs[0] -= hr[0] * v[0]
    rhs[-1] -= hl[-1] * v[-1]
    upper, diag, lower = hl[:-1], 2.0 * (hl + hr), hr[1:]  # qdot^{i+1}, qdot^i, qdot^{i-1}
    if n > 3 and np.isfinite(diag).all() and np.isfinite(rhs).all():
        # LAPACK's tridiagonal solve, the call solve_banded((1, 1), ...) makes, without its
        # argument checks (the system is solved about 15 times per fitted spline)
        *_, x, info = dgtsv(lower, diag, upper, rhs, 0, 1, 0, 1)
        if info > 0:
            raise LinAlgError("singular matrix")
        v[1:-1] = x
        return v
    ab = np.zeros((3, n - 2))
    ab[0, 1:], ab[1], ab[2, :-1] = upper, diag, lower
    v[1:-1] = solve_banded((1, 1), ab, rhs)
    return v


def solve(problem: Problem) -> Solution:
    v0, vn = problem.start_velocity, problem.end_velocity
    return hermite_through(problem, "cubic_spline",
                           lambda t, q, _: spline_velocities(t, q, v0, vn),
                           "velocity at each (distinct) waypoint from eq. 11-12, waypoint x "
                           "joint")


METHOD = Method(
    name="cubic_spline",
    description="Clamped cubic spline: velocities from the tridiagonal system, continuous "
                "acceleration.",
    source="lecture eq. 10-12",
    solve=solve,
    options=FIT_OPTIONS,
    local_support=None,  # global: every knot shapes every interval
)
