"""The requested Cartesian motion, prepared once per Plan (lecture §1, §3, §5).

:func:`prepare` turns a :class:`~solvers.cartesian.request.CartesianRequest` into the joint-space
:class:`~solvers.problem.Problem` and its :class:`CartesianReference`:

1. requested points -> :class:`solvers.cartesian.paths.Path` (lines eq. 3, arcs; orientation
   by SLERP eq. 7 or Z-Y-Z Euler eq. 4-6) with the path parameter s in [0, 1];
2. IK on a dense sample of the path, one continuous branch (seeded from ``request.seed``);
3. the time law s(t) (:mod:`solvers.cartesian.timelaw`): the points' times interpolated
   along the arc length, or derived from the joint limits.

Methods never see the reference's search side: :mod:`solvers.cartesian.knot_search` picks
knots, builds :class:`CartesianKnots` (path parameters, times, requested tool velocities) and
runs the method on them; the reference only answers functions of s and t.

Element-wise matrix interpolation (``orientation="matrix_diagnostic"``) is a diagnostic only:
``prepare`` succeeds (IK at the points only) and reports the orthonormality error in the
shared diagnostics, and every method result is NOT_APPLICABLE: no motion is ever planned
through non-rotations.

The Problem's ``positions``/``times`` are the IK solutions at the requested points and their
times (the initial knot choice); every method's knots include those points.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from solvers.cartesian import deviation as dev
from solvers.cartesian import timelaw as tl
from solvers.cartesian.checker import Checker, PoseErrors
from solvers.cartesian.path_ik import KnotSolver, solve_path
from solvers.cartesian.paths import Path, Waypoint
from solvers.cartesian.request import CartesianRequest
from solvers.problem import Deadline, Diagnostic, Limits, MotionType, Problem, Reason, SolverError

#: IK sample of the path: one per this many m of extent, 32..400 per segment
GRID_SPACING = 0.005
#: dense samples per knot interval of the reported figure
REPORT_SAMPLES = 32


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



class CartesianReference:
    """The requested Cartesian motion, prepared once per Plan: what every method is measured
    against and what the knot search draws knots from.

    Path (geometry, s in [0, 1]), time law s(t), the IK joint path on a dense grid of s with
    its branch, IK at any path parameter (cached), the knot times t(s) and requested joint
    velocities J^+ x_dot at knots (cached), the :class:`~solvers.cartesian.checker.Checker`
    and the :class:`~solvers.cartesian.deviation.Tolerance`. Read-only for the methods (they
    receive :class:`CartesianKnots`); the caches only memoise functions of s.
    """

    def __init__(self, robot, request: CartesianRequest, limits: Limits, motion: MotionType,
                 deadline: Deadline) -> None:
        self.robot, self.request, self.limits, self.motion = robot, request, limits, motion
        self.frame = request.tool_frame
        self.tol_p = float(request.position_tolerance)
        self.tol_o = float(request.orientation_tolerance)
        if not (self.tol_p > 0 and self.tol_o > 0):
            raise SolverError(Reason.INVALID_PATH, "Cartesian tolerances must be positive")
        waypoints = [Waypoint(np.asarray(p.position, float), np.asarray(p.quaternion, float),
                              p.shape or "line", p.arc_via, p.arc_center)
                     for p in request.points]
        self.path = Path(waypoints, request.orientation)
        self.planned = request.orientation != "matrix_diagnostic"
        self.tolerance = dev.Tolerance(self.tol_p, self.tol_o,
                                       float(request.timing_tolerance or 0.0))
        # (knots, search score) chosen per method in this plan, and the methods searching
        # (side by side: a method that follows another waits for its knots)
        self.chosen: dict[str, tuple[np.ndarray, float]] = {}
        self.searching: set[str] = set()
        self._t_cache: dict[float, float] = {}  # time law t(s) at knots
        self._v_cache: dict[float, np.ndarray] = {}  # J^+ x_dot at knots
        self.errors = PoseErrors(robot.task_mask)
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
        self.ik = KnotSolver(robot, self.frame, self.path, s_grid, q_grid,
                             (self.errors, self.tol_p, self.tol_o) if self.planned else None)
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
                raise SolverError(Reason.INVALID_PATH, f"point {missing}: give a time on every "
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
        self.checker = Checker(robot, self.frame, self.path, self.errors, self.timelaw.s,
                                   self.timelaw.s_dot, self.timelaw.duration)
        self.shared.append(Diagnostic(
            "knot_placement", [self.tol_p, self.tol_o, self.tolerance.timing], "m|rad|m",
            f"{request.knot_placement} knots chosen per method for the tolerance (values: "
            "path position m, path orientation rad, timing position m, 0 = not bounded); "
            "path deviation = distance from the realised tool position to the nearest point "
            "of the requested path (near the same-parameter point), orientation error there; "
            "timing deviation = error at the same path parameter s(t) of the time law; dense "
            f"FK sample ({REPORT_SAMPLES} per knot interval), every local maximum refined"))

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
        jac = self.robot.jacobians(q, self.frame)[:, list(self.robot.task_mask)]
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

    def pose_at(self, t: np.ndarray):
        """Requested (positions (m,3), rotations (m,3,3), velocity (m,6)) at times t (m,)."""
        t = np.atleast_1d(np.asarray(t, float))
        s = self.timelaw.s(t)
        p, r = self.path.poses(s)
        return p, r, self.task_velocity_at(s, t)


def prepare(robot, request: CartesianRequest, limits: Limits, motion: MotionType,
            deadline: Deadline) -> tuple[Problem, list[Diagnostic]]:
    """Build the joint-space Problem of a Cartesian request; its ``cartesian`` is the
    :class:`CartesianReference`, its ``positions``/``times`` the IK knots at the requested
    points. The diagnostics are shared ones (IK branch, residual, time law, knot choice).
    Raises SolverError (UNREACHABLE_POSE / SINGULAR_PATH ...) for requests that cannot be
    planned at all, with the waypoint index and distance in the message.
    """
    if robot is None:
        raise SolverError(Reason.NOT_APPLICABLE, "Cartesian motion needs a robot model")
    if motion != MotionType.COORDINATED:
        raise SolverError(Reason.INVALID_MOTION_TYPE, "Cartesian waypoints are a continuous path "
                          "(lecture §2): every joint moves together along it, so the motion "
                          f"type must be coordinated (or unspecified), not {motion.value}",
                          field="motion_type")
    ref = CartesianReference(robot, request, limits, motion, deadline)
    problem = Problem(joint_names=tuple(robot.joint_names), positions=ref.point_q,
                      limits=limits, times=ref.point_t, velocities=None, motion=motion,
                      robot=robot, cartesian=ref, deadline=deadline)
    return problem, list(ref.shared)


@dataclass(frozen=True)
class CartesianKnots:
    """What a method run on Cartesian knots is given (``Problem.knots``).

    s : (k,) path parameters of the knots; times : (k,) s, as ``Problem.times``; offset : the
    absolute time of ``times[0]`` on the requested time law; task_velocities : (k, 6) the
    requested tool velocity at the knots (v m/s, omega rad/s, base frame; computed when first
    asked for: few methods use it); reference : the requested motion, for methods that follow
    the path themselves (resolved rate).
    """

    reference: CartesianReference
    s: np.ndarray
    times: np.ndarray
    offset: float

    @cached_property
    def task_velocities(self) -> np.ndarray:
        return self.reference.task_velocity_at(self.s, self.times + self.offset)
