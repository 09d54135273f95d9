"""Cartesian Plan end to end (lecture §1, §5): deviation on an INDEPENDENT dense check.

Oracle: forward kinematics by Pinocchio loaded directly from robots/*.urdf (not through
RobotModel), and the requested path from the closed-form line / circle, sampled at many more
points than the pipeline used.
"""

from __future__ import annotations

from pathlib import Path as FilePath

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from solvers.cartesian.reference import REPORT_SAMPLES, prepare
from solvers.cartesian.request import CartesianPoint, CartesianRequest
from solvers.kinematics.model import get_robot
from solvers.plan import plan
from solvers.problem import Cancelled, Deadline, MotionType, SolverError

ROBOTS_DIR = FilePath(__file__).resolve().parents[2] / "robots"
DENSE = 6000


class RawFk:
    """Pinocchio straight from the URDF file: the independent forward kinematics."""

    def __init__(self, name: str) -> None:
        self.model = pin.buildModelFromUrdf(str(ROBOTS_DIR / f"{name}.urdf"))
        self.data = self.model.createData()
        self.fid = self.model.getFrameId("tool0")

    def __call__(self, qs: np.ndarray):
        pos, rot = [], []
        for q in qs:
            pin.forwardKinematics(self.model, self.data, q)
            pl = pin.updateFramePlacement(self.model, self.data, self.fid)
            pos.append(pl.translation.copy())
            rot.append(pl.rotation.copy())
        return np.array(pos), np.array(rot)


def _quat(rot: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(rot).as_quat()


def _plan(robot, points, methods, placement="adaptive", tol=1e-4, tol_o=1e-3, **kw):
    req = CartesianRequest(tuple(points), knot_placement=placement, position_tolerance=tol,
                           orientation_tolerance=tol_o, **kw)
    problem, shared = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                              Deadline.none())
    return problem, shared, {r.method: r for r in plan(problem, methods)}


def _line_distance(p, a, b):
    d = (b - a) / np.linalg.norm(b - a)
    rel = p - a
    along = np.clip(rel @ d, 0.0, np.linalg.norm(b - a))
    return np.linalg.norm(rel - along[:, None] * d, axis=1)


def _ur5_line():
    robot = get_robot("ur5")
    p0, r0 = robot.fk(robot.home)
    r1 = Rotation.from_rotvec([0.0, 0.0, 0.4]).as_matrix() @ r0
    p1 = p0 + np.array([0.15, 0.2, -0.05])
    return robot, [CartesianPoint(p0, _quat(r0)), CartesianPoint(p1, _quat(r1))], (p0, p1)


def _scara_line():
    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    p1 = np.array([0.25, 0.45, 0.2])
    r1 = Rotation.from_rotvec([0.0, 0.0, 0.8]).as_matrix() @ r0
    return robot, [CartesianPoint(p0, _quat(r0)), CartesianPoint(p1, _quat(r1))], (p0, p1)


@pytest.mark.parametrize("case", ["scara", "ur5"])
@pytest.mark.parametrize("placement", ["uniform", "adaptive"])
def test_line_deviation_within_tolerance_on_independent_dense_fk(case, placement):
    robot, points, (a, b) = (_scara_line if case == "scara" else _ur5_line)()
    tol = 1e-4
    problem, _, results = _plan(robot, points, ["cubic_spline", "cubic_heuristic"], placement,
                                tol=tol)
    raw = RawFk(case)
    law = problem.cartesian.timelaw
    for name, res in results.items():
        assert res.ok, (name, res.message)
        dev = res.cartesian_deviation
        assert dev.within_tolerance and dev.max_position_error <= tol
        traj = res.trajectory
        t = np.linspace(0.0, traj.duration, DENSE)
        p, _ = raw(traj.evaluate(t))
        # path deviation: distance to the line (closed form), never above the reported
        # figure (an upper bound), which is tight
        path_err = np.max(_line_distance(p, a, b))
        assert path_err <= dev.max_position_error * (1 + 1e-6), name
        assert dev.max_position_error <= 1.05 * path_err + 1e-12, name
        # timing deviation: the same-parameter error, geometry from eq. 3 directly
        s = law.s(t)
        requested = a + s[:, None] * (b - a)
        err = np.max(np.linalg.norm(p - requested, axis=1))
        assert err <= dev.timing_position_error * (1 + 1e-6), name
        assert dev.timing_position_error <= 1.05 * err + 1e-12, name


@pytest.mark.parametrize("case", ["scara", "ur5"])
def test_arc_through_three_points_stays_on_the_circle_on_independent_dense_fk(case):
    robot = get_robot(case)
    p0, r0 = robot.fk(robot.home)
    if case == "scara":
        center, radius, e1, e2 = np.array([0.35, 0.2, 0.22]), 0.12, np.array([1.0, 0, 0]), \
            np.array([0, 1.0, 0])
    else:
        center, radius = p0 + np.array([0.0, 0.1, -0.05]), 0.1
        e1, e2 = np.array([0.0, -1.0, 0.0]), np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5)])
    start = center + radius * e1
    via = center + radius * (np.cos(1.2) * e1 + np.sin(1.2) * e2)
    end = center + radius * (np.cos(2.4) * e1 + np.sin(2.4) * e2)
    q0 = _quat(r0)
    q1 = _quat(Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix() @ r0)
    points = [CartesianPoint(start, q0),
              CartesianPoint(end, q1, shape="arc_through", arc_via=via)]
    seed = robot.home
    tol = 2e-4
    problem, _, results = _plan(robot, points, ["cubic_spline", "linear"], "adaptive", tol=tol,
                                seed=seed)
    raw = RawFk(case)
    normal = np.cross(e1, e2)
    for name, res in results.items():
        assert res.ok and res.cartesian_deviation.within_tolerance, (name, res.message)
        traj = res.trajectory
        t = np.linspace(0.0, traj.duration, DENSE)
        p, rot = raw(traj.evaluate(t))
        rel = p - center
        in_plane = rel - (rel @ normal)[:, None] * normal
        off_circle = np.hypot(np.linalg.norm(in_plane, axis=1) - radius, rel @ normal)
        assert np.max(off_circle) <= tol * 1.01, name
        np.testing.assert_allclose(p[0], start, atol=1e-8)
        np.testing.assert_allclose(p[-1], end, atol=1e-8)
        # SLERP about the world z: the yaw travels monotonically from 0 to 0.3 rad (R R0^T)
        yaw = Rotation.from_matrix(np.einsum("mij,kj->mik", rot, r0)).as_rotvec()[:, 2]
        assert yaw[0] == pytest.approx(0.0, abs=1e-8) and yaw[-1] == pytest.approx(0.3, abs=1e-7)
        assert np.all(np.diff(yaw) >= -1e-7)


def test_problem_knots_are_the_ik_of_the_requested_points_with_their_times():
    robot, points, _ = _ur5_line()
    points = [CartesianPoint(p.position, p.quaternion, time=t)
              for p, t in zip(points, (0.0, 2.5), strict=True)]
    problem, shared, results = _plan(robot, points, ["cubic_spline"])
    raw = RawFk("ur5")
    p, rot = raw(problem.positions)
    for i, point in enumerate(points):
        np.testing.assert_allclose(p[i], point.position, atol=1e-9)
        np.testing.assert_allclose(_quat(rot[i]) * np.sign(_quat(rot[i]) @ point.quaternion),
                                   point.quaternion, atol=1e-8)
    np.testing.assert_allclose(problem.times, [0.0, 2.5])
    res = results["cubic_spline"]
    assert res.trajectory.duration == pytest.approx(2.5)
    assert res.passes_through_waypoints
    names = {d.name: d for d in shared}
    assert names["ik_branch"].text  # e.g. "shoulder+,elbow-,wrist+"
    assert names["ik_max_residual"].values[0] < 1e-6
    knots = next(d for d in res.diagnostics if d.name == "cartesian_knots")
    assert len(knots.values) == res.cartesian_deviation.knot_count


def test_multi_segment_path_with_a_corner_meets_tolerance_and_the_request_stops_there():
    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    q = _quat(r0)
    pts = [CartesianPoint(p0, q), CartesianPoint(p0 + [-0.1, 0.05, 0.0], q),
           CartesianPoint(p0 + [-0.1, 0.15, -0.05], q)]
    problem, shared, results = _plan(robot, pts, ["cubic_spline"], tol=1e-4)
    res = results["cubic_spline"]
    assert res.ok and res.cartesian_deviation.within_tolerance
    t_corner = problem.times[1]
    # the requested motion is at rest at the corner (the direction jumps there) ...
    assert problem.cartesian.timelaw.s_dot(np.array([t_corner]))[0] == pytest.approx(0, abs=1e-12)
    # ... and the trajectory passes through the corner pose at that time
    raw = RawFk("scara")
    p, _ = raw(res.trajectory.evaluate(np.array([t_corner])))
    np.testing.assert_allclose(p[0], pts[1].position, atol=1e-9)


def test_unreachable_point_is_an_error_naming_the_point():
    robot = get_robot("planar_2dof")
    q = np.array([0.0, 0.0, 0.0, 1.0])
    pts = [CartesianPoint(np.array([1.2, 0.3, 0.0]), q),
           CartesianPoint(np.array([2.5, 0.3, 0.0]), q)]
    with pytest.raises(SolverError) as err:
        _plan(robot, pts, ["linear"])
    assert err.value.reason == "UNREACHABLE_POSE"
    assert "point 1" in err.value.message and err.value.index == 1
    reach = np.hypot(2.5, 0.3) - 1.8  # distance from the workspace disc of radius l1 + l2
    assert f"{reach:.6g} m" in err.value.message


def test_segment_leaving_the_workspace_names_the_segment_and_where():
    """Both ends reachable, the line between them crosses the planar arm's inner hole
    (radius |l1 - l2| = 0.2 m) at y = 0.1 m."""
    robot = get_robot("planar_2dof")
    q = np.array([0.0, 0.0, 0.0, 1.0])
    pts = [CartesianPoint(np.array([1.2, 0.3, 0.0]), q),
           CartesianPoint(np.array([0.5, 0.1, 0.0]), q),
           CartesianPoint(np.array([-0.5, 0.1, 0.0]), q)]
    with pytest.raises(SolverError) as err:
        _plan(robot, pts, ["linear"])
    assert err.value.reason == "UNREACHABLE_POSE" and err.value.index == 2
    assert err.value.message.startswith("point 2: the segment")


def test_matrix_interpolation_plans_nothing_and_reports_its_orthonormality_error():
    robot, points, _ = _ur5_line()
    r0 = Rotation.from_quat(points[0].quaternion)
    turned = (Rotation.from_rotvec([0.0, 0.0, np.pi / 2]) * r0).as_quat()
    points = [points[0], CartesianPoint(points[1].position, turned)]
    problem, shared, results = _plan(robot, points, ["linear", "cubic_spline"],
                                     orientation="matrix_diagnostic")
    diag = next(d for d in shared if d.name == "matrix_interpolation_orthonormality_error")
    # 90 degrees: M(1/2) = R0 (I + Rz90) / 2, M^T M = diag(1/2, 1/2, 1): ||.||_F = sqrt(1/2)
    assert diag.values[0] == pytest.approx(np.sqrt(0.5), rel=1e-9)
    for res in results.values():
        assert res.status == "NOT_APPLICABLE" and res.trajectory is None


def test_expired_deadline_cancels_the_knot_search():
    robot, points, _ = _ur5_line()
    req = CartesianRequest(tuple(points), position_tolerance=1e-5)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    from dataclasses import replace
    problem = replace(problem, deadline=Deadline.after(-1.0))
    with pytest.raises(Cancelled):
        plan(problem, ["linear"])


def test_euler_zyz_orientation_is_followed_and_differs_from_slerp():
    """The realised orientation follows linear Z-Y-Z angles (scipy's intrinsic 'ZYZ')."""
    robot, points, _ = _ur5_line()
    # tilt the start away from the Z-Y-Z gimbal lock (the UR5's home tool points straight down)
    r0 = Rotation.from_rotvec([0.3, 0.2, 0.0]) * Rotation.from_quat(points[0].quaternion)
    r1 = Rotation.from_rotvec([0.4, -0.3, 0.6]) * r0
    points = [CartesianPoint(points[0].position, r0.as_quat()),
              CartesianPoint(points[1].position, r1.as_quat())]
    raw = RawFk("ur5")
    realised = {}
    for orientation in ("euler_zyz", "slerp"):
        problem, _, results = _plan(robot, points, ["cubic_spline"], tol_o=1e-3,
                                    orientation=orientation)
        res = results["cubic_spline"]
        assert res.ok and res.cartesian_deviation.within_tolerance
        t = np.linspace(0.0, res.trajectory.duration, 801)
        _, rot = raw(res.trajectory.evaluate(t))
        realised[orientation] = Rotation.from_matrix(rot)
        if orientation == "euler_zyz":
            a0, a1 = r0.as_euler("ZYZ"), r1.as_euler("ZYZ")
            a1 = a0 + np.arctan2(np.sin(a1 - a0), np.cos(a1 - a0))

            def wanted(s, a0=a0, a1=a1):
                return Rotation.from_euler("ZYZ", a0[None] + s[:, None] * (a1 - a0)[None])

            # path deviation (what the tolerance bounds): the orientation at the nearest
            # point of the line, its parameter the closed-form projection (s is the
            # normalised arc length of a line that moves more than it turns)
            p, _ = raw(res.trajectory.evaluate(t))
            a, b = points[0].position, points[1].position
            nearest = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            err = (wanted(nearest).inv() * realised[orientation]).magnitude()
            assert np.max(err) <= 1e-3 * 1.02
            # timing deviation: at the same path parameter of the time law, never above the
            # reported figure
            same = (wanted(problem.cartesian.timelaw.s(t)).inv()
                    * realised[orientation]).magnitude()
            reported = res.cartesian_deviation.timing_orientation_error
            assert np.max(same) <= reported * (1 + 1e-6) + 1e-12
    gap = (realised["slerp"][400].inv() * realised["euler_zyz"][400]).magnitude()
    assert gap > 0.01


def test_time_law_from_the_limits_keeps_joint_speeds_within_the_limits():
    robot, points, _ = _scara_line()
    _, shared, results = _plan(robot, points, ["cubic_spline", "cubic_task_velocities"])
    assert "joint limits" in next(d for d in shared if d.name == "cartesian_time_law").text
    for res in results.values():
        assert res.ok
        assert all(c.velocity.ok and c.acceleration.ok for c in res.joint_checks), res.method


def test_requested_orientation_a_scara_cannot_reach_is_reported_not_hidden():
    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    tilted = Rotation.from_rotvec([0.2, 0.0, 0.0]).as_matrix() @ r0  # roll: not controllable
    points = [CartesianPoint(p0, _quat(r0)), CartesianPoint(p0 + [-0.05, 0.05, 0.0],
                                                            _quat(tilted))]
    req = CartesianRequest(tuple(points))
    _, shared = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                        Deadline.none())
    gap = next(d for d in shared if d.name == "uncontrolled_pose_error")
    assert max(gap.values) == pytest.approx(0.2, abs=1e-6)


def test_cartesian_path_with_axis_by_axis_motion_is_a_clear_error():
    robot, points, _ = _ur5_line()
    req = CartesianRequest(tuple(points))
    for motion in (MotionType.AXIS_BY_AXIS, MotionType.SIMULTANEOUS):
        with pytest.raises(SolverError) as err:
            prepare(robot, req, robot.default_limits(), motion, Deadline.none())
        assert err.value.reason == "INVALID_MOTION_TYPE" and err.value.field == "motion_type"


def test_no_times_and_no_limits_is_a_clear_error():
    from solvers.problem import Limits

    robot, points, _ = _ur5_line()
    with pytest.raises(SolverError) as err:
        prepare(robot, CartesianRequest(tuple(points)), Limits.uniform(6, np.inf, np.inf),
                MotionType.COORDINATED, Deadline.none())
    assert err.value.reason == "MISSING_LIMIT"


def _polyline_distance(p, corners):
    return np.min([_line_distance(p, a, b) for a, b in zip(corners[:-1], corners[1:],
                                                          strict=True)], axis=0)


def test_toppra_retimes_each_stretch_between_corners_and_stays_near_the_path():
    """TOPPRA re-times its own spline (it would round a corner): run between the stops, its
    measured deviation is the distance to the path, checked here with raw FK."""
    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    q = _quat(r0)
    corners = [p0, p0 + [-0.1, 0.05, 0.0], p0 + [-0.1, 0.15, -0.05]]
    pts = [CartesianPoint(c, q) for c in corners]
    tol = 2e-4
    _, _, results = _plan(robot, pts, ["toppra"], tol=tol)
    res = results["toppra"]
    assert res.ok and res.cartesian_deviation.within_tolerance, res.message
    assert any(d.name == "cartesian_stretches" for d in res.diagnostics)
    t = np.linspace(0.0, res.trajectory.duration, DENSE)
    p, _ = RawFk("scara")(res.trajectory.evaluate(t))
    assert np.max(_polyline_distance(p, corners)) <= tol * 1.01
    assert res.passes_through_waypoints


def test_line_into_a_tangent_arc_does_not_stop_at_the_junction():
    """A line tangent to the arc that follows it: no corner, the tool keeps moving there."""
    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    q = _quat(r0)
    a = p0
    b = p0 + np.array([-0.1, 0.0, 0.0])  # moving along -x
    center = b + np.array([0.0, -0.08, 0.0])  # the arc about it starts tangent to -x
    end = center + 0.08 * np.array([-1.0, 0.0, 0.0])
    pts = [CartesianPoint(a, q), CartesianPoint(b, q),
           CartesianPoint(end, q, shape="arc_center", arc_center=center)]
    problem, shared, results = _plan(robot, pts, ["cubic_spline"], tol=1e-4)
    law = problem.cartesian.timelaw
    assert law.s_dot(np.array([problem.times[1]]))[0] > 0.1 * law.s_dot(
        np.linspace(0, law.duration, 200)).max()
    res = results["cubic_spline"]
    assert res.ok and res.cartesian_deviation.within_tolerance
    t = np.linspace(0.0, res.trajectory.duration, DENSE)
    p, _ = RawFk("scara")(res.trajectory.evaluate(t))
    rel = p - center
    # every sample is within the tolerance of the line or of the arc (distance to the path)
    d_line = _line_distance(p, a, b)
    d_arc = np.abs(np.linalg.norm(rel[:, :2], axis=1) - 0.08)
    assert np.max(np.minimum(d_line, np.hypot(d_arc, rel[:, 2]))) <= 1e-4 * 1.01


def test_path_ik_errors_are_readdressed_to_the_point_from_their_attributes(monkeypatch):
    """The dense-sample index and the distance come from the exception's attributes (the
    inner messages here carry neither), mapped through point_of_sample."""
    from solvers.cartesian import path_ik
    from solvers.kinematics.ik import PathTrackingError, UnreachablePoseError

    robot = get_robot("planar_2dof")
    m = 10
    positions = np.tile([1.2, 0.3, 0.0], (m, 1))
    rotations = np.tile(np.eye(3), (m, 1, 1))
    owner = np.array([0, 1, 1, 1, 2, 2, 2, 3, 3, 3])

    def raising(err):
        def fake(*args, **kwargs):
            raise err
        return fake

    monkeypatch.setattr(path_ik, "ik", lambda *a, **k: None)  # every point itself reachable
    monkeypatch.setattr(path_ik, "ik_path", raising(
        UnreachablePoseError(5, 0.0123, 0.0, "no index and no distance in this text")))
    with pytest.raises(SolverError) as err:
        path_ik.solve_path(robot, None, positions, rotations, None, owner)
    assert err.value.reason == "UNREACHABLE_POSE" and err.value.index == 2
    assert err.value.message.startswith("point 2: the segment to this point leaves the "
                                        "workspace (0.0123 m from it)")
    assert "dense path sample 5" in err.value.message
    monkeypatch.setattr(path_ik, "ik_path", raising(
        PathTrackingError("SINGULAR_PATH", 8, "the branch runs into a singularity")))
    with pytest.raises(SolverError) as err:
        path_ik.solve_path(robot, None, positions, rotations, None, owner)
    assert err.value.reason == "SINGULAR_PATH" and err.value.index == 3
    assert err.value.message.startswith("point 3: the segment to this point cannot be "
                                        "followed on one IK branch")


def _planar_elbow_down_ik(x, y, l1=1.0, l2=0.8):
    """Closed-form IK of the planar arm, elbow-down branch (q2 < 0)."""
    q2 = -np.arccos(np.clip((x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0))
    return np.array([np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)), q2])


def test_reported_branch_is_the_seeds_and_the_knots_are_its_closed_form_ik():
    """Seeded on the elbow-down branch (home is elbow-up): the plan reports that branch and
    every knot is the closed-form elbow-down IK of its point on the line (eq. 3)."""
    robot = get_robot("planar_2dof")
    a, b = np.array([1.2, 0.3, 0.0]), np.array([0.6, 1.1, 0.0])
    seed = _planar_elbow_down_ik(*a[:2])
    pts = [CartesianPoint(a, np.array([0.0, 0.0, 0.0, 1.0])),
           CartesianPoint(b, np.array([0.0, 0.0, 0.0, 1.0]))]
    problem, shared, results = _plan(robot, pts, ["cubic_spline"], seed=seed)
    assert {d.name: d for d in shared}["ik_branch"].text == "elbow-"
    res = results["cubic_spline"]
    s_knots = np.array(next(d for d in res.diagnostics if d.name == "cartesian_knots").values)
    assert len(s_knots) > 2
    knots = res.trajectory.evaluate(problem.cartesian.timelaw.time_of(s_knots))
    for s, q in zip(s_knots, knots, strict=True):
        xy = (a + s * (b - a))[:2]
        np.testing.assert_allclose(q, _planar_elbow_down_ik(*xy), atol=1e-8)


def test_parabolic_blend_leaves_the_path_and_reports_the_deviation_it_measured():
    """The blend misses its via knots (eq. 15): its Cartesian deviation is its own, and it
    is the one an independent dense FK measures against the line (closed-form distance)."""
    robot, points, (a, b) = _scara_line()
    problem, _, results = _plan(robot, points, ["parabolic_blend"], "uniform", tol=1e-3)
    res = results["parabolic_blend"]
    assert res.ok, res.message
    assert not res.passes_through_waypoints
    dev = res.cartesian_deviation
    traj = res.trajectory
    t = np.linspace(0.0, traj.duration, DENSE)
    p, _ = RawFk("scara")(traj.evaluate(t))
    err = np.max(_line_distance(p, a, b))
    assert err > 1e-6  # it does leave the path
    assert err <= dev.max_position_error * (1 + 1e-6) <= 1.05 * err
    assert dev.within_tolerance and err <= 1e-3  # the knot search met the tolerance


@pytest.mark.parametrize("s, point", [(0.5, 1), (0.9, 2)])
def test_a_knot_the_ik_cannot_reach_names_the_point_of_its_segment(monkeypatch, s, point):
    """Points at path parameters 0, 0.75, 1 (normalised arc length 0.3 m + 0.1 m)."""
    from solvers.cartesian import path_ik
    from solvers.cartesian.paths import Path, Waypoint

    ident = np.array([0.0, 0.0, 0.0, 1.0])
    path = Path([Waypoint(np.array([1.2, 0.3, 0.0]), ident),
                 Waypoint(np.array([1.5, 0.3, 0.0]), ident),
                 Waypoint(np.array([1.5, 0.4, 0.0]), ident)])
    np.testing.assert_allclose(path.boundaries, [0.0, 0.75, 1.0])
    robot = get_robot("planar_2dof")
    solver = path_ik.KnotSolver(robot, None, path, np.array([0.0, 1.0]), np.zeros((2, 2)))
    monkeypatch.setattr(path_ik.dls, "refine_many", lambda robot, seeds, *a, **k: (
        seeds, np.ones(len(seeds)), np.zeros(len(seeds)), np.zeros(len(seeds), bool)))
    with pytest.raises(SolverError) as err:
        solver(np.array([s]))
    assert err.value.reason == "UNREACHABLE_POSE" and err.value.index == point
    assert err.value.message.startswith(f"point {point}: ")


@pytest.mark.parametrize("given_times", [True, False])
def test_time_law_inverse_returns_the_time_whose_law_value_is_the_parameter(given_times):
    """time_of (piece lookup; the quadratic formula on the trapezoidal law, safeguarded Newton
    on the cubic pieces of given point times) inverts s(t): oracle scipy's own PPoly
    evaluation of the law at the returned times, and a root bracket found independently by
    scipy.optimize.brentq on a few parameters."""
    from scipy.optimize import brentq

    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    q = _quat(r0)
    times = (0.0, 0.7, 2.0) if given_times else (None, None, None)
    pts = [CartesianPoint(p0, q, time=times[0]),
           CartesianPoint(p0 + np.array([-0.1, 0.05, 0.0]), q, time=times[1]),
           CartesianPoint(p0 + np.array([-0.1, 0.05, -0.04]), q, time=times[2])]
    req = CartesianRequest(tuple(pts), position_tolerance=1e-3, orientation_tolerance=1e-2)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    law = problem.cartesian.timelaw
    s = np.concatenate([np.random.default_rng(3).uniform(0, 1, 500), [0.0, 1.0, 1e-9]])
    t = law.time_of(s)
    assert np.all((t >= 0.0) & (t <= law.duration))
    assert np.max(np.abs(law.pp(t) - s)) <= 1e-12
    for si in (0.013, 0.4, 0.77, 0.999):
        ti = brentq(lambda x, si=si: float(law.pp(x)) - si, 0.0, law.duration, xtol=1e-14)
        assert law.time_of(np.array([si]))[0] == pytest.approx(ti, abs=1e-9)


def test_knot_velocities_are_the_pseudo_inverse_of_the_task_velocity_per_knot():
    """The batched, cached J^+ x_dot at knots equals a per-knot numpy pinv of the Jacobian
    built by Pinocchio from the URDF (the independent model)."""
    robot = get_robot("ur5")
    p0, r0 = robot.fk(robot.home)
    pts = [CartesianPoint(p0, _quat(r0)),
           CartesianPoint(p0 + np.array([0.1, 0.1, -0.05]),
                          _quat(Rotation.from_rotvec([0, 0, 0.3]).as_matrix() @ r0))]
    req = CartesianRequest(tuple(pts), position_tolerance=1e-3, orientation_tolerance=1e-2,
                           seed=robot.home)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    ctx = problem.cartesian
    s = np.array([0.0, 0.21, 0.5, 0.83, 1.0])
    qk = ctx.ik(s)
    tk = ctx.knot_times(s)
    v1 = ctx.knot_velocities(qk, s, tk)
    v2 = ctx.knot_velocities(qk[::-1], s[::-1], tk[::-1])  # from the cache, reordered
    raw = RawFk("ur5")
    xd = ctx.task_velocity_at(s, tk)
    for i in range(len(s)):
        pin.computeJointJacobians(raw.model, raw.data, qk[i])
        pin.updateFramePlacements(raw.model, raw.data)
        jac = pin.getFrameJacobian(raw.model, raw.data, raw.fid,
                                   pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        expect = np.linalg.pinv(jac, rcond=1e-9) @ xd[i]
        np.testing.assert_allclose(v1[i], expect, atol=1e-9)
        np.testing.assert_allclose(v2[len(s) - 1 - i], expect, atol=1e-9)


def test_a_search_whose_error_stops_falling_stops_early_and_reports_the_miss_it_measured():
    """Ruckig on the UR5 line at 1 mm, uniform knots: more knots do not help (with many it
    re-times them and leaves the path), so the knot search stops on the stall, says so, and the
    reported miss is the path deviation of an independent dense check (raw Pinocchio FK,
    distance to the eq. 3 line in closed form)."""
    robot, points, (a, b) = _ur5_line()
    problem, _, results = _plan(robot, points, ["ruckig"], "uniform", tol=1e-3, tol_o=1e-2,
                                seed=robot.home)
    res = results["ruckig"]
    assert res.ok, res.message
    dev = res.cartesian_deviation
    text = next(d.text for d in res.diagnostics if d.name == "cartesian_deviation")
    assert not dev.within_tolerance and "NOT met" in text and "stopped early" in text
    knots = next(d.values for d in res.diagnostics if d.name == "cartesian_knots")
    assert len(knots) < 200  # the cap of 2000 was not searched up to
    traj = res.trajectory
    t = np.linspace(0.0, traj.duration, DENSE)
    p, _ = RawFk("ur5")(traj.evaluate(t))
    path_err = np.max(_line_distance(p, a, b))  # path deviation: distance to the line
    assert path_err > 1e-3
    assert path_err <= dev.max_position_error * (1 + 1e-6) <= 1.05 * path_err


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.3, 2.0, np.pi - 1e-2, np.pi - 1e-5])
def test_rotation_vector_of_the_yaw_error_matches_the_rotation_it_was_built_from(angle):
    """The closed-form rotation vector used for partial orientation errors (SCARA yaw)
    returns the rotation vector the matrices were built from by scipy's from_rotvec."""
    from solvers.cartesian.orientation import rotation_vector

    axes = np.random.default_rng(7).normal(size=(64, 3))
    vec = axes / np.linalg.norm(axes, axis=1)[:, None] * angle
    got = rotation_vector(Rotation.from_rotvec(vec).as_matrix())
    np.testing.assert_allclose(got, vec, atol=1e-9)


@pytest.mark.parametrize("tol", [1e-3, 1e-8])
@pytest.mark.parametrize("case", ["scara", "ur5"])
def test_knot_ik_solved_together_reaches_the_requested_poses(case, tol):
    """The knots' IK, solved together: forward kinematics by Pinocchio straight from the URDF
    at the returned joints equals the requested pose (eq. 3 line, SLERP) to a thousandth of
    the tolerance (the dense branch's cubic where it is that close), and to 1e-9 when the
    tolerance is too tight for the cubic (Newton steps)."""
    from solvers.cartesian.path_ik import SEED_ACCEPT

    robot, points, (a, b) = (_scara_line if case == "scara" else _ur5_line)()
    req = CartesianRequest(tuple(points), position_tolerance=tol,
                           orientation_tolerance=10 * tol)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    ref = problem.cartesian
    s = np.random.default_rng(5).uniform(0.0, 1.0, 40)
    q = ref.ik(s)
    p, rot = RawFk(case)(q)
    bound = max(1e-9, SEED_ACCEPT * tol)
    np.testing.assert_allclose(p, a + s[:, None] * (b - a), rtol=0, atol=bound)
    r_req = ref.path.rotations_at(s)
    mask = [i - 3 for i in robot.task_mask if i >= 3]
    from solvers.cartesian.orientation import rotation_vector
    err = rotation_vector(r_req @ np.transpose(rot, (0, 2, 1)))[:, mask]
    assert np.max(np.abs(err)) <= max(1e-9, SEED_ACCEPT * 10 * tol)


def _scara_example(method):
    """The SCARA example's path (a half circle through a via point, a corner, a descent),
    planned with ``method`` at 1 mm: (problem, result)."""
    robot = get_robot("scara")
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    yaw = Rotation.from_rotvec([0.0, 0.0, 1.0]).as_quat()
    points = [CartesianPoint(np.array([0.5, 0.0, 0.25]), ident),
              CartesianPoint(np.array([0.2, 0.0, 0.25]), yaw, shape="arc_through",
                             arc_via=np.array([0.35, 0.15, 0.25])),
              CartesianPoint(np.array([0.2, 0.0, 0.2]), yaw)]
    problem, _, results = _plan(robot, points, [method], "adaptive", tol=1e-3, tol_o=1e-2)
    res = results[method]
    assert res.ok, res.message
    return problem, res


@pytest.mark.parametrize("method", ["linear", "cubic_spline", "trapezoid", "toppra", "ruckig",
                                    "cubic_task_velocities", "resolved_rate",
                                    "parabolic_blend"])
def test_path_deviation_on_an_arc_against_a_brute_force_nearest_point_search(method):
    """The SCARA example's path (a half circle through a via point, then a descent): the
    distance of each realised tool position (raw Pinocchio FK, 10x the reported sample density)
    to the nearest of 400 001 points of the path, found by a KD-tree: never above the reported
    path deviation, and the reported figure tight."""
    from scipy.spatial import cKDTree

    problem, res = _scara_example(method)
    # the path, densely, from the closed-form circle (centre (0.35, 0, 0.25), r = 0.15) and line
    phi = np.linspace(0.0, np.pi, 300001)
    arc = np.stack([0.35 + 0.15 * np.cos(phi), 0.15 * np.sin(phi), np.full_like(phi, 0.25)], 1)
    z = np.linspace(0.25, 0.2, 100001)
    line = np.stack([np.full_like(z, 0.2), np.zeros_like(z), z], 1)
    tree = cKDTree(np.concatenate([arc, line]))
    traj = res.trajectory
    per = 10 * REPORT_SAMPLES
    breaks = traj.breaks
    t = np.unique((breaks[:-1, None] + np.linspace(0, 1, per + 1)[None, :]
                   * np.diff(breaks)[:, None]).ravel())
    p, _ = RawFk("scara")(traj.evaluate(t))
    worst = float(np.max(tree.query(p)[0]))
    reported = res.cartesian_deviation.max_position_error
    # the tree's points lie up to 0.15 pi / 300000 m apart along the arc: a distance d to the
    # path comes out at most (spacing / 2)^2 / (2 d) too long
    slack = (0.15 * np.pi / 300000 / 2) ** 2 / (2 * reported) + 2e-9
    assert worst <= reported * (1 + 1e-6) + slack, (worst, reported)
    assert reported <= worst * 1.02 + slack, (worst, reported)


@pytest.mark.parametrize("method", ["linear", "cubic_spline", "parabolic_blend",
                                    "resolved_rate"])
def test_timing_and_speed_deviation_are_bounds_a_ten_times_denser_check_never_exceeds(method):
    """The SCARA example's path (an arc, a corner, a descent; the time law's phase switches
    and the corner put kinks in both figures): at 10x the reported sample density, the error
    at the same path parameter of the time law (raw Pinocchio FK against the path) and the
    tool speed's deviation from the requested one (raw Pinocchio Jacobian times the joint
    velocity, against the time derivative of the requested position by central differences)
    never exceed the reported figures."""
    problem, res = _scara_example(method)
    ref = problem.cartesian
    traj = res.trajectory
    breaks = traj.breaks
    t = np.unique((breaks[:-1, None] + np.linspace(0, 1, 10 * REPORT_SAMPLES + 1)[None, :]
                   * np.diff(breaks)[:, None]).ravel())
    raw = RawFk("scara")
    p, _ = raw(traj.evaluate(t))
    requested = ref.path.positions(ref.timelaw.s(t))
    timing = float(np.max(np.linalg.norm(p - requested, axis=1)))
    dev = res.cartesian_deviation
    assert timing <= dev.timing_position_error * (1 + 1e-6) + 1e-12, (timing, dev)
    qd = traj.evaluate(t, 1)
    speed = np.empty(len(t))
    for i, (q, v) in enumerate(zip(traj.evaluate(t), qd, strict=True)):
        pin.computeJointJacobians(raw.model, raw.data, q)
        pin.updateFramePlacements(raw.model, raw.data)
        jac = pin.getFrameJacobian(raw.model, raw.data, raw.fid,
                                   pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        speed[i] = np.linalg.norm(jac[:3] @ v)
    h = 1e-6
    tc = np.clip(t, h, ref.timelaw.duration - h)
    wanted = np.linalg.norm(ref.path.positions(ref.timelaw.s(tc + h))
                            - ref.path.positions(ref.timelaw.s(tc - h)), axis=1) / (2 * h)
    worst = float(np.max(np.abs(speed - wanted)) / np.max(wanted))
    assert worst <= dev.speed_deviation * (1 + 1e-6) + 1e-6, (worst, dev.speed_deviation)


@pytest.mark.parametrize("case", ["ur5", "planar"])
def test_toppra_retimes_the_cubic_splines_joint_curve_and_keeps_its_knots(case):
    """On a Cartesian request TOPPRA times the very curve the C2 spline method follows (the
    spline through the IK knots in the knots' time-law times): every TOPPRA sample lies on a
    dense sample of cubic_spline's joint trajectory (nearest neighbour by KD-tree, within
    what the sample's spacing allows), so the spline's knots carry the same path deviation
    and TOPPRA needs no more of them."""
    from scipy.spatial import cKDTree

    if case == "ur5":
        robot, points, _ = _ur5_line()
    else:
        robot = get_robot("planar_2dof")
        ident = np.array([0.0, 0.0, 0.0, 1.0])
        points = [CartesianPoint(np.array([1.2, 0.4, 0.0]), ident),
                  CartesianPoint(np.array([0.4, 1.2, 0.0]), ident)]
    _, _, results = _plan(robot, points, ["cubic_spline", "toppra"], tol=1e-4)
    spline, toppra = results["cubic_spline"], results["toppra"]
    assert spline.ok and toppra.ok, (spline.message, toppra.message)
    assert toppra.cartesian_deviation.knot_count <= spline.cartesian_deviation.knot_count
    ts = np.linspace(0.0, spline.trajectory.duration, 400001)
    qs = spline.trajectory.evaluate(ts)
    spacing = float(np.max(np.linalg.norm(np.diff(qs, axis=0), axis=1)))
    tt = np.linspace(0.0, toppra.trajectory.duration, 2001)
    d = cKDTree(qs).query(toppra.trajectory.evaluate(tt))[0]
    assert np.max(d) <= spacing, (np.max(d), spacing)


def _short_fast_ur5_line():
    """A UR5 line from home on which Ruckig cannot meet 0.3 mm (random seed 6 of a search
    for such cases): (robot, points, line ends)."""
    robot = get_robot("ur5")
    rng = np.random.default_rng(6)
    p0, r0 = robot.fk(robot.home)
    p1 = p0 + rng.uniform(-0.25, 0.25, 3)
    r1 = Rotation.from_rotvec(rng.uniform(-0.6, 0.6, 3)).as_matrix() @ r0
    return robot, [CartesianPoint(p0, _quat(r0)), CartesianPoint(p1, _quat(r1))], (p0, p1)


def test_a_follower_whose_followed_knots_miss_is_no_further_off_than_alone():
    """Ruckig follows TOPPRA's knots (here the spline's, which TOPPRA takes). On this line
    they led it 31 mm off the path, where its own search, alone in the Plan, stays within
    3 mm: the answer must not depend on the other methods asked for, for the worse."""
    robot, points, (p0, p1) = _short_fast_ur5_line()
    _, _, alone = _plan(robot, points, ["ruckig"], "adaptive", tol=3e-4, tol_o=3e-3)
    _, _, beside = _plan(robot, points, ["linear", "cubic_spline", "toppra", "ruckig"],
                         "adaptive", tol=3e-4, tol_o=3e-3)
    a, b = alone["ruckig"], beside["ruckig"]
    assert a.ok and b.ok
    assert (b.cartesian_deviation.max_position_error
            <= a.cartesian_deviation.max_position_error * (1 + 1e-9))
    traj = b.trajectory
    p, _ = RawFk("ur5")(traj.evaluate(np.linspace(0.0, traj.duration, 20001)))
    worst = float(np.max(_line_distance(p, p0, p1)))
    assert worst <= b.cartesian_deviation.max_position_error * (1 + 1e-6) + 1e-9


def test_a_method_no_step_of_which_meets_the_tolerance_is_not_stepped_to_the_knot_cap():
    """Ruckig alone on a short fast UR5 line at 0.3 mm: not even the shortest step (1/2000
    of the path) meets the tolerance on a local window. The step search used to accept that
    step and go on at it, one run per step, up to the 2000-knot cap (2015 runs, 6-8 s here);
    it now hands over to the global searches at once. The answer still says the tolerance
    was not met, and its path deviation still bounds a dense check of raw Pinocchio FK."""
    import re

    robot, points, (p0, p1) = _short_fast_ur5_line()
    _, _, results = _plan(robot, points, ["ruckig"], "adaptive", tol=3e-4, tol_o=3e-3)
    res = results["ruckig"]
    assert res.ok and not res.cartesian_deviation.within_tolerance
    text = next(d.text for d in res.diagnostics if d.name == "cartesian_knots")
    runs = int(re.search(r"(\d+) method runs in the search", text).group(1))
    assert runs < 100, text
    traj = res.trajectory
    t = np.linspace(0.0, traj.duration, 20001)
    p, _ = RawFk("ur5")(traj.evaluate(t))
    worst = float(np.max(_line_distance(p, p0, p1)))
    assert worst <= res.cartesian_deviation.max_position_error * (1 + 1e-6) + 1e-9
