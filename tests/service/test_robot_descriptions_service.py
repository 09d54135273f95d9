"""Plan and Sample on real-shaped URDFs, joint and Cartesian, with planning groups.

Robots (tests/robot_shapes.py, written by the tests): a 7-DOF arm with a mimic two-finger
gripper (in the decorated form real files have: meshes, transmissions, gazebo tags), a
UR5-class arm with continuous base and wrist joints, a prismatic gantry under an arm, a
two-arm tree. Oracles: the closed-form FK of the chain (robot_shapes.chain_fk) applied to an
independent evaluation of the returned pieces (svc_helpers.evaluate_pieces) or to the
streamed samples, with the held joints at the positions the request gave -- so a held joint
that moved would show as path error -- and the geometric line the tool must follow.
"""

from __future__ import annotations

import grpc
import numpy as np
import pytest
import robot_shapes as rs
from isochron.v1 import isochron_pb2 as pb
from svc_helpers import call_error, dur, evaluate_pieces

TOL = 1e-3  # m, Cartesian position tolerance of the requests


def _quat(rot: np.ndarray) -> pb.Quaternion:
    import pinocchio as pin

    q = pin.Quaternion(rot)
    return pb.Quaternion(x=q.x, y=q.y, z=q.z, w=q.w)


def _limits(names, acceleration=4.0, velocity=None):
    out = []
    for n in names:
        lim = pb.JointLimits(joint_name=n, max_acceleration=acceleration)
        if velocity is not None:
            lim.max_velocity = velocity
        out.append(lim)
    return out


# one case per shape: joints, URDF text, tool frame, planning joints, held positions,
# start configuration of the planning joints, Cartesian offset of the line (m)
CASES = {
    "arm7_gripper": (rs.ARM7_GRIPPER, rs.decorate(rs.urdf(rs.ARM7_GRIPPER, "arm7")), "",
                     rs.ARM7_JOINTS, {"finger_joint1": 0.02}, rs.ARM7_READY,
                     np.array([0.10, -0.12, 0.05])),
    "continuous_wrist": (rs.CONTINUOUS_WRIST, rs.urdf(rs.CONTINUOUS_WRIST, "cw"), "",
                         tuple(j.name for j in rs.CONTINUOUS_WRIST if j.type != "fixed"), {},
                         rs.CONTINUOUS_WRIST_START, np.array([-0.15, -0.10, 0.05])),
    "gantry": (rs.GANTRY, rs.urdf(rs.GANTRY, "gantry"), "",
               tuple(j.name for j in rs.GANTRY if j.type != "fixed"), {}, rs.GANTRY_START,
               np.array([0.9, 0.0, 0.0])),
    # the rail is held (at 0.7 m) while the arm plans: a held joint on the tool's chain
    "gantry_rail_held": (rs.GANTRY, rs.urdf(rs.GANTRY, "gantry"), "",
                         tuple(j.name for j in rs.GANTRY if j.type not in ("fixed", "prismatic")),
                         {"rail_joint": 0.7}, rs.GANTRY_START[1:], np.array([0.1, -0.1, 0.05])),
    "two_arm": (rs.TWO_ARM, rs.urdf(rs.TWO_ARM, "two_arm"), "left_tool",
                ("left_shoulder_joint", "left_elbow_joint", "left_wrist_joint"),
                {"right_shoulder_joint": 0.4, "right_elbow_joint": -0.3},
                rs.TWO_ARM_START["left"], np.array([-0.08, -0.03, 0.05])),
}


def _tool(case):
    joints, _, frame, *_ = CASES[case]
    return frame or {"arm7_gripper": "hand_tcp"}.get(case, "tool0")


def _full(case, q_planning: np.ndarray) -> list[dict]:
    """Joint values by name per sample: the planning joints, the held ones as requested."""
    _, _, _, names, held, *_ = CASES[case]
    return [dict(zip(names, row, strict=True)) | held for row in np.atleast_2d(q_planning)]


def cartesian_request(case, methods=("cubic_spline",)) -> tuple[pb.PlanRequest, np.ndarray,
                                                                np.ndarray]:
    joints, text, frame, names, held, q0, offset = CASES[case]
    p0, r0 = rs.chain_fk(joints, _full(case, q0)[0], _tool(case))
    p1 = p0 + offset
    points = [pb.CartesianPoint(pose=pb.Pose(position=pb.Vector3(x=p[0], y=p[1], z=p[2]),
                                             orientation=_quat(r0)),
                                time_from_start=dur(t), shape=pb.SEGMENT_SHAPE_LINE)
              for p, t in ((p0, 0.0), (p1, 3.0))]
    spec = pb.RobotSpec(urdf=text, tool_frame=frame, held_positions=held)
    if case == "two_arm":  # (gantry_rail_held: the default group less the held rail)
        spec.planning_joints.extend(names)
    req = pb.PlanRequest(
        robot=spec, methods=list(methods),
        cartesian_waypoints=pb.CartesianWaypoints(points=points, seed_positions=list(q0)),
        cartesian_tolerance=pb.CartesianTolerance(position=TOL, orientation=1e-2),
        limits=_limits(names))
    return req, p0, p1


def joint_request(case, methods=("trapezoid", "cubic_spline", "toppra")) -> pb.PlanRequest:
    joints, text, frame, names, held, q0, _ = CASES[case]
    steps = np.array([[0.0] * len(names), [0.3] * len(names), [-0.2] * len(names)])
    q = q0 + np.cumsum(steps, axis=0)
    if case == "continuous_wrist":
        q[:, -1] = [0.0, 4.0, 7.5]  # a continuous joint beyond 2π: plain angles
    points = [pb.JointPoint(positions=row.tolist()) for row in q]
    return pb.PlanRequest(
        robot=pb.RobotSpec(urdf=text, held_positions=held), methods=list(methods),
        joint_waypoints=pb.JointWaypoints(joint_names=list(names), points=points),
        limits=_limits(names, velocity=None))


def _held(response) -> dict[str, float]:
    return {d.text: d.values[0] for d in response.diagnostics if d.name == "held_joint"}


def _off_line(xyz, a, b):
    d = b - a
    s = np.clip((xyz - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(xyz - (a + s[:, None] * d), axis=1)


@pytest.mark.parametrize("case", sorted(CASES))
def test_cartesian_plan_follows_the_line_with_the_held_joints_where_requested(
        isochron_stub, case):
    joints, _, _, names, held, *_ = CASES[case]
    req, p0, p1 = cartesian_request(case)
    response = isochron_stub.Plan(req, timeout=300)
    assert tuple(response.joint_names) == names
    expected_held = dict(held)
    if case == "arm7_gripper":
        expected_held["finger_joint2"] = held["finger_joint1"]  # the mimic follows its leader
    if case == "two_arm":
        expected_held["right_wrist_joint"] = 0.0  # not given: neutral
    assert _held(response) == pytest.approx(expected_held)
    (r,) = response.results
    assert r.status == pb.METHOD_STATUS_OK, (r.reason, r.message)
    duration = r.duration.seconds + r.duration.nanos * 1e-9
    q = evaluate_pieces(r.trajectory, np.linspace(0.0, duration, 601))
    xyz = np.array([rs.chain_fk(joints, v, _tool(case))[0] for v in _full(case, q)])
    np.testing.assert_allclose(xyz[0], p0, atol=1e-6)
    np.testing.assert_allclose(xyz[-1], p1, atol=1e-6)
    dev = r.cartesian_deviation
    assert dev.within_tolerance, (dev.max_position_error, dev.knot_count)
    assert _off_line(xyz, p0, p1).max() <= dev.max_position_error * (1 + 1e-3) + 1e-9


@pytest.mark.parametrize("case", sorted(CASES))
def test_cartesian_sample_streams_the_planning_joints(isochron_stub, case):
    joints, *_ = CASES[case]
    req, p0, p1 = cartesian_request(case)
    chunks = list(isochron_stub.Sample(pb.SampleRequest(plan=req, method="cubic_spline",
                                                         sample_period=dur(0.02)),
                                       timeout=300))
    names = CASES[case][3]
    assert all(tuple(c.joint_names) == names for c in chunks)
    q = np.array([p.positions for c in chunks for p in c.points])
    assert q.shape[1] == len(names)
    xyz = np.array([rs.chain_fk(joints, v, _tool(case))[0] for v in _full(case, q)])
    bound = chunks[0].result.cartesian_deviation.max_position_error
    assert _off_line(xyz, p0, p1).max() <= bound * (1 + 1e-3) + 1e-9
    np.testing.assert_allclose(xyz[-1], p1, atol=1e-6)


@pytest.mark.parametrize("case", sorted(CASES))
def test_joint_plan_and_sample_on_the_planning_joints(isochron_stub, case):
    _, _, _, names, held, *_ = CASES[case]
    req = joint_request(case)
    response = isochron_stub.Plan(req, timeout=300)
    assert tuple(response.joint_names) == names
    if held:
        assert set(_held(response)) >= set(held)
    else:
        assert _held(response) == {}
    wanted = np.array([p.positions for p in req.joint_waypoints.points])
    for r in response.results:
        assert r.status == pb.METHOD_STATUS_OK, (r.method, r.reason, r.message)
        assert r.limits_ok, r.method
        duration = r.duration.seconds + r.duration.nanos * 1e-9
        ends = evaluate_pieces(r.trajectory, np.array([0.0, duration]))
        np.testing.assert_allclose(ends, wanted[[0, -1]], atol=1e-9)
        # URDF velocity limits are the ones checked (the request gave accelerations only)
        v = {c.joint_name: c.velocity.limit for c in r.joint_checks}
        expected = {j.name: j.velocity for j in CASES[case][0] if j.name in names}
        assert v == pytest.approx(expected)
    chunks = list(isochron_stub.Sample(pb.SampleRequest(plan=req, method="trapezoid",
                                                         sample_period=dur(0.01)),
                                       timeout=300))
    q = np.array([p.positions for c in chunks for p in c.points])
    np.testing.assert_allclose(q[0], wanted[0], atol=1e-9)
    np.testing.assert_allclose(q[-1], wanted[-1], atol=1e-9)
    if case == "continuous_wrist":  # no wrap: the angle runs up to 7.5 rad as sent
        assert q[:, -1].max() == pytest.approx(7.5, abs=1e-9)
        assert np.all(np.abs(np.diff(q[:, -1])) < 3.15 * 0.01 * 1.01)


# ---------------------------------------------------------------- bad requests
def test_a_mimic_joint_cannot_be_planned(isochron_stub):
    req = joint_request("arm7_gripper")
    req.joint_waypoints.joint_names[2] = "finger_joint2"
    err = call_error(isochron_stub.Plan, req, timeout=60)
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT and err.reason == "MIMIC_JOINT"
    assert err.violations[0][0] == "joint_waypoints.joint_names[2]"
    assert "finger_joint1" in err.violations[0][1]


def test_a_joint_with_no_velocity_limit_anywhere_names_the_joint_and_field(isochron_stub):
    joints = [j if j.name != "elbow_joint" else rs.J(j.name, j.type, j.parent, j.child, j.xyz,
                                                     j.rpy, j.axis, j.lower, j.upper, None)
              for j in rs.CONTINUOUS_WRIST]
    req = joint_request("continuous_wrist")
    req.robot.urdf = rs.urdf(joints)
    err = call_error(isochron_stub.Plan, req, timeout=60)
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT and err.reason == "MISSING_LIMIT"
    field, text = err.violations[0]
    assert field == "limits[2].max_velocity"
    assert "elbow_joint" in text and "max_velocity" in text


@pytest.mark.parametrize(("edit", "reason", "field"), [
    (lambda r: r.robot.held_positions.update({"finger_joint2": 0.01}), "MIMIC_JOINT",
     'robot.held_positions["finger_joint2"]'),
    (lambda r: r.robot.held_positions.update({"finger_joint1": 0.5}), "POSITION_OUT_OF_RANGE",
     'robot.held_positions["finger_joint1"]'),
    (lambda r: (r.robot.planning_joints.extend(rs.ARM7_JOINTS),
                r.robot.held_positions.update({"arm_joint3": 0.1})), "INVALID_VALUE",
     'robot.held_positions["arm_joint3"]'),
    (lambda r: r.robot.planning_joints.extend(["arm_joint1", "wrist"]), "UNKNOWN_JOINT",
     "robot.planning_joints[1]"),
    (lambda r: r.robot.planning_joints.append("finger_joint2"), "MIMIC_JOINT",
     "robot.planning_joints[0]"),
    (lambda r: r.cartesian_waypoints.seed_positions.append(0.0), "JOINT_COUNT_MISMATCH",
     "cartesian_waypoints.seed_positions"),
])
def test_bad_planning_group_fields(isochron_stub, edit, reason, field):
    req, _, _ = cartesian_request("arm7_gripper")
    edit(req)
    err = call_error(isochron_stub.Plan, req, timeout=60)
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    assert (err.reason, err.violations[0][0]) == (reason, field)
