"""The third-order discretisation behind ``topp_jerk`` and its CasADi / IPOPT problem.

On the grid s_0 < ... < s_N of the path q(s) (every spline knot a grid point, so q is one
cubic q(knot + sigma) = k0 + k1 sigma + k2 sigma^2 + k3 sigma^3 on each grid interval), the
unknowns are the path velocity v_k = sd and acceleration a_k = sdd at the grid points and the
duration h_i of every interval. On interval i, s(t) is the quartic

    s(t) = s_i + v_i t + a_i t^2 / 2 + c3 t^3 + c4 t^4       (path jerk linear in t)

that reaches v_i+1, a_i+1 at t = h_i (:func:`quartic`); it reaches s_i+1 when

    s_i+1 - s_i = h_i (v_i + v_i+1) / 2 - (a_i+1 - a_i) h_i^2 / 12,

the one equality constraint per interval. s, sd, sdd are then continuous (C2 in time, the jerk
bounded), and q(s(t)) is a cubic composed with a quartic: a degree-12 polynomial per interval,
stored exactly (:func:`topp_jerk_pieces.compose`).

The joint limits (q_dot = q' sd, q_ddot = q'' sd^2 + q' sdd,
q_dddot = q''' sd^3 + 3 q'' sd sdd + q' sddd) are imposed, exactly for this trajectory, on the
row groups of :data:`GROUPS`: the acceleration at every grid point, the jerk at the start and
the end of every interval (sddd and q''' are the interval's), the velocity, acceleration and
jerk at the middle in time of every interval, and the jerk of every joint at eighths of the
first and last :data:`END_ROW_INTERVALS` intervals (:func:`constraints`). Between these points
the trajectory can still exceed a limit a little; the method measures it
(:func:`topp_jerk_pieces.piece_peaks`) and tightens.

Size: most of the inequality rows are far from their bound, and IPOPT's cost per iteration
grows with the rows. So each grid point and each interval carries the rows of only ``K``
joints (the ones nearest to their limits there, re-chosen after every solve from all joints'
exact values): the problem is built once per (N, K, dof) per thread as matrix-valued CasADi MX
expressions, the chosen joints' path data being parameters, with its Jacobian and Lagrangian
Hessian, which the first solve and the re-solves (other IPOPT options) share. The velocity
limits of all joints are variable bounds on sd (cheap), always all imposed. MUMPS runs
without its matrix scaling and iterative refinement: on these systems that costs no
iterations and saves a third of IPOPT's time; its AMD ordering costs the same iterations as
the automatic choice and less time per call. IPOPT stops at a relative error of 1e-4 (the
duration moves by about 3e-4 of itself against 1e-5, far inside the 1 % the grid allows).
The re-solves start with the barrier at 1e-5, not nearer the bounds: on the benchmark's
problems that saves a third of their iterations and a re-solve in every third plan. The first
solve scales every row whose gradient exceeds 1 down to 1 (IPOPT's default: 100), which puts
the jerk rows (values in the tens) on the scale of the others: a seventh fewer iterations.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import casadi
import numpy as np

from solvers.optimal.path import grid_pieces

#: smallest interval duration the NLP may choose, s
MIN_STEP_TIME = 1e-7
#: IPOPT options of the first solve and of the re-solves (from the previous solution and its
#: multipliers)
_COMMON = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-4,
           "ipopt.constr_viol_tol": 1e-9, "ipopt.max_iter": 500,
           "ipopt.mu_strategy": "monotone", "ipopt.mumps_permuting_scaling": 0,
           "ipopt.mumps_scaling": 0, "ipopt.min_refinement_steps": 0,
           "ipopt.mumps_pivot_order": 0}
_COLD = {"ipopt.mu_init": 1e-4, "ipopt.nlp_scaling_max_gradient": 1.0}
_WARM = {"ipopt.mu_init": 1e-5, "ipopt.warm_start_init_point": "yes",
         "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
         "ipopt.warm_start_slack_bound_push": 1e-6}
#: the kinds of limit
VELOCITY, ACCELERATION, JERK = 0, 1, 2
KIND_NAMES = ("velocity", "acceleration", "jerk")
#: inner constrained times of every interval (fractions of its duration) and the kinds
#: imposed there (rows at the quarters too bring the excess between them down, but cost
#: IPOPT more per iteration than the rounds they save)
INNER = ((0.5, (JERK, VELOCITY, ACCELERATION)),)


@dataclass(frozen=True)
class Group:
    """A group of inequality rows: a kind of limit at ``where``: "point" (every grid point),
    "start" / "end" (of every interval, one-sided), a fraction of every interval's duration,
    or "ends" (inside the end intervals, :data:`END_ROW_TAUS`, every joint)."""

    name: str
    kind: int
    where: object

    @property
    def per_interval(self) -> bool:
        """One row per interval and chosen joint (not per grid point, not "ends")."""
        return self.where not in ("point", "ends")


#: the inequality row groups, in the order of :func:`constraints`
GROUPS = (Group("acceleration at grid point", ACCELERATION, "point"),
          Group("jerk at the start of grid interval", JERK, "start"),
          Group("jerk at the end of grid interval", JERK, "end"),
          *(Group(f"{KIND_NAMES[kind]} at {tau:g} of the duration of grid interval", kind, tau)
            for tau, kinds in INNER for kind in kinds),
          Group("jerk inside end grid interval", JERK, "ends"))
#: the first and last END_ROW_INTERVALS intervals have the jerk of every joint constrained at
#: the local times END_ROW_TAUS (fractions of the interval) too: at an end at rest q'(s) is
#: zero, so the joint jerk starts from zero and peaks inside the interval, far above its
#: values at the start, middle and end
END_ROW_INTERVALS = 2
END_ROW_TAUS = np.arange(1, 8) / 8.0


@dataclass
class PathData:
    """The path on the grid: ds (N,), q'(s_k), q''(s_k) (N + 1, dof), and per interval the
    offset s_i - knot (N,) and the cubic's k1, k2, k3 (N, dof)."""

    ds: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    off: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray

    @classmethod
    def of(cls, path, grid: np.ndarray) -> PathData:
        piece = grid_pieces(path, grid)
        c = path.spline.c[:, piece, :]  # highest power first
        return cls(np.diff(grid), path(grid, 1), path(grid, 2), grid[:-1] - path.knots[piece],
                   c[2], c[1], c[0])

    @property
    def ends(self) -> np.ndarray:
        """The end intervals whose jerk is constrained inside (:data:`END_ROW_INTERVALS`)."""
        return end_intervals(len(self.ds))

    def select(self, pt: np.ndarray | None = None, iv: np.ndarray | None = None) -> tuple:
        """The :func:`constraints` data for the joints ``pt`` (N + 1, K) at the grid points and
        ``iv`` (N, K) on the intervals (None: every joint), then the cubic's k1, k2, k3 on the
        end intervals for every joint."""
        def take(arr, idx):
            return arr if idx is None else np.take_along_axis(arr, idx, axis=1)
        d1s, d2s = self.d1[:-1], self.d2[:-1]
        d1e, d2e = self.d1[1:], self.d2[1:]
        return (self.ds, take(self.d1, pt), take(self.d2, pt), take(d1s, iv), take(d2s, iv),
                take(d1e, iv), take(d2e, iv), self.off, take(self.k1, iv), take(self.k2, iv),
                take(self.k3, iv), self.k1[self.ends], self.k2[self.ends], self.k3[self.ends])


def end_intervals(n: int) -> np.ndarray:
    """Indices of the first and last :data:`END_ROW_INTERVALS` of n intervals."""
    m = min(END_ROW_INTERVALS, n)
    return np.unique(np.concatenate([np.arange(m), np.arange(n - m, n)]))


def quartic(ds, v, a, h):
    """Coefficients c3, c4 of each interval's quartic (module doc) and the residual
    ds - h (v_i + v_i+1) / 2 + (a_i+1 - a_i) h^2 / 12 of reaching s_i+1 (zero in a solution)."""
    e = v[1:] - v[:-1] - a[:-1] * h
    f = a[1:] - a[:-1]
    c4 = (0.5 * h * f - e) / (2.0 * h**3)
    c3 = f / (6.0 * h) - 2.0 * c4 * h
    return c3, c4, ds - 0.5 * h * (v[:-1] + v[1:]) + f * h**2 / 12.0


def _joint_kinematics(t, v0, a0, c3, c4, off, k1, k2, k3):
    """Joint velocity, acceleration and jerk at the local time t of intervals starting at
    v0, a0 with the quartic's c3, c4, on the cubic k1, k2, k3 at offset off (any shapes that
    broadcast, or CasADi matrices of one shape)."""
    sig = off + v0 * t + 0.5 * a0 * t**2 + c3 * t**3 + c4 * t**4
    sd = v0 + a0 * t + 3.0 * c3 * t**2 + 4.0 * c4 * t**3
    sdd = a0 + 6.0 * c3 * t + 12.0 * c4 * t**2
    sddd = 6.0 * c3 + 24.0 * c4 * t
    q1 = k1 + 2.0 * k2 * sig + 3.0 * k3 * sig**2
    q2 = 2.0 * k2 + 6.0 * k3 * sig
    return q1 * sd, q2 * sd**2 + q1 * sdd, 6.0 * k3 * sd**3 + 3.0 * q2 * sd * sdd + q1 * sddd


def end_spreads(n: int, dof: int, lib):
    """Two functions for the rows inside the end intervals (E * len(END_ROW_TAUS) rows,
    interval-major): one takes an (N,) column to those rows (its end intervals' values, each
    repeated for every local time; times the local time if ``scaled``), the other an (E, dof)
    matrix (each row repeated); ``lib`` numpy or casadi (then (E * T, dof) matrices)."""
    ends, taus = end_intervals(n), END_ROW_TAUS
    pick = np.repeat(ends, len(taus))
    rows = np.repeat(np.arange(len(ends)), len(taus))
    scale = np.tile(taus, len(ends))
    if lib is np:
        return (lambda col, scaled=False: (col[pick] * (scale if scaled else 1.0))[:, None],
                lambda mat: mat[rows])
    pick, rows = pick.tolist(), rows.tolist()
    return (lambda col, scaled=False: casadi.repmat(
                col[pick] * casadi.DM(scale) if scaled else col[pick], 1, dof),
            lambda mat: mat[rows, :])


def constraints(data, v, a, h, rep, spreads):
    """The constraint rows, in numpy or CasADi (``rep`` turns an (N,) column into (N, K);
    ``spreads``: :func:`end_spreads`).

    ``data``: :meth:`PathData.select`. Returns, in the order of :data:`GROUPS`, the joint
    acceleration at the grid points (N + 1, K), the jerk at the start and the end of every
    interval and the limited kinds at its inner times (N, K each), the jerk of every joint
    inside the end intervals (E * len(END_ROW_TAUS), dof, interval-major), and last the
    position residual of :func:`quartic` (N,). All exact values of the :func:`compose` result.
    """
    ds, d1p, d2p, d1s, d2s, d1e, d2e, off, k1, k2, k3, ek1, ek2, ek3 = data
    c3, c4, gap = quartic(ds, v, a, h)
    V, A = rep(v), rep(a)
    d3 = 6.0 * k3
    v0, v1, a0, a1 = V[:-1, :], V[1:, :], A[:-1, :], A[1:, :]
    rows = [d2p * V**2 + d1p * A,
            d3 * v0**3 + 3.0 * d2s * v0 * a0 + d1s * rep(6.0 * c3),
            d3 * v1**3 + 3.0 * d2e * v1 * a1 + d1e * rep(6.0 * c3 + 24.0 * c4 * h)]
    for tau, kinds in INNER:
        at = _joint_kinematics(*(rep(col) for col in (tau * h, v[:-1], a[:-1], c3, c4, off)),
                               k1, k2, k3)
        rows += [at[kind] for kind in kinds]
    spread, spread_rows = spreads
    *_, je = _joint_kinematics(spread(h, True), *(spread(c) for c in (v[:-1], a[:-1], c3, c4,
                                                                       off)),
                               *(spread_rows(k) for k in (ek1, ek2, ek3)))
    return (*rows, je, gap)


def split(x: np.ndarray, n: int):
    """(v, a, h) from the NLP's x."""
    return x[: n + 1], x[n + 1: 2 * n + 2], x[2 * n + 2:]


def values(x: np.ndarray, data, n: int):
    """:func:`constraints` at x, in numpy."""
    v, a, h = split(x, n)
    return constraints(data, v, a, h, lambda col: np.asarray(col)[:, None],
                       end_spreads(n, data[-1].shape[1], np))


class _Stop(casadi.Callback):
    """IPOPT's iteration callback: stops the solve at the time cap or the deadline."""

    def __init__(self, nx: int, ng: int, npar: int) -> None:
        casadi.Callback.__init__(self)
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": npar, "f": 1}
        self.stop_at = float("inf")
        self.deadline = None
        self.stopped = ""
        self.construct("topp_jerk_stop", {})

    def get_n_in(self):
        return casadi.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return casadi.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        size = self.sizes.get(casadi.nlpsol_out(i), 0)
        return casadi.Sparsity.dense(size) if size else casadi.Sparsity(0, 0)

    def eval(self, arg):
        if time.monotonic() > self.stop_at:
            self.stopped = "time cap"
        elif self.deadline is not None and self.deadline.expired():
            self.stopped = "deadline"
        return [1 if self.stopped else 0]


_LOCAL = threading.local()
#: three entries per grid size (the problem, the first solve's and the re-solves' solvers,
#: about 9 MB together at 150 points): six grid sizes, those of the benchmark's 6 x 8 problems
_CACHE_SIZE = 18


def _cached(key, build):
    """``build()``, remembered per thread for the last :data:`_CACHE_SIZE` keys."""
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = OrderedDict()
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    cache[key] = build()
    if len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return cache[key]


def _problem(n: int, k: int, dof: int) -> dict:
    """The NLP of :func:`solver` and its derivatives (built once, for both solvers)."""
    sym = casadi.MX.sym
    v, a, h = sym("v", n + 1), sym("a", n + 1), sym("h", n)
    shapes = [(n, 1), (n + 1, k), (n + 1, k)] + [(n, k)] * 4 + [(n, 1)] + [(n, k)] * 3
    shapes += [(len(end_intervals(n)), dof)] * 3
    data = [sym(f"p{i}", *shape) for i, shape in enumerate(shapes)]
    rows = constraints(data, v, a, h, lambda col: casadi.repmat(col, 1, k),
                       end_spreads(n, dof, casadi))
    g = casadi.vertcat(*[casadi.vec(r) for r in rows])
    p = casadi.vertcat(*[casadi.vec(d) for d in data])
    x = casadi.vertcat(v, a, h)
    lam_f, lam_g = sym("lam_f"), sym("lam_g", g.shape[0])
    hess = casadi.triu(casadi.hessian(casadi.dot(lam_g, g), x)[0])  # the objective is linear
    return {"x": x, "p": p, "f": casadi.sum1(h), "g": g,
            "jac_g": casadi.Function("nlp_jac_g", [x, p], [g, casadi.jacobian(g, x)],
                                     ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": casadi.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                                        ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])}


def solver(n: int, k: int, dof: int, warm: bool = False):
    """(nlpsol, stop callback) for N = n intervals, k joints per point and dof joints in all,
    cached per thread (with the problem and its derivatives, which the first solve and the
    re-solves share).

    x = [v (n + 1), a (n + 1), h (n)]; p = the :meth:`PathData.select` arrays, column-major;
    g = the :func:`constraints` rows, column-major, residuals last.
    """
    def build():
        nlp = _cached((n, k, dof), lambda: _problem(n, k, dof))
        stop = _Stop(nlp["x"].shape[0], nlp["g"].shape[0], nlp["p"].shape[0])
        opts = {**_COMMON, **(_WARM if warm else _COLD), "iteration_callback": stop,
                "jac_g": nlp["jac_g"], "hess_lag": nlp["hess_lag"]}
        return casadi.nlpsol("topp_jerk", "ipopt", {m: nlp[m] for m in "xpfg"}, opts), stop
    return _cached((n, k, dof, warm), build)


def run(n, k, data, x0, lbx, ubx, lbg, ubg, time_cap, deadline, lam=None):
    """One IPOPT solve. Returns (x, stats, (lam_x, lam_g))."""
    nlp, stop = solver(n, k, data[-1].shape[1], lam is not None)
    p = np.concatenate([np.ravel(d, "F") for d in data])
    args = {"x0": np.clip(x0, lbx, ubx), "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
    if lam is not None:
        args.update(lam_x0=lam[0], lam_g0=lam[1])
    stop.stop_at, stop.deadline, stop.stopped = time.monotonic() + time_cap, deadline, ""
    sol = nlp(**args)
    stats = dict(nlp.stats())
    stats["stopped"] = stop.stopped
    return (np.asarray(sol["x"]).ravel(), stats,
            (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()))
