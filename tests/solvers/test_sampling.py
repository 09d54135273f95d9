"""Sampling density of Cartesian paths (lecture §5): how many knots, where, for which error.

Oracles: the 2-DOF planar arm's closed-form forward and inverse kinematics (l1 = 1.0 m,
l2 = 0.8 m, elbow-up branch), the analytic line (eq. 3), and numpy's own linear
interpolation, independent of the pipeline's IK, FK and interpolants.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import solvers.cartesian.request as creq
from solvers.cartesian.request import CartesianPoint, CartesianRequest, prepare
from solvers.kinematics.model import get_robot
from solvers.methods import METHODS, Method
from solvers.plan import plan
from solvers.problem import Deadline, MotionType, Solution
from solvers.trajectory import Trajectory

L1, L2 = 1.0, 0.8
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
# a line passing close to full extension (reach 1.8 m): q2 goes down to ~0.2 rad at the ends
NEAR_SINGULAR = (np.array([1.78, -0.2, 0.0]), np.array([1.78, 0.2, 0.0]))


def fk_planar(q: np.ndarray) -> np.ndarray:
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack([L1 * np.cos(q1) + L2 * np.cos(q12), L1 * np.sin(q1) + L2 * np.sin(q12)],
                    axis=1)


def ik_planar_elbow_up(xy: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    q2 = np.arccos(np.clip(c2, -1.0, 1.0))
    q1 = np.arctan2(y, x) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    return np.stack([q1, q2], axis=1)


def _prepare(placement: str, tol: float, points=NEAR_SINGULAR):
    robot = get_robot("planar_2dof")
    req = CartesianRequest(tuple(CartesianPoint(p, IDENTITY) for p in points),
                           knot_placement=placement, position_tolerance=tol)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    return problem


def _independent_linear_error(problem, n_knots: int, samples: int = 20000) -> float:
    """Same-parameter error of joint-linear interpolation through n equidistant knots,
    every step computed here: closed-form IK, np.interp, closed-form FK, eq. 3."""
    a, b = NEAR_SINGULAR
    law = problem.cartesian.timelaw
    s_knots = np.linspace(0.0, 1.0, n_knots)
    q_knots = ik_planar_elbow_up((a + s_knots[:, None] * (b - a))[:, :2])
    t_knots = law.time_of(s_knots)
    t = np.linspace(0.0, t_knots[-1], samples)
    q = np.stack([np.interp(t, t_knots, q_knots[:, j]) for j in range(2)], axis=1)
    requested = (a + law.s(t)[:, None] * (b - a))[:, :2]
    return float(np.max(np.linalg.norm(fk_planar(q) - requested, axis=1)))


def test_planar_closed_form_matches_the_model():
    robot = get_robot("planar_2dof")
    q = np.array([[0.3, 0.7], [-1.0, 2.0]])
    np.testing.assert_allclose(robot.fk_many(q)[0][:, :2], fk_planar(q), atol=1e-12)


@pytest.mark.parametrize("method", ["linear", "cubic_spline", "cubic_heuristic"])
def test_adaptive_needs_fewer_knots_than_uniform_near_a_singularity(method):
    tol = 1e-4
    counts = {}
    for placement in ("uniform", "adaptive"):
        res = plan(_prepare(placement, tol), [method])[0]
        dev = res.cartesian_deviation
        assert res.ok and dev.within_tolerance and dev.max_position_error <= tol
        counts[placement] = dev.knot_count
    assert counts["adaptive"] < counts["uniform"], counts


def test_uniform_count_is_the_smallest_equidistant_count_on_an_independent_check():
    tol = 1e-3
    problem = _prepare("uniform", tol)
    res = plan(problem, ["linear"])[0]
    n = res.cartesian_deviation.knot_count
    knots = next(d for d in res.diagnostics if d.name == "cartesian_knots").values
    np.testing.assert_allclose(knots, np.linspace(0.0, 1.0, n), atol=1e-15)
    assert _independent_linear_error(problem, n) <= tol * 1.01
    assert _independent_linear_error(problem, n - 1) > tol


def test_adaptive_knots_crowd_where_the_kinematics_need_them():
    """Near the ends the arm is closest to full extension (and the tool starts from rest):
    adaptive knots are denser there than in the middle."""
    res = plan(_prepare("adaptive", 1e-4), ["cubic_spline"])[0]
    s = np.array(next(d for d in res.diagnostics if d.name == "cartesian_knots").values)
    steps = np.diff(s)
    assert steps[0] < 0.5 * steps.max() and steps[-1] < 0.5 * steps.max()


def test_knot_count_depends_on_the_interpolant():
    """Joint-linear error shrinks ~h^2, a C2 cubic's ~h^4: fewer knots for the cubic."""
    problem = _prepare("uniform", 1e-4)
    res = {r.method: r.cartesian_deviation.knot_count
           for r in plan(problem, ["linear", "cubic_spline"])}
    assert res["cubic_spline"] * 5 < res["linear"]


def _offset_method():
    """A fake method that always leaves the path by 0.01 rad on joint 1."""

    def solve(problem):
        sol = METHODS["linear"].solve(problem)
        tr = sol.trajectory
        poly = tr.poly.copy()
        poly[:, 0, 0] += 0.01
        return Solution(Trajectory(tr.breaks, poly), [], None)

    return Method("offset", "test", "test", solve)


@pytest.mark.parametrize("placement", ["uniform", "adaptive"])
def test_unmeetable_tolerance_returns_the_best_flagged_and_stops_at_the_knot_cap(
        placement, monkeypatch):
    monkeypatch.setattr(creq, "MAX_KNOTS", 120)
    problem = _prepare(placement, 1e-4)
    sol, dev = problem.cartesian.solve(_offset_method(), replace(problem, options={}))
    assert not dev.within_tolerance
    assert dev.knot_count <= 2 * 120
    # a 0.01 rad turn of the whole arm moves the tool by 0.01 x radius (>= 1.78 m)
    assert 0.01 * 1.78 <= dev.max_position_error < 0.02
    note = next(d for d in sol.diagnostics if d.name == "cartesian_deviation").text
    assert "NOT met" in note


@pytest.mark.parametrize("placement", ["uniform", "adaptive"])
def test_a_method_refusing_many_knots_returns_its_best_flagged(placement):
    from solvers.problem import SolverError

    def solve(problem):
        if len(problem.positions) > 6:
            raise SolverError("INFEASIBLE", "at most 6 waypoints")
        return METHODS["linear"].solve(problem)

    problem = _prepare(placement, 1e-4)
    sol, dev = problem.cartesian.solve(Method("few", "test", "test", solve),
                                       replace(problem, options={}))
    assert dev.knot_count <= 6 and not dev.within_tolerance
    assert len(sol.trajectory.breaks) - 1 == dev.knot_count - 1
    note = next(d for d in sol.diagnostics if d.name == "cartesian_deviation").text
    assert "refused" in note and "NOT met" in note


def test_dense_check_finds_an_error_that_the_midpoint_check_misses():
    """Error y(t) = c sin(2 pi t / h) between knots: zero at the knots AND at the midpoints,
    c at the quarter points. A fake robot whose tool position is its joint vector."""
    from solvers.cartesian import deviation as dev
    from solvers.cartesian.paths import Path, Waypoint
    from solvers.trajectory import Trajectory

    class PointRobot:
        task_mask = (0, 1, 2)

        def fk_many(self, qs, frame=None):
            return np.asarray(qs), np.tile(np.eye(3), (len(qs), 1, 1))

    path = Path([Waypoint(np.zeros(3), IDENTITY), Waypoint(np.array([1.0, 0, 0]), IDENTITY)])
    knots_t = np.linspace(0.0, 1.0, 5)  # 4 intervals, h = 0.25 s, s(t) = t
    c, h = 1e-3, 0.25
    t = np.linspace(0.0, 1.0, 4001)
    q = np.stack([t, c * np.sin(2 * np.pi * t / h), 0 * t], axis=1)
    # exact representation is not needed: a fine Hermite through the samples
    from solvers.trajectory import from_hermite
    qd = np.stack([np.ones_like(t), c * 2 * np.pi / h * np.cos(2 * np.pi * t / h), 0 * t], 1)
    traj = from_hermite(t, q, qd)
    assert isinstance(traj, Trajectory)
    mapping = dev.time_mapping(path, lambda tt: np.clip(tt, 0, 1))
    m = dev.measure(PointRobot(), None, path, dev.PoseErrors((0, 1, 2)), traj, knots_t,
                    mapping, per_interval=16)
    assert m.max_position == pytest.approx(c, rel=1e-6)
    mids = dev.measure(PointRobot(), None, path, dev.PoseErrors((0, 1, 2)), traj, knots_t,
                       mapping, per_interval=2)  # knots and midpoints only
    assert mids.max_position < 1e-9
