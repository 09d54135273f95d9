"""Sampling density of Cartesian paths (lecture §5, textbook §5): how many knots, where, for
which error, and what the error is.

Oracles: the 2-DOF planar arm's closed-form forward and inverse kinematics (l1 = 1.0 m,
l2 = 0.8 m, elbow-up branch), the closed-form distance from a point to the line (eq. 3), and
numpy's own linear interpolation, independent of the pipeline's IK, FK, interpolants and
measure. Joint-linear interpolation traces the same geometry whatever its timing, so its path
deviation is computed here on the joint chord alone.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import PPoly

from solvers.cartesian import deviation as dev
from solvers.cartesian import knot_search, knot_trials, together
from solvers.cartesian.checker import Checker, PoseErrors
from solvers.cartesian.paths import Path, Waypoint
from solvers.cartesian.reference import REPORT_SAMPLES, prepare
from solvers.cartesian.request import CartesianPoint, CartesianRequest
from solvers.cartesian.timelaw import TimeLaw
from solvers.kinematics.model import get_robot
from solvers.methods import METHODS, Method
from solvers.plan import plan, run_method
from solvers.problem import Cancelled, Deadline, MotionType, Solution, SolverError
from solvers.trajectory import Trajectory, from_hermite

L1, L2 = 1.0, 0.8
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
# a line passing close to full extension (reach 1.8 m): q2 goes down to ~0.2 rad at the ends
NEAR_SINGULAR = (np.array([1.78, -0.2, 0.0]), np.array([1.78, 0.2, 0.0]))
# the lecture's line (Fig. 2-4)
LECTURE = (np.array([1.2, 0.4, 0.0]), np.array([0.4, 1.2, 0.0]))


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


def line_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Closed-form distance of points p (m, 2) to the segment a-b."""
    d = b - a
    f = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(p - (a + f[:, None] * d), axis=1)


def _prepare(placement: str, tol: float, points=NEAR_SINGULAR):
    robot = get_robot("planar_2dof")
    req = CartesianRequest(tuple(CartesianPoint(p, IDENTITY) for p in points),
                           knot_placement=placement, position_tolerance=tol)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    return problem


def chord_error(s0: float, s1: float, line=NEAR_SINGULAR, samples: int = 2001) -> float:
    """Path deviation of joint-linear interpolation between the IK solutions at path
    parameters s0 and s1: closed-form IK, the joint chord, closed-form FK and distance."""
    a, b = line[0][:2], line[1][:2]
    q = ik_planar_elbow_up(np.stack([a + s0 * (b - a), a + s1 * (b - a)]))
    f = np.linspace(0.0, 1.0, samples)[:, None]
    return float(np.max(line_distance(fk_planar((1 - f) * q[0] + f * q[1]), a, b)))


def linear_error(knots: np.ndarray, line=NEAR_SINGULAR) -> float:
    return max(chord_error(a, b, line) for a, b in zip(knots[:-1], knots[1:], strict=True))


def greedy_count(tol: float, line=NEAR_SINGULAR) -> int:
    """The minimal knot count for a per-interval bound: from each knot the longest step whose
    chord meets ``tol``, found by bisection on the step length (oracle of 'adaptive')."""
    cur, count = 0.0, 1
    while cur < 1.0:
        if chord_error(cur, 1.0, line) <= tol:
            return count + 1
        lo, hi = 0.0, 1.0 - cur
        while hi - lo > 1e-7:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if chord_error(cur, cur + mid, line) <= tol else (lo, mid)
        cur += lo
        count += 1
    return count


def _knots(res) -> np.ndarray:
    return np.array(next(d for d in res.diagnostics if d.name == "cartesian_knots").values)


def test_planar_closed_form_matches_the_model():
    robot = get_robot("planar_2dof")
    q = np.array([[0.3, 0.7], [-1.0, 2.0]])
    np.testing.assert_allclose(robot.fk_many(q)[0][:, :2], fk_planar(q), atol=1e-12)


@pytest.mark.parametrize("line", [NEAR_SINGULAR, LECTURE])
def test_uniform_count_is_the_smallest_whose_chords_meet_the_tolerance(line):
    """n equidistant knots pass the independent check, n - 1 fail it."""
    tol = 1e-4
    res = plan(_prepare("uniform", tol, line), ["linear"])[0]
    n = res.cartesian_deviation.knot_count
    np.testing.assert_allclose(_knots(res), np.linspace(0.0, 1.0, n), atol=1e-15)
    assert linear_error(np.linspace(0.0, 1.0, n), line) <= tol * (1 + 1e-6)
    assert linear_error(np.linspace(0.0, 1.0, n - 1), line) > tol


@pytest.mark.parametrize("line", [NEAR_SINGULAR, LECTURE])
@pytest.mark.parametrize("tol", [1e-3, 1e-4])
def test_adaptive_linear_knots_are_the_greedy_optimum(line, tol):
    """From each knot the longest step: the count of an independent exact greedy (within the
    step search's 2 % resolution, at most one knot more), every chord within the tolerance."""
    res = plan(_prepare("adaptive", tol, line), ["linear"])[0]
    knots = _knots(res)
    optimum = greedy_count(tol, line)
    assert optimum <= len(knots) <= optimum + 1, (len(knots), optimum)
    assert linear_error(knots, line) <= tol * (1 + 1e-6)


@pytest.mark.parametrize("method", ["linear", "cubic_spline", "cubic_heuristic",
                                    "cubic_task_velocities"])
def test_adaptive_never_needs_more_knots_than_uniform(method):
    tol = 1e-4
    counts = {}
    for placement in ("uniform", "adaptive"):
        res = plan(_prepare(placement, tol), [method])[0]
        d = res.cartesian_deviation
        assert res.ok and d.within_tolerance and d.max_position_error <= tol
        counts[placement] = d.knot_count
    assert counts["adaptive"] <= counts["uniform"], counts


def test_adaptive_knots_crowd_where_the_kinematics_need_them():
    """Near the ends the arm is closest to full extension: adaptive knots are denser there
    than in the middle (the greedy steps from the start: the last step is what is left)."""
    knots = _knots(plan(_prepare("adaptive", 1e-4), ["linear"])[0])
    steps = np.diff(knots)
    assert steps[0] < 0.8 * steps.max() and steps[-2] < 0.8 * steps.max()


def test_knot_count_depends_on_the_interpolant():
    """Joint-linear path error shrinks ~h^2, a C2 cubic's ~h^4: fewer knots for the cubic."""
    problem = _prepare("uniform", 1e-5)
    res = {r.method: r.cartesian_deviation.knot_count
           for r in plan(problem, ["linear", "cubic_spline"])}
    assert res["cubic_spline"] * 2 < res["linear"], res


def test_stop_at_every_knot_methods_follow_linears_joint_path():
    """The cycloid (eq. 16) has the same normalised shape on every joint: the sinusoidal
    interpolant traces linear's joint chords and gets linear's knots. The coordinated
    trapezoid stretches each joint's own profile (lecture §2), so its joint path bends a
    little off the chord: its own knots, as many give or take two, and an independent dense
    check (closed-form FK, distance to the line) within the tolerance."""
    tol = 1e-4
    a, b = NEAR_SINGULAR[0][:2], NEAR_SINGULAR[1][:2]
    results = {r.method: r for r in plan(_prepare("adaptive", tol),
                                         ["linear", "trapezoid", "sinusoidal"])}
    np.testing.assert_array_equal(_knots(results["sinusoidal"]), _knots(results["linear"]))
    assert abs(len(_knots(results["trapezoid"])) - len(_knots(results["linear"]))) <= 2
    for res in results.values():
        traj = res.trajectory
        t = np.linspace(0.0, traj.duration, 40001)
        assert np.max(line_distance(fk_planar(traj.evaluate(t)), a, b)) <= tol * (1 + 1e-6)
        assert res.cartesian_deviation.within_tolerance


@pytest.mark.parametrize("method", ["linear", "cubic_spline", "trapezoid", "toppra", "ruckig",
                                    "parabolic_blend", "cubic_task_velocities",
                                    "resolved_rate"])
def test_a_ten_times_denser_check_never_finds_more_than_was_reported(method):
    """Closed-form FK and line distance on 10x the reported sample density, between the
    trajectory's own breakpoints: never above the reported path deviation (an upper bound),
    and the reported figure is tight."""
    a, b = LECTURE[0][:2], LECTURE[1][:2]
    problem = _prepare("uniform", 1e-3, LECTURE)
    res = plan(problem, [method])[0]
    assert res.ok, res.message
    traj = res.trajectory
    breaks = traj.breaks
    per = 10 * REPORT_SAMPLES
    t = np.unique((breaks[:-1, None] + np.linspace(0, 1, per + 1)[None, :]
                   * np.diff(breaks)[:, None]).ravel())
    worst = float(np.max(line_distance(fk_planar(traj.evaluate(t)), a, b)))
    reported = res.cartesian_deviation.max_position_error
    assert worst <= reported * (1 + 1e-9) + 1e-15, (worst, reported)
    assert reported <= worst * 1.02 + 1e-12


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
    monkeypatch.setattr(knot_trials, "MAX_KNOTS", 120)
    problem = _prepare(placement, 1e-4)
    sol, d = knot_search.solve(_offset_method(), replace(problem, options={}))
    assert not d.within_tolerance
    assert d.knot_count <= 2 * 120
    # a 0.01 rad turn of the whole arm moves the tool by 0.01 x radius (>= 1.78 m) across
    # the line: its distance from the line is about that
    assert 0.01 * 1.7 <= d.max_position_error < 0.02
    note = next(x for x in sol.diagnostics if x.name == "cartesian_deviation").text
    assert "NOT met" in note


@pytest.mark.parametrize("placement", ["uniform", "adaptive"])
def test_a_method_refusing_many_knots_returns_its_best_flagged(placement):
    def solve(problem):
        if len(problem.positions) > 6:
            raise SolverError("INFEASIBLE", "at most 6 waypoints")
        return METHODS["linear"].solve(problem)

    problem = _prepare(placement, 1e-5)
    sol, d = knot_search.solve(Method("few", "test", "test", solve),
                               replace(problem, options={}))
    assert d.knot_count <= 6 and not d.within_tolerance
    assert len(sol.trajectory.breaks) - 1 == d.knot_count - 1
    note = next(x for x in sol.diagnostics if x.name == "cartesian_deviation").text
    assert "refused" in note and "NOT met" in note


class PointRobot:
    """A fake robot whose tool position is its joint vector (q in m)."""

    task_mask = (0, 1, 2)

    def fk_many(self, qs, frame=None):
        return np.asarray(qs), np.tile(np.eye(3), (len(qs), 1, 1))

    def fk_jacobians(self, qs, frame=None):
        jac = np.zeros((len(qs), 6, 3))
        jac[:, :3, :] = np.eye(3)
        return (*self.fk_many(qs), jac)


def _checker(duration: float = 1.0, length: float = 1.0):
    """Line (0,0,0) -> (length,0,0) at constant speed over ``duration``: s(t) = t / T."""
    path = Path([Waypoint(np.zeros(3), IDENTITY), Waypoint(np.array([length, 0, 0]), IDENTITY)])
    law = TimeLaw(PPoly(np.array([[1.0 / duration], [0.0]]), np.array([0.0, duration])), "")
    return Checker(PointRobot(), None, path, PoseErrors((0, 1, 2)), law.s, law.s_dot,
                       law.duration)


def test_the_dense_check_finds_an_error_that_the_midpoint_check_misses():
    """Error y(t) = c sin(2 pi t / h) across the line: zero at the knots AND at the
    midpoints, c at the quarter points (refined to c, not a sample below it)."""
    knots_t = np.linspace(0.0, 1.0, 5)  # 4 intervals, h = 0.25 s, s(t) = t
    c, h = 1e-3, 0.25
    t = np.linspace(0.0, 1.0, 4001)
    q = np.stack([t, c * np.sin(2 * np.pi * t / h), 0 * t], axis=1)
    qd = np.stack([np.ones_like(t), c * 2 * np.pi / h * np.cos(2 * np.pi * t / h), 0 * t], 1)
    traj = from_hermite(t, q, qd)
    m = dev.measure(_checker(), traj, knots_t, knots_t, per_interval=7,
                    rounds=dev.REPORT_REFINE_ROUNDS)
    assert m.max_position == pytest.approx(c, rel=1e-6)  # 7 samples miss the peak: refined
    mids = dev.measure(_checker(), traj, knots_t, knots_t, per_interval=2, rounds=0)
    assert mids.max_position < 1e-9  # knots and midpoints only


def test_speed_and_timing_deviation_of_a_constant_speed_line_worked_by_hand():
    """Requested: 1 m in T = 2 s at 0.5 m/s. Realised: the same line at 0.4 m/s (x = 0.4 t).
    Path deviation 0 (on the line); timing error |0.4 t - 0.5 t| = 0.1 t, largest at T: 0.2 m;
    speed deviation |0.4 - 0.5| / 0.5 = 0.2."""
    T = 2.0
    t = np.array([0.0, T])
    traj = from_hermite(t, np.array([[0.0, 0, 0], [0.4 * T, 0, 0]]),
                        np.array([[0.4, 0, 0], [0.4, 0, 0]]))
    m = dev.measure(_checker(T), traj, t, np.array([0.0, 0.8]), speed=True)
    assert m.max_position == pytest.approx(0.0, abs=1e-12)
    assert m.timing_position == pytest.approx(0.2, rel=1e-9)
    assert m.speed_deviation == pytest.approx(0.2, rel=1e-9)


def test_a_path_that_passes_near_itself_cannot_hide_an_error():
    """A hairpin: out along x, up 1 mm, back along x. A tool that retraces the way out while
    it should come back is on the path *globally* (distance 0 to the way out), but its path
    deviation, looked for near the same-parameter point, is the 1 mm to the way back."""
    path = Path([Waypoint(np.zeros(3), IDENTITY), Waypoint(np.array([1.0, 0, 0]), IDENTITY),
                 Waypoint(np.array([1.0, 1e-3, 0]), IDENTITY),
                 Waypoint(np.array([0.0, 1e-3, 0]), IDENTITY)])
    law = TimeLaw(PPoly(np.array([[1.0], [0.0]]), np.array([0.0, 1.0])), "")
    checker = Checker(PointRobot(), None, path, PoseErrors((0, 1, 2)), law.s,
                          law.s_dot, 1.0)
    s1, s2 = path.boundaries[1], path.boundaries[2]
    t = np.linspace(0.0, 1.0, 4001)
    x = np.where(t <= s1, t / s1, np.where(t <= s2, 1.0, 1.0 - (t - s2) / (1.0 - s2)))
    q = np.stack([x, 0 * t, 0 * t], axis=1)
    traj = from_hermite(t, q, np.gradient(q, t, axis=0))
    knots = np.linspace(0.0, 1.0, 21)
    m = dev.measure(checker, traj, knots, knots, per_interval=16)
    assert m.max_position == pytest.approx(1e-3, rel=1e-6)


def _on_the_law_with_a_ripple(T: float, c: float, h: float):
    """x = t / T on the 1 m line of ``_checker(T)``, y = c sin(2 pi t / h)."""
    t = np.linspace(0.0, T, 4001)
    w = 2 * np.pi / h
    q = np.stack([t / T, c * np.sin(w * t), 0 * t], axis=1)
    qd = np.stack([np.full_like(t, 1.0 / T), c * w * np.cos(w * t), 0 * t], axis=1)
    return from_hermite(t, q, qd)


def test_trajectories_measured_together_get_the_figures_worked_by_hand():
    """Two trajectories measured in one batch, each against the hand figures it has alone.
    Requested: 1 m in T = 2 s at 0.5 m/s. A: the line at 0.4 m/s (timing error 0.2 m at T,
    speed deviation 0.2, on the path). B: on the time law with a ripple c sin(2 pi t / h)
    across it (path and timing deviation c; speed sqrt(0.5^2 + (2 pi c / h)^2), relative
    deviation from 0.5 worked out below)."""
    T, c, h = 2.0, 1e-3, 0.5
    checker = _checker(T)
    a = from_hermite(np.array([0.0, T]), np.array([[0.0, 0, 0], [0.4 * T, 0, 0]]),
                     np.array([[0.4, 0, 0], [0.4, 0, 0]]))
    b = _on_the_law_with_a_ripple(T, c, h)
    knots_b = np.linspace(0.0, T, 5)
    jobs = [dev.Job(a, np.array([0.0, T]), np.array([0.0, 0.8]), per_interval=4),
            dev.Job(b, knots_b, knots_b / T, per_interval=7)]
    settings = dev.Settings(rounds=dev.REPORT_REFINE_ROUNDS, speed=True,
                            bound=True)
    ma, mb = dev.measure_many(checker, jobs, settings)
    assert ma.max_position == pytest.approx(0.0, abs=1e-12)
    assert ma.timing_position == pytest.approx(0.2, rel=1e-9)
    assert ma.speed_deviation == pytest.approx(0.2, rel=1e-9)
    assert mb.max_position == pytest.approx(c, rel=1e-6)
    assert mb.timing_position == pytest.approx(c, rel=1e-6)
    speed = np.hypot(0.5, 2 * np.pi * c / h)
    assert mb.speed_deviation == pytest.approx((speed - 0.5) / 0.5, rel=1e-6)
    # and each is what it gets measured alone (the batch shares only the evaluations)
    for job, batched in zip(jobs, (ma, mb), strict=True):
        alone = dev.measure_many(checker, [job], settings)[0]
        assert batched.max_position == alone.max_position
        assert batched.speed_deviation == pytest.approx(alone.speed_deviation, rel=1e-12)
        assert batched.samples == alone.samples
        np.testing.assert_array_equal(batched.interval_position, alone.interval_position)


class _Broken:
    """A trajectory whose evaluation raises ``error``."""

    dof = 3

    def __init__(self, error: BaseException) -> None:
        self.error = error

    def evaluate(self, t, derivative=0):
        raise self.error


def _asks(job, settings):
    try:
        m, _ = yield (job, settings)
    except ValueError as err:
        return f"failed: {err}"
    return m.max_position


def test_a_measure_that_raises_fails_only_the_generator_that_asked_for_it():
    T, c, h = 2.0, 1e-3, 0.5
    knots = np.linspace(0.0, T, 5)
    good = dev.Job(_on_the_law_with_a_ripple(T, c, h), knots, knots / T, per_interval=7)
    bad = dev.Job(_Broken(ValueError("no such trajectory")), knots, knots / T, per_interval=7)
    settings = dev.Settings(rounds=dev.REPORT_REFINE_ROUNDS)
    out = together.run_together(_checker(T), [_asks(good, settings), _asks(bad, settings),
                                         _asks(good, settings)])
    assert out[0] == pytest.approx(c, rel=1e-6) and out[2] == out[0]
    assert out[1] == "failed: no such trajectory"
    # the deadline stops them all
    late = dev.Job(_Broken(Cancelled("deadline")), knots, knots / T, per_interval=7)
    with pytest.raises(Cancelled):
        together.run_together(_checker(T), [_asks(good, settings), _asks(late, settings)])


def test_methods_planned_together_get_what_each_gets_run_in_turn():
    """plan() runs the methods' knot searches side by side and measures what they ask for in
    batches (the reported figures of all in one); run one after another, each measure made
    at once, every method gets the same knots and figures. Each batched figure is an upper
    bound: closed-form FK and line distance at 10x the reported density never find more."""
    tol = 1e-4
    a, b = LECTURE[0][:2], LECTURE[1][:2]
    names = [name for name, m in METHODS.items() if not m.on_request]
    together = plan(_prepare("adaptive", tol, LECTURE), names)
    problem = _prepare("adaptive", tol, LECTURE)
    in_turn = [run_method(METHODS[n], replace(problem, options=METHODS[n].option_defaults()))
               for n in names]
    assert sum(r.ok for r in together) >= 8
    for x, y in zip(together, in_turn, strict=True):
        assert (x.method, x.status, x.reason) == (y.method, y.status, y.reason)
        if not x.ok:
            continue
        dx, dy = x.cartesian_deviation, y.cartesian_deviation
        assert dx.knot_count == dy.knot_count
        np.testing.assert_array_equal(x.trajectory.breaks, y.trajectory.breaks)
        for field in ("max_position_error", "timing_position_error", "speed_deviation"):
            assert getattr(dx, field) == pytest.approx(getattr(dy, field), rel=1e-9, abs=1e-15)
        breaks = x.trajectory.breaks
        t = np.unique((breaks[:-1, None] + np.linspace(0, 1, 10 * REPORT_SAMPLES + 1)[None, :]
                       * np.diff(breaks)[:, None]).ravel())
        worst = float(np.max(line_distance(fk_planar(x.trajectory.evaluate(t)), a, b)))
        assert worst <= dx.max_position_error * (1 + 1e-9) + 1e-15, (x.method, worst)
