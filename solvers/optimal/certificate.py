"""Independent minimum-time certificate for a path and grid, with CasADi + IPOPT (textbook §6).

On the grid s_0 < ... < s_N of a path q(s), with b_k = sd(s_k)^2 and the path acceleration
a_k = sdd constant on [s_k, s_k+1] (so b_k+1 = b_k + 2 a_k ds_k), the minimum-time problem

    minimise    sum_k 2 ds_k / (sqrt(b_k) + sqrt(b_k+1))
    subject to  q'_j(s_k)^2 b_k <= V_j^2                                   k = 0..N
                |q'_j(s_k) a_k + q''_j(s_k) b_k|     <= A_j                k = 0..N-1
                |q'_j(s_k+1) a_k + q''_j(s_k+1) b_k+1| <= A_j              k = 0..N-1
                b_0 = sd_start^2,  b_N = sd_end^2,  b >= 0

is convex: the constraints are linear in b, and the objective is convex (1 / a positive
concave function). The acceleration constraint is imposed at both ends of every interval with
that interval's a_k, which is toppra's "interpolation" discretisation, so the problem is the
one TOPPRA solves, and its value is the duration of the constant-path-acceleration
trajectory (toppra's ``ParametrizeConstAccel``) built from b: like is compared with like.

To keep IPOPT away from the kink of sqrt at 0, auxiliary variables c_k with c_k^2 <= b_k,
c_k >= 0 replace sqrt(b_k) in the objective (the optimum has c_k = sqrt(b_k)). The start point
is a slow constant profile built from the limits alone, never from TOPPRA's answer.
IPOPT returns a local (hence, the problem being convex, global) optimum to its tolerance; it
is a numerical certificate, not a rigorous dual bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi
import numpy as np
import scipy.sparse


@dataclass
class Certificate:
    duration: float  # s, the objective at IPOPT's solution
    b: np.ndarray  # (N + 1,) sd^2 at the grid points
    status: str  # IPOPT's return status
    success: bool
    max_violation: float  # largest relative constraint violation of the returned b
    solve_time: float  # s


def constant_accel_duration(grid: np.ndarray, b: np.ndarray) -> float:
    """sum_k 2 ds_k / (sqrt(b_k) + sqrt(b_k+1)): the duration of the profile b on the grid."""
    sd = np.sqrt(np.maximum(b, 0.0))
    with np.errstate(divide="ignore"):  # a profile stopping inside the path: infinite
        return float(np.sum(2.0 * np.diff(grid) / (sd[:-1] + sd[1:])))


def constraint_matrix(dq: np.ndarray, ddq: np.ndarray,
                      grid: np.ndarray) -> scipy.sparse.csc_matrix:
    """Rows (sparse, shape (2 N dof, N + 1), two non-zeros each) giving the joint
    accelerations at both interval ends; row (end, k, j) = end * N * dof + k * dof + j.

    ``dq``, ``ddq``: q'(s_k), q''(s_k), shape (N + 1, dof).
    """
    n = len(grid) - 1
    dof = dq.shape[1]
    ds = np.diff(grid)[:, None]
    # start of interval k: q'(s_k) (b_k+1 - b_k) / (2 ds) + q''(s_k) b_k
    # end of interval k: q'(s_k+1) (b_k+1 - b_k) / (2 ds) + q''(s_k+1) b_k+1
    left = np.stack([-dq[:-1] / (2 * ds) + ddq[:-1], -dq[1:] / (2 * ds)])  # (2, n, dof)
    right = np.stack([dq[:-1] / (2 * ds), dq[1:] / (2 * ds) + ddq[1:]])
    rows = np.arange(2 * n * dof)
    col = np.broadcast_to(np.arange(n)[None, :, None], (2, n, dof)).ravel()
    return scipy.sparse.csc_matrix(
        (np.concatenate([left.ravel(), right.ravel()]),
         (np.concatenate([rows, rows]), np.concatenate([col, col + 1]))),
        shape=(2 * n * dof, n + 1))


def solve_certificate(path, grid: np.ndarray, max_velocity: np.ndarray,
                      max_acceleration: np.ndarray, sd_start: float = 0.0,
                      sd_end: float = 0.0, tol: float = 1e-10,
                      max_wall_time: float | None = None) -> Certificate:
    """Solve the convex minimum-time problem above.

    Parameters
    ----------
    path : callable ``path(s, order) -> (len(s), dof)`` (a :class:`SplinePath`)
    grid : ndarray, shape (N + 1,), in s
    max_velocity, max_acceleration : ndarray, shape (dof,)
    sd_start, sd_end : float, path velocities at the ends
    max_wall_time : float, s, or None: the call stops (unsuccessfully) after about this long
    """
    start = time.perf_counter()
    grid = np.asarray(grid, dtype=float)
    n = len(grid) - 1
    dq, ddq = path(grid, 1), path(grid, 2)
    vmax = np.asarray(max_velocity, dtype=float)
    amax = np.asarray(max_acceleration, dtype=float)
    with np.errstate(divide="ignore"):
        bcap = np.min(vmax[None, :] ** 2 / dq**2, axis=1)  # inf where q' = 0
    M = constraint_matrix(dq, ddq, grid)
    alim = np.tile(amax, 2 * n)  # row order (end, k, j) matches the reshape
    # Independent start: a slow profile from the limits only.
    with np.errstate(divide="ignore"):
        acap = np.min(amax[None, :] / np.abs(ddq), axis=1)
    guess = 0.25 * np.minimum(np.minimum(bcap, acap), 1e6)
    guess = np.where(np.isfinite(guess) & (guess > 0), guess, 1.0)
    b0, bN = sd_start**2, sd_end**2
    guess[0], guess[-1] = b0, bN

    # MX: building the solver is linear in the grid (SX took seconds beyond 1000 points)
    x_sym = casadi.MX.sym("x", 2 * (n + 1))
    b, c = x_sym[: n + 1], x_sym[n + 1:]
    ds = casadi.DM(np.diff(grid))
    objective = casadi.sum1(2.0 * ds / (c[:-1] + c[1:]))
    csc = M
    csc.sort_indices()
    sparse = casadi.DM(casadi.Sparsity(M.shape[0], M.shape[1], csc.indptr.tolist(),
                                       csc.indices.tolist()), csc.data)
    g_acc = casadi.mtimes(sparse, b)
    g_sqrt = c**2 - b
    g = casadi.densify(casadi.vertcat(g_acc, g_sqrt))  # a joint at rest leaves zero rows
    nlp = {"x": x_sym, "f": objective, "g": g}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.max_iter": 500,
            "ipopt.option_file_name": ""}  # IPOPT otherwise opens ./ipopt.opt on every solve
    if max_wall_time is not None:  # the whole call's budget: less the set-up so far and
        # building the solver (about 0.1 ms per grid point)
        left = float(max_wall_time) - (time.perf_counter() - start) - 1e-4 * n
        opts["ipopt.max_wall_time"] = max(left, 1e-3)
    solver = casadi.nlpsol("certificate", "ipopt", nlp, opts)
    ub_b = np.where(np.isfinite(bcap), bcap, 1e20)
    lbx = np.concatenate([np.zeros(n + 1), np.zeros(n + 1)])
    ubx = np.concatenate([ub_b, np.sqrt(ub_b)])
    lbx[0] = ubx[0] = b0
    lbx[n] = ubx[n] = bN
    lbx[n + 1] = ubx[n + 1] = np.sqrt(b0)
    lbx[2 * n + 1] = ubx[2 * n + 1] = np.sqrt(bN)
    x0 = np.concatenate([guess, np.sqrt(guess)])
    lbg = np.concatenate([-alim, np.full(n + 1, -np.inf)])
    ubg = np.concatenate([alim, np.zeros(n + 1)])
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    x = np.asarray(sol["x"]).ravel()
    b_opt = np.maximum(x[: n + 1], 0.0)
    acc = M @ b_opt
    viol_a = np.max(np.maximum(np.abs(acc) - alim, 0.0) / alim) if len(acc) else 0.0
    finite = np.isfinite(bcap)
    viol_v = np.max(np.maximum(b_opt[finite] - bcap[finite], 0.0) / bcap[finite]) \
        if finite.any() else 0.0
    return Certificate(
        duration=constant_accel_duration(grid, b_opt),
        b=b_opt,
        status=str(stats.get("return_status", "")),
        success=bool(stats.get("success", False)) and max(viol_a, viol_v) <= 1e-6,
        max_violation=float(max(viol_a, viol_v)),
        solve_time=time.perf_counter() - start,
    )
