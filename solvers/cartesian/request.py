"""The Cartesian request as solvers see it, and how it becomes a Problem (lecture §1, §3, §5).

Pipeline of :func:`prepare` and :class:`CartesianContext`:

1. requested points -> :class:`solvers.cartesian.paths.Path` (lines eq. 3, arcs; orientation
   by SLERP eq. 7 or Z-Y-Z Euler eq. 4-6) with the path parameter s in [0, 1];
2. IK on a dense sample of the path, one continuous branch (seeded from ``request.seed``);
3. the time law s(t) (:mod:`solvers.cartesian.timelaw`): the points' times interpolated
   along the arc length, or derived from the joint limits;
4. per joint method (:meth:`CartesianContext.solve`): knots chosen **for that interpolant**
   (uniform: the smallest number of equidistant knots that meets the tolerance, by doubling
   then bisection on the count; adaptive: from each knot the longest step that still meets
   it, a search on the step length in the spirit of Taylor's bounded-deviation method,
   driven by the error model score ~ C h^p (p re-estimated from each good/bad bracket) and
   checked with :data:`REPORT_SAMPLES` per interval, then one pass dropping knots whose
   merged intervals still check, then a global dense re-check that bisects any interval
   still out of tolerance), IK at the
   knots (cached), the method on the knots with times t(s_k), and the dense FK check of
   :mod:`solvers.cartesian.deviation` (the requested pose at the same path parameter).

Deviation definition: the realised pose FK(q(t)) against the requested pose path(s(t)) at
the same path parameter, s(t) the time law the knots were timed with (at the knots: their
own path parameters). A method that re-times the knots (TOPPRA, Ruckig) is measured by the
distance to the closest path point instead, and is run separately on each stretch between
corners (where the requested tool is at rest) so that its spline does not round them.

Consequence worth knowing: the requested motion starts and ends at rest, while joint-linear
interpolation moves at constant speed between knots, so the same-parameter error of
``linear`` in the first and last knot interval shrinks only like h (not h^2): uniform knots
need about L / (4 tol) of them, adaptive knots are short there and long elsewhere.

Search limits: at most :data:`MAX_KNOTS` knots and :data:`MAX_SEARCH_SECONDS` per method (at
most a quarter of the remaining deadline); past them the best knots found are returned with
``within_tolerance = False`` and a note. The deadline is polled throughout.

Element-wise matrix interpolation (``orientation="matrix_diagnostic"``) is a diagnostic only:
``prepare`` succeeds (IK at the points only) and reports the orthonormality error in the
shared diagnostics, and every method result is NOT_APPLICABLE: no motion is ever planned
through non-rotations.

The Problem's ``positions``/``times`` are the IK solutions at the requested points and their
times (the initial knot choice); every method's knots include those points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from solvers.cartesian import deviation as dev
from solvers.cartesian import timelaw as tl
from solvers.cartesian.orientation import orthonormality_error
from solvers.cartesian.path_ik import KnotSolver, solve_path
from solvers.cartesian.paths import Path, Waypoint
from solvers.problem import Deadline, Diagnostic, Limits, MotionType, Problem, Solution, SolverError
from solvers.trajectory import Trajectory


@dataclass(frozen=True)
class CartesianPoint:
    position: np.ndarray  # (3,), m
    quaternion: np.ndarray  # (4,), x y z w, unit
    time: float | None = None  # s from the start
    shape: str = "line"  # "line" | "arc_through" | "arc_center"
    arc_via: np.ndarray | None = None  # (3,), m
    arc_center: np.ndarray | None = None  # (3,), m


@dataclass(frozen=True)
class CartesianRequest:
    points: tuple[CartesianPoint, ...]
    orientation: str = "slerp"  # "slerp" | "euler_zyz" | "matrix_diagnostic"
    knot_placement: str = "adaptive"  # "uniform" | "adaptive"
    position_tolerance: float = 1e-3  # m
    orientation_tolerance: float = 1e-2  # rad
    seed: np.ndarray | None = None  # (dof,), rad
    tool_frame: str | None = None


#: most knots any method gets (the search stops there and reports the best it found)
MAX_KNOTS = 2000
#: wall-clock budget of one method's knot search, s (the deadline is polled as well)
MAX_SEARCH_SECONDS = 10.0
#: dense samples per knot interval during the search and for the reported figure
SEARCH_SAMPLES = 16
REPORT_SAMPLES = 48
#: IK sample of the path: one per this many m of extent, 32..400 per segment
GRID_SPACING = 0.005
#: adaptive step search: score aimed at by the error model, relative resolution of the step
#: length (stop when good and bad steps are this close), most trials after the first success
STEP_TARGET = 0.97
STEP_RESOLUTION = 0.04
STEP_TRIALS = 6
#: dense samples of the local window checks of the adaptive step search
LOCAL_SAMPLES = REPORT_SAMPLES
#: a knot-count search (bisection of bad intervals, uniform doubling) stops early when its
#: score has not fallen below STALL_FACTOR x its best for STALL_ROUNDS rounds in a row
STALL_FACTOR = 0.9
STALL_ROUNDS = 3


def _dense_grid(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(path parameters, point index each sample leads to)."""
    parts, owner = [np.array([0.0])], [np.array([0])]
    for i, (a, b) in enumerate(zip(path.boundaries[:-1], path.boundaries[1:], strict=True)):
        n = int(np.clip(np.ceil(path.extents[i] / GRID_SPACING), 32, 400))
        parts.append(np.linspace(a, b, n + 1)[1:])
        owner.append(np.full(n, i + 1))
    s = np.concatenate(parts)
    s[-1] = 1.0
    return s, np.concatenate(owner)


def prepare(robot, request: CartesianRequest, limits: Limits, motion: MotionType,
            deadline: Deadline) -> tuple[Problem, list[Diagnostic]]:
    """Build the joint-space Problem for a Cartesian request.

    The returned Problem has ``cartesian`` set to a context object whose
    ``solve(method, problem) -> (Solution, solvers.plan.CartesianDeviation)`` runs a joint
    method on the IK knots it chooses for that method and measures the deviation; its
    ``positions``/``times`` are the IK knots of the initial knot choice. The diagnostics are
    shared ones (IK branch, residual, knot choice). Raises SolverError (reason
    UNREACHABLE_POSE / SINGULAR_PATH ...) for requests that cannot be planned at all, with
    the waypoint index and distance in the message.
    """
    if robot is None:
        raise SolverError("NOT_APPLICABLE", "Cartesian motion needs a robot model")
    if motion != MotionType.COORDINATED:
        err = SolverError("INVALID_MOTION_TYPE", "Cartesian waypoints are a continuous path "
                          "(lecture §2): every joint moves together along it, so the motion "
                          f"type must be coordinated (or unspecified), not {motion.value}")
        err.field = "motion_type"
        raise err
    ctx = CartesianContext(robot, request, limits, motion, deadline)
    problem = Problem(joint_names=tuple(robot.joint_names), positions=ctx.point_q,
                      limits=limits, times=ctx.point_t, velocities=None, motion=motion,
                      robot=robot, cartesian=ctx, deadline=deadline)
    return problem, list(ctx.shared)


@dataclass
class KnotSet:
    """What a joint method sees as ``problem.cartesian``: the knots it was given.

    ``s`` (k,) path parameters, ``times`` (k,) s (as in ``problem.times``), ``offset`` the
    absolute time of ``times[0]`` on the context's time law.
    """

    context: CartesianContext
    s: np.ndarray
    times: np.ndarray
    offset: float = 0.0

    def task_velocities(self) -> np.ndarray:
        """Requested tool velocity at the knots, (k, 6): (v m/s, omega rad/s), base frame."""
        return self.context.task_velocity_at(self.s, self.times + self.offset)


class CartesianContext:
    """The Cartesian side of one Plan call (immutable after construction, except caches)."""

    def __init__(self, robot, request: CartesianRequest, limits: Limits, motion: MotionType,
                 deadline: Deadline) -> None:
        self.robot, self.request, self.limits, self.motion = robot, request, limits, motion
        self.frame = request.tool_frame
        self.tol_p = float(request.position_tolerance)
        self.tol_o = float(request.orientation_tolerance)
        if not (self.tol_p > 0 and self.tol_o > 0):
            raise SolverError("INVALID_PATH", "Cartesian tolerances must be positive")
        waypoints = [Waypoint(np.asarray(p.position, float), np.asarray(p.quaternion, float),
                              p.shape or "line", p.arc_via, p.arc_center)
                     for p in request.points]
        self.path = Path(waypoints, request.orientation)
        self.planned = request.orientation != "matrix_diagnostic"
        self.chosen: dict[str, np.ndarray] = {}  # knots chosen per method (this plan)
        self._t_cache: dict[float, float] = {}  # time law t(s) at knots
        self._v_cache: dict[float, np.ndarray] = {}  # J^+ x_dot at knots
        self.errors = dev.PoseErrors(robot.task_mask)
        self.shared: list[Diagnostic] = []
        self.shared.append(Diagnostic(
            "cartesian_path", self.path.boundaries.tolist(), "",
            "segments " + ", ".join(s.shape for s in self.path.segments)
            + f"; orientation {request.orientation}; values: path parameter of each point "
            "(normalised arc length; 1 rad of rotation counts as 0.1 m)"))
        seed = None if request.seed is None else np.asarray(request.seed, float)
        if self.planned:
            s_grid, owner = _dense_grid(self.path)
        else:  # matrix diagnostic: the interior is not made of rotations, IK at the points
            s_grid, owner = self.path.boundaries.copy(), np.arange(len(request.points))
            self._matrix_diagnostics()
        deadline.check()
        p_grid, r_grid = self.path.poses(s_grid)
        q_grid, res, branch, source = solve_path(robot, self.frame, p_grid, r_grid, seed, owner)
        deadline.check()
        self.s_grid, self.q_grid = s_grid, q_grid
        self.branch = branch
        self.ik = KnotSolver(robot, self.frame, self.path, s_grid, q_grid)
        idx = np.searchsorted(s_grid, self.path.boundaries)
        self.point_q = q_grid[idx]
        self.shared.append(Diagnostic("ik_branch", [], "", branch or "(no branch indicators)"))
        self._uncontrolled(idx)
        self.shared.append(Diagnostic("ik_max_residual", [float(np.max(res))], "m|rad",
                                      f"largest task-space IK residual on the {len(s_grid)}-"
                                      f"sample path ({source})"))
        # time law
        stops = self.path.corners()
        given = [p.time for p in request.points]
        if any(t is not None for t in given):
            if any(t is None for t in given):
                missing = next(i for i, t in enumerate(given) if t is None)
                raise SolverError("INVALID_PATH", f"point {missing}: give a time on every "
                                  "Cartesian point or on none")
            self.timelaw = tl.from_point_times(np.array(given, float), self.path.boundaries,
                                               stops)
        else:
            edges = np.concatenate([[0.0], self.path.boundaries[stops], [1.0]])
            runs = list(zip(edges[:-1], edges[1:], strict=True))
            self.timelaw = tl.from_limits(s_grid, q_grid, runs, limits.max_velocity,
                                          limits.max_acceleration)
        self.point_t = (np.array(given, float) if given[0] is not None
                        else self.timelaw.time_of(self.path.boundaries))
        self.point_t[0] = 0.0
        self.shared.append(Diagnostic(
            "cartesian_time_law", [self.timelaw.duration], "s",
            self.timelaw.note + (f"; stops at points {stops.tolist()}" if len(stops) else "")))
        self.shared.append(Diagnostic(
            "knot_placement", [self.tol_p, self.tol_o], "m|rad",
            f"{request.knot_placement} knots chosen per method for the tolerance "
            "(values: position m, orientation rad); error = realised tool pose vs requested "
            "pose at the same path parameter s(t) of the time law, on a dense FK sample "
            f"({REPORT_SAMPLES} per knot interval)"))

    # ------------------------------------------------------------------ diagnostics
    def _uncontrolled(self, idx: np.ndarray) -> None:
        """Say so when the points ask for pose components the robot does not control."""
        free = [i for i in range(6) if i not in self.robot.task_mask]
        if not free:
            return
        p, rot = self.robot.fk_many(self.q_grid[idx], self.frame)
        p_req, rot_req = self.path.poses(self.path.boundaries)
        gap = np.array([np.abs(self.robot.pose_error_vector(p[i], rot[i], p_req[i],
                                                            rot_req[i])[free])
                        for i in range(len(idx))])
        axes = ("x", "y", "z", "rx", "ry", "rz")
        self.shared.append(Diagnostic(
            "uncontrolled_pose_error", gap.max(axis=0).tolist(), "m|rad",
            f"the robot controls only {[axes[i] for i in self.robot.task_mask]}: largest "
            f"difference at the points in the free components {[axes[i] for i in free]} "
            "(not planned, not counted in the deviation)"))

    def _matrix_diagnostics(self) -> None:
        worst, where = [], []
        for rot in self.path.rotations:
            err, u = rot.max_orthonormality_error()
            worst.append(err)
            where.append(u)
        self.shared.append(Diagnostic(
            "matrix_interpolation_orthonormality_error", worst, "",
            "largest ||M^T M - I||_F of element-wise interpolated rotation matrices per "
            f"segment (at segment parameters {np.round(where, 3).tolist()}); these are not "
            "rotations, so no motion is planned with this orientation interpolation"))

    # ------------------------------------------------------------------ reference
    def task_velocity_at(self, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(k, 6) requested tool velocity at path parameters s reached at times t."""
        return self.path.velocity(s) * self.timelaw.s_dot(t)[:, None]

    def joint_velocities(self, q: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Joint velocities (k, dof) realising the requested tool velocity: J_task^+ x_dot."""
        xd = self.task_velocity_at(s, t)[:, list(self.robot.task_mask)]
        if len(q) == 0:
            return np.empty_like(q)
        jac = np.stack([self.robot.task_jacobian(qi, self.frame) for qi in q])
        return np.einsum("kij,kj->ki", np.linalg.pinv(jac, rcond=1e-9), xd)

    def knot_times(self, s: np.ndarray) -> np.ndarray:
        """Absolute times (k,) of path parameters s on the time law, cached per value; the
        requested points keep their exact (given) times."""
        out = np.empty(len(s))
        missing = [i for i, si in enumerate(s) if float(si) not in self._t_cache]
        if missing:
            sm = np.asarray(s, float)[missing]
            tm = self.timelaw.time_of(sm)
            j = np.clip(np.searchsorted(self.path.boundaries, sm), 0,
                        len(self.path.boundaries) - 1)
            hit = self.path.boundaries[j] == sm
            tm[hit] = self.point_t[j[hit]]
            self._t_cache.update(zip(map(float, sm), map(float, tm), strict=True))
        for i, si in enumerate(s):
            out[i] = self._t_cache[float(si)]
        return out

    def knot_velocities(self, q: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """:meth:`joint_velocities` at knots (q = the IK knots, t = :meth:`knot_times`),
        cached per path parameter (both are functions of s alone)."""
        missing = [i for i, si in enumerate(s) if float(si) not in self._v_cache]
        if missing:
            vm = self.joint_velocities(q[missing], np.asarray(s, float)[missing],
                                       np.asarray(t, float)[missing])
            self._v_cache.update(zip((float(s[i]) for i in missing), vm, strict=True))
        return np.array([self._v_cache[float(si)] for si in s])

    def reference(self, t: np.ndarray):
        """Requested (positions (m,3), rotations (m,3,3), velocity (m,6)) at times t (m,)."""
        t = np.atleast_1d(np.asarray(t, float))
        s = self.timelaw.s(t)
        p, r = self.path.poses(s)
        return p, r, self.task_velocity_at(s, t)

    def cartesian_deviation(self, traj, knot_t=None, per_interval: int = REPORT_SAMPLES):
        """Measure any trajectory against the time law (the same-parameter definition)."""
        from solvers.plan import CartesianDeviation

        if knot_t is None:
            knot_t = traj.breaks
        m = dev.measure(self.robot, self.frame, self.path, self.errors, traj,
                        np.asarray(knot_t, float), dev.time_mapping(self.path, self.timelaw.s),
                        per_interval)
        return m, CartesianDeviation(m.max_position, m.max_orientation,
                                     m.score(self.tol_p, self.tol_o) <= 1.0, len(knot_t),
                                     m.s_of_max)

    # ------------------------------------------------------------------ per method
    def solve(self, method, problem: Problem):
        """Choose knots for ``method``, run it, measure: (Solution, CartesianDeviation)."""
        if not self.planned:
            raise SolverError("NOT_APPLICABLE", "orientation interpolation matrix_diagnostic "
                              "is a diagnostic only (its matrices are not rotations): no "
                              "motion is planned; see matrix_interpolation_orthonormality_error",
                              not_applicable=True)
        if method.cartesian_knots == "integrate":
            return self._solve_integrator(method, problem)
        search = _KnotSearch(self, method, problem)
        out = search.run(self.request.knot_placement, self.chosen.get(method.reuses_knots_of))
        self.chosen[method.name] = np.array(
            next(d.values for d in out[0].diagnostics if d.name == "cartesian_knots"))
        return out

    def _solve_integrator(self, method, problem):
        """Run a path integrator; with ``steps = 0`` (auto) double the step count from 16
        until the measured deviation meets the tolerance (at most 4096 steps), keeping the
        best; damping-limited errors (near singularities) stop the doubling early."""
        knots = KnotSet(self, self.path.boundaries, self.point_t)
        auto = float(problem.options.get("steps", 0)) == 0
        steps = 16 if auto else int(problem.options["steps"])
        best = None
        while True:
            problem.deadline.check()
            opts = {**dict(problem.options), "steps": steps}
            sol = method.solve(replace(problem, cartesian=knots, options=opts))
            m, d = self.cartesian_deviation(sol.trajectory)
            if best is None or m.score(self.tol_p, self.tol_o) < best[2] * 0.9:
                best = (sol, d, m.score(self.tol_p, self.tol_o))
            elif auto:  # no longer improving: damping, not the step size, limits it
                break
            if not auto or d.within_tolerance or steps >= 4096:
                break
            steps *= 2
        sol, d, _ = best
        sol.diagnostics.append(Diagnostic(
            "cartesian_deviation_definition", [], "",
            "dense FK of the integrated trajectory vs the requested pose at the same path "
            f"parameter, {REPORT_SAMPLES} samples per integration step"
            + (" (step count chosen for the tolerance)" if auto else "")))
        return sol, d


@dataclass
class _Trial:
    s: np.ndarray
    solution: Solution
    measure: dev.Measure
    score: float
    mode: str


class _KnotSearch:
    """Knot selection for one method (uniform or adaptive), with dense re-checks."""

    def __init__(self, ctx: CartesianContext, method, problem: Problem) -> None:
        self.ctx, self.method, self.problem = ctx, method, problem
        self.started = time.perf_counter()
        # leave time for the other methods of the plan: at most a quarter of what is left
        remaining = problem.deadline.remaining()
        self.budget = MAX_SEARCH_SECONDS if remaining is None else max(
            0.0, min(MAX_SEARCH_SECONDS, 0.25 * remaining))
        self.evaluations = 0
        self.best: _Trial | None = None
        self.out_of_budget = False
        self.point_s = ctx.path.boundaries
        self._nearest_map = None
        self.split_at_stops = False
        self.refusals: list[str] = []
        self.refuses_velocities = False
        self.stalled: str | None = None  # why a search stopped early (error not improving)
        self.stop_s = ctx.path.boundaries[ctx.path.corners()]

    # -------------------------------------------------------------- one trial
    def _budget_left(self) -> bool:
        self.ctx_deadline_check()
        if time.perf_counter() - self.started > self.budget:
            self.out_of_budget = True
        return not self.out_of_budget

    def ctx_deadline_check(self) -> None:
        self.problem.deadline.check()

    def _run(self, s: np.ndarray, exact_velocities: bool = False):
        """Run the method on knots s; returns (solution, absolute knot times).

        ``exact_velocities``: give the requested joint velocities J^+ x_dot at every knot as
        ``problem.velocities`` (local windows: their ends are not at rest).
        """
        ctx = self.ctx
        q = ctx.ik(s)
        t_abs = ctx.knot_times(s)  # the requested points keep their exact times
        t0 = t_abs[0]
        t_rel = t_abs - t0
        vel = ctx.knot_velocities(q, s, t_abs) if exact_velocities else None
        self.evaluations += 1
        if self.split_at_stops:
            return self._run_split(s, q, t_abs), t_abs
        sub = replace(self.problem, positions=q, times=t_rel, velocities=vel,
                      cartesian=KnotSet(ctx, s, t_rel, t0))
        return self.method.solve(sub), t_abs

    def _run_split(self, s: np.ndarray, q: np.ndarray, t_abs: np.ndarray) -> Solution:
        """The method run separately on each stretch between stops, chained in time.

        The requested tool is at rest at every corner, so a method that re-times its own
        spline (which would round the corner) is run on each corner-free stretch instead.
        """
        ctx = self.ctx
        cuts = [0] + [int(np.searchsorted(s, b)) for b in self.stop_s] + [len(s) - 1]
        parts, times, diags = [], [0.0], []
        offset = 0.0
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if b <= a:
                continue
            sl = slice(a, b + 1)
            t_rel = t_abs[sl] - t_abs[a]
            sub = replace(self.problem, positions=q[sl], times=t_rel, velocities=None,
                          cartesian=KnotSet(ctx, s[sl], t_rel, t_abs[a]))
            sol = self.method.solve(sub)
            parts.append(sol.trajectory)
            wt = sol.waypoint_times if sol.waypoint_times is not None else np.linspace(
                0.0, sol.trajectory.duration, b - a + 1)
            times.extend(offset + np.asarray(wt[1:], float))
            offset += sol.trajectory.duration
            diags.extend(sol.diagnostics)
        diags.append(Diagnostic("cartesian_stretches", list(self.stop_s), "",
                                "the method was run separately between the stops at these "
                                "path parameters (corners, where the tool is at rest)"))
        return Solution(Trajectory.concatenate(parts), diags, np.array(times))

    def _mapping(self, sol: Solution, s: np.ndarray, t_abs: np.ndarray):
        """(mode, mapping, interval times) for measuring ``sol``'s trajectory."""
        ctx = self.ctx
        traj = sol.trajectory
        t_rel = t_abs - t_abs[0]
        wt = sol.waypoint_times
        same_times = wt is not None and len(wt) == len(s) and np.allclose(wt, t_rel, atol=1e-9)
        same_span = abs(traj.duration - t_rel[-1]) <= 1e-6 * max(1.0, t_rel[-1])
        if same_times or (wt is None and same_span):
            def s_of_t(t, t0=t_abs[0]):
                return ctx.timelaw.s(np.asarray(t) + t0)
            return "time_law", dev.time_mapping(ctx.path, s_of_t), t_rel
        # the method re-timed the knots (or left them): the same parameter is undefined,
        # compare with the nearest path point, grouped by knot interval along the path
        if wt is not None and len(wt) == len(s) and np.all(np.diff(wt) > 0):
            return "retimed", self._nearest(), np.asarray(wt, float)
        return "nearest", self._nearest(), np.linspace(0.0, traj.duration, len(s))

    def _nearest(self):
        if self._nearest_map is None:
            self._nearest_map = dev.nearest_mapping(self.ctx.path, self.ctx.errors.pos_axes)
        return self._nearest_map

    def trial(self, s: np.ndarray, per_interval: int = SEARCH_SAMPLES) -> _Trial:
        try:
            sol, t_abs = self._run(s)
        except SolverError as err:
            if self.best is None:  # the method cannot run on these knots at all
                raise
            # it refuses this knot set (too many knots, ...): a failed trial, keep the best
            inf = np.full(len(s) - 1, np.inf)
            self.refusals.append(f"{len(s)} knots: {err.reason}")
            return _Trial(s, self.best.solution,
                          dev.Measure(inf, inf, np.inf, np.inf, 0.0, 0), np.inf, "refused")
        mode, mapping, t_int = self._mapping(sol, s, t_abs)
        m = dev.measure(self.ctx.robot, self.ctx.frame, self.ctx.path, self.ctx.errors,
                        sol.trajectory, t_int, mapping, per_interval,
                        None if mode == "time_law" else s)
        tr = _Trial(s, sol, m, m.score(self.ctx.tol_p, self.ctx.tol_o), mode)
        if self.best is None or _better(tr, self.best):
            self.best = tr
        return tr

    # -------------------------------------------------------------- uniform
    def uniform_knots(self, m: int) -> np.ndarray:
        b = self.point_s
        parts = []
        for a, c in zip(b[:-1], b[1:], strict=True):
            n = max(1, int(np.ceil(m * (c - a) - 1e-9)))
            parts.append(np.linspace(a, c, n + 1)[:-1])
        return np.concatenate(parts + [[1.0]])

    def uniform(self, limit: int = MAX_KNOTS) -> _Trial | None:
        """Smallest uniform count meeting the tolerance (doubling, then bisection), searched
        up to ``limit`` knots; None when ``limit < MAX_KNOTS`` and nothing up to it does."""
        m, lo, hi, hi_trial = 1, 0, None, None
        best, stale = np.inf, 0
        while self._budget_left():
            s = self.uniform_knots(m)
            if len(s) > limit and limit < MAX_KNOTS:  # try the largest count under the limit
                while m > lo + 1 and len(self.uniform_knots(m)) > limit:
                    m -= 1
                s = self.uniform_knots(m)
                if m <= lo or len(s) > limit:
                    return None
                tr = self.trial(s)
                if tr.score > 1.0:
                    return None
                hi, hi_trial = m, tr
                break
            tr = self.trial(s)
            if tr.score <= 1.0:
                hi, hi_trial = m, tr
                break
            lo = m
            if len(s) >= MAX_KNOTS or tr.mode == "refused":  # more knots will not help
                break
            stale = 0 if tr.score < STALL_FACTOR * best else stale + 1
            best = min(best, tr.score)
            if stale >= STALL_ROUNDS:
                self.stalled = f"doubling stopped at {len(s)} uniform knots"
                break
            m = min(2 * m, MAX_KNOTS)
        if hi is None:
            return None if limit < MAX_KNOTS else self.best
        while hi - lo > 1 and self._budget_left():
            mid = (lo + hi) // 2
            tr = self.trial(self.uniform_knots(mid))
            if tr.score <= 1.0:
                hi, hi_trial = mid, tr
            else:
                lo = mid
        return hi_trial

    # -------------------------------------------------------------- adaptive
    def _local_score(self, prev: float | None, a: float, b: float) -> float:
        """Score (<= 1: within tolerance) of the interval [a, b], the method run on a local
        window (its neighbours prev and b + (b - a)); inf when the method cannot run there."""
        nxt = min(1.0, b + (b - a))
        window = ([prev] if prev is not None else []) + [a, b] + ([nxt] if nxt > b else [])
        s = np.array(window)
        try:
            if self.refuses_velocities:
                raise SolverError("NOT_APPLICABLE", "refused moving ends before")
            sol, t_abs = self._run(s, exact_velocities=True)
        except SolverError as err:  # the method refuses moving ends: try it at rest
            try:
                sol, t_abs = self._run(s)
            except SolverError:
                return np.inf
            # a method that is NOT_APPLICABLE with velocities but runs at rest (the
            # stop-at-every-knot ones) will refuse them on every window: skip the attempt
            self.refuses_velocities = self.refuses_velocities or err.not_applicable
        mode, mapping, t_int = self._mapping(sol, s, t_abs)
        k = 1 if prev is not None else 0
        m = dev.measure(self.ctx.robot, self.ctx.frame, self.ctx.path, self.ctx.errors,
                        sol.trajectory, t_int[k:k + 2], mapping, LOCAL_SAMPLES)
        return m.score(self.ctx.tol_p, self.ctx.tol_o)

    def _local_ok(self, prev: float | None, a: float, b: float) -> bool:
        """Does the interval [a, b] meet the tolerance, the method run on a local window?"""
        return self._local_score(prev, a, b) <= 1.0

    def _longest_step(self, prev: float | None, cur: float, h: float, rest: float,
                      order: float, min_step: float) -> tuple[float, float | None, float]:
        """Longest step from ``cur`` meeting the tolerance: (good, bad or None, order).

        Every accepted step was checked (score <= 1). The trial lengths come from the error
        model score(h) ~ C h^p (p = ``order``, re-estimated from each bracket): extrapolated
        from one checked step, interpolated in log-log between a good and a bad one; the
        search stops when good and bad are within :data:`STEP_RESOLUTION` of each other, or
        when the model says the good step cannot grow by more than that.
        """
        def predict(h0, e0):  # step where the model reaches the target score
            if not np.isfinite(e0):
                return 0.5 * h0
            if e0 <= 0.0:
                return 4.0 * h0
            return h0 * (STEP_TARGET / e0) ** (1.0 / order)

        h = min(h, rest)
        e = self._local_score(prev, cur, cur + h)
        good = bad = None
        e_good = e_bad = None
        if e <= 1.0:
            good, e_good = h, e
        else:
            bad, e_bad = h, e
            first_h, first_e, shrinks = h, e, 0
            while good is None:  # shrink until a step meets the tolerance
                if bad <= min_step:
                    return bad, None, order
                if shrinks >= STALL_ROUNDS and not e_bad < STALL_FACTOR * first_e:
                    # shorter steps do not help (the method leaves the path whatever the
                    # step): keep the first step, the global re-check bisects if it can
                    return first_h, None, order
                shrinks += 1
                trial = float(np.clip(predict(bad, e_bad), bad / 8.0, bad / 1.25))
                trial = max(trial, min(min_step, bad))
                e = self._local_score(prev, cur, cur + trial)
                if e <= 1.0:
                    good, e_good = trial, e
                else:
                    bad, e_bad = trial, e
        for _ in range(STEP_TRIALS):
            if good >= rest:
                break
            if bad is not None and bad <= good * (1.0 + STEP_RESOLUTION):
                break
            if bad is None:  # far below the tolerance: at least double (the model may be
                # wrong there, e.g. first order near a rest point), at most quadruple
                floor = 2.0 * good if e_good < 0.5 else good
                trial = float(np.clip(predict(good, e_good), floor, 4.0 * good))
                if trial <= good * (1.0 + STEP_RESOLUTION):
                    break  # the model says the step is (nearly) as long as it can be
            else:
                if np.isfinite(e_bad) and e_good > 0.0 and e_bad > e_good:
                    p = np.log(e_bad / e_good) / np.log(bad / good)
                    order = float(np.clip(p, 1.0, 4.0))
                    trial = good * (STEP_TARGET / e_good) ** (1.0 / order)
                else:
                    trial = 0.5 * (good + bad)
                gap = bad - good  # stay inside the bracket, not at its ends
                trial = float(np.clip(trial, good + 0.1 * gap, bad - 0.1 * gap))
            trial = min(trial, rest)
            e = self._local_score(prev, cur, cur + trial)
            if e <= 1.0:
                good, e_good = trial, e
            else:
                bad, e_bad = trial, e
        return good, bad, order

    def greedy(self) -> np.ndarray:
        """From each knot, the longest step meeting the tolerance (error-model search of the
        step length, :meth:`_longest_step`)."""
        b = self.point_s
        knots = [0.0]
        prev = None
        h = float(np.min(np.diff(b)))
        min_step = 1.0 / MAX_KNOTS
        order = 2.0
        for a_seg, b_seg in zip(b[:-1], b[1:], strict=True):
            cur = a_seg
            while b_seg - cur > 1e-12:
                if not self._budget_left() or len(knots) >= MAX_KNOTS:
                    return np.unique(np.concatenate([knots, self.point_s[self.point_s > cur]]))
                rest = b_seg - cur
                good, bad, order = self._longest_step(prev, cur, h, rest, order, min_step)
                if good < rest and rest - good < 0.05 * good:  # a sliver would be left
                    # before the point: reach the point in one step if that checks, else
                    # keep the sliver (near a rest point, where the error of a step ending
                    # there grows like h, a short last interval is what works)
                    # (a step no longer than the rest already failed: do not try it)
                    if (bad is None or bad > rest) and self._local_ok(prev, cur, b_seg):
                        good = rest
                prev = cur
                cur = b_seg if good >= rest else cur + good
                knots.append(cur)
                h = good
            knots[-1] = b_seg
        return self._merge(np.unique(np.array(knots)))

    def _merge(self, knots: np.ndarray) -> np.ndarray:
        """One pass dropping every search knot whose two intervals, merged, still check
        (the error is not monotone in the step length: a longer step can pass)."""
        keep = [knots[0]]
        fixed = set(map(float, self.point_s))
        i = 1
        while i < len(knots) - 1:
            if (float(knots[i]) not in fixed and self._budget_left()
                    and self._local_ok(keep[-2] if len(keep) > 1 else None, keep[-1],
                                       knots[i + 1])):
                i += 1  # knots[i] dropped; the merged interval ends at knots[i + 1]
                continue
            keep.append(knots[i])
            i += 1
        keep.append(knots[-1])
        return np.array(keep)

    def refine(self, s: np.ndarray, per_interval: int = SEARCH_SAMPLES) -> _Trial:
        """Dense global re-check; bisect every interval still out of tolerance (Taylor)."""
        tr = self.trial(s, per_interval)
        best, stale = tr.score, 0
        while (tr.score > 1.0 and tr.mode != "refused" and len(tr.s) < MAX_KNOTS
               and self._budget_left()):
            bad = tr.measure.interval_scores(self.ctx.tol_p, self.ctx.tol_o) > 1.0
            if not np.any(bad):
                break
            mids = 0.5 * (tr.s[:-1] + tr.s[1:])[bad]
            tr = self.trial(np.unique(np.concatenate([tr.s, mids])), per_interval)
            stale = 0 if tr.score < STALL_FACTOR * best else stale + 1
            best = min(best, tr.score)
            if stale >= STALL_ROUNDS and tr.score > 1.0:
                self.stalled = f"bisection stopped at {len(tr.s)} knots"
                break
        return tr

    # -------------------------------------------------------------- entry
    def run(self, placement: str, reuse: np.ndarray | None = None):
        if reuse is not None:  # the knots of the spline this method re-times
            tr = self.trial(reuse, REPORT_SAMPLES)
            if tr.score <= 1.0:
                return self._result(tr, placement + " (knots of the re-timed spline)")
        first = self.trial(self.point_s)
        if first.mode != "time_law" and len(self.stop_s):
            # re-timing method on a path with corners: run it between the stops
            self.split_at_stops = True
            self.best = None
            first = self.trial(self.point_s)
        if placement == "uniform":
            chosen = first if first.score <= 1.0 else self.uniform()
        elif first.score <= 1.0:
            chosen = first
        elif first.mode == "time_law":
            chosen = self.refine(self.greedy())
            # the step search is exact for local interpolants (linear, Hermite); for a global
            # one (the C2 spline) its local windows are an approximation, so check that no
            # uniform choice with fewer knots exists (searched only below that count)
            if chosen.score <= 1.0 and len(chosen.s) > 2 and self._budget_left():
                even = self.uniform(limit=len(chosen.s) - 1)
                if even is not None and _better(even, chosen):
                    chosen = even
            elif chosen.score > 1.0 and self._budget_left():
                # not met on the step-searched knots (e.g. a method that re-times many
                # knots): uniform counts may still do better (cheap now it stops on a stall)
                even = self.uniform()
                if even is not None and _better(even, chosen):
                    chosen = even
        else:  # the method re-times or leaves the path: local windows mean nothing;
            # bisection only halves, so it can need more knots than uniform: take the fewer
            bisected = self.refine(self.point_s)
            even = self.uniform() if self._budget_left() else None
            chosen = even if even is not None and _better(even, bisected) else bisected
        if chosen.score > 1.0 and self.best is not None and self.best.score < chosen.score:
            chosen = self.best
        # the reported figure: a denser check of the chosen knots
        final = self.trial(chosen.s, REPORT_SAMPLES)
        if final.score > 1.0 and chosen.score <= 1.0 and self._budget_left():
            final = self.refine(chosen.s, REPORT_SAMPLES)
        return self._result(final, placement)

    def _result(self, tr: _Trial, placement: str):
        from solvers.plan import CartesianDeviation

        sol = tr.solution
        within = tr.score <= 1.0
        notes = []
        if self.refusals:
            notes.append("the method refused some knot sets (" + "; ".join(self.refusals[:3])
                         + ")")
        if not within:
            notes.append("the tolerance was NOT met: best knots found are returned"
                         + (" (search budget exhausted)" if self.out_of_budget else "")
                         + (f" (the search stopped early: the error did not fall by "
                            f"{1 - STALL_FACTOR:.0%} in {STALL_ROUNDS} rounds of more knots; "
                            f"{self.stalled})" if self.stalled else "")
                         + (f" (knot cap {MAX_KNOTS})" if len(tr.s) >= MAX_KNOTS else ""))
        definition = {
            "time_law": "realised vs requested pose at the same path parameter s(t)",
            "retimed": "the method re-timed the knots (same geometry, its own times): "
                       "distance to the closest path point, orientation there",
            "refused": "the method refused these knots",
            "nearest": "the method leaves the knot timing: distance to the closest path point "
                       "(weaker than the same-parameter error)",
        }[tr.mode]
        diags = list(sol.diagnostics)
        diags.append(Diagnostic("cartesian_knots", tr.s.tolist(), "",
                                f"{placement} knots, path parameters ({len(tr.s)} knots, "
                                f"{self.evaluations} method runs in the search)"))
        diags.append(Diagnostic(
            "cartesian_deviation", [tr.measure.max_position, tr.measure.max_orientation],
            "m|rad", f"{definition}; dense FK, {REPORT_SAMPLES} samples per knot interval"
            + ("; " + "; ".join(notes) if notes else "")))
        wt = None
        if sol.waypoint_times is not None and len(sol.waypoint_times) == len(tr.s):
            idx = np.searchsorted(tr.s, self.point_s)
            if np.allclose(tr.s[np.clip(idx, 0, len(tr.s) - 1)], self.point_s):
                wt = np.asarray(sol.waypoint_times, float)[idx]
        out = Solution(sol.trajectory, diags, wt)
        if hasattr(sol, "path_deviation"):
            try:
                out.path_deviation = sol.path_deviation
            except AttributeError:
                pass
        return out, CartesianDeviation(tr.measure.max_position, tr.measure.max_orientation,
                                       within, len(tr.s), tr.measure.s_of_max)


def _better(a: _Trial, b: _Trial) -> bool:
    """a is better than b: within tolerance with fewer knots, else a smaller error."""
    if a.score <= 1.0 and b.score <= 1.0:
        return len(a.s) < len(b.s)
    if a.score <= 1.0 or b.score <= 1.0:
        return a.score <= 1.0
    return a.score < b.score


__all__ = ["CartesianContext", "CartesianPoint", "CartesianRequest", "KnotSet", "prepare",
           "orthonormality_error"]
