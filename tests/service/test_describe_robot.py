"""DescribeRobot: what the server built, against the joint records the URDF was written from.

Oracles: the records of tests/robot_shapes.py (types, limits, mimic relations, parent and
child links, the chain of every leaf link walked here from the records), the decorations
added to the file (the mesh names must be reported as not opened), ListRobots for a built-in.
"""

from __future__ import annotations

import math

import grpc
import pytest
import robot_shapes as rs
from isochron.v1 import isochron_pb2 as pb
from svc_helpers import call_error

SHAPES = {"arm7_gripper": rs.ARM7_GRIPPER, "continuous_wrist": rs.CONTINUOUS_WRIST,
          "gantry": rs.GANTRY, "two_arm": rs.TWO_ARM}


def expected_chain(joints, leaf) -> tuple[list[str], list[str]]:
    """(planning joints, mimic joints) between the root and ``leaf``, from the records."""
    by_child = {j.child: j for j in joints}
    order = [j.name for j in joints if j.type != "fixed" and j.mimic is None]
    on, mimic, link = set(), [], leaf
    while link in by_child:
        j = by_child[link]
        if j.type != "fixed":
            if j.mimic is None:
                on.add(j.name)
            else:
                on.add(j.mimic[0])
                mimic.append(j.name)
        link = j.parent
    return [n for n in order if n in on], mimic[::-1]


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_description_matches_the_records_the_urdf_was_written_from(isochron_stub, shape):
    joints = SHAPES[shape]
    text = rs.decorate(rs.urdf(joints, shape))
    d = isochron_stub.DescribeRobot(pb.DescribeRobotRequest(robot=pb.RobotSpec(urdf=text)),
                                    timeout=60)
    moving = [j for j in joints if j.type != "fixed"]
    assert [j.name for j in d.joints] == [j.name for j in moving]
    for jd, rec in zip(d.joints, moving, strict=True):
        assert (jd.parent_link, jd.child_link) == (rec.parent, rec.child)
        assert jd.type == rec.type
        if rec.mimic is not None:
            assert (jd.mimic_leader, jd.mimic_multiplier, jd.mimic_offset) == rec.mimic
            assert not jd.HasField("max_velocity")
            continue
        assert jd.mimic_leader == ""
        if rec.type == "continuous":
            assert not jd.position_limited
        else:
            assert jd.position_limited and (jd.lower, jd.upper) == (rec.lower, rec.upper)
        assert jd.max_velocity == rec.velocity
        assert not jd.HasField("max_acceleration")  # a URDF cannot hold it
    leaves = rs.leaf_links(joints)
    assert sorted(c.tool_frame for c in d.chains) == sorted(leaves)
    for c in d.chains:
        assert (list(c.joints), list(c.mimic_joints)) == expected_chain(joints, c.tool_frame)
    chain_of_tool = {c.tool_frame: list(c.joints) for c in d.chains}[d.tool_frame]
    assert list(d.planning_joints) == chain_of_tool
    assert d.tool_frame == d.default_tool_frame
    links = {j.child for j in joints} | {j.parent for j in joints}
    assert set(d.frames) == links
    roots = {j.parent for j in joints} - {j.child for j in joints}
    assert {d.root_link} == roots
    text_w = "\n".join(d.warnings)
    for needle in ("<transmission>", "<gazebo>", "not opened", rs.MESH_FILES[0],
                   "max_acceleration"):
        assert needle in text_w
    held = {h.name: (h.position, h.mimic_leader) for h in d.held_joints}
    planned = set(d.planning_joints)
    for rec in moving:
        if rec.name in planned:
            assert rec.name not in held
        elif rec.mimic is None:
            assert held[rec.name] == (min(max(0.0, rec.lower), rec.upper)
                                      if rec.type != "continuous" else 0.0, "")


def test_the_tool_frame_picks_the_chain_and_held_positions_are_reported(isochron_stub):
    spec = pb.RobotSpec(urdf=rs.urdf(rs.TWO_ARM), tool_frame="left_tool",
                        held_positions={"right_elbow_joint": -0.4})
    d = isochron_stub.DescribeRobot(pb.DescribeRobotRequest(robot=spec), timeout=60)
    assert list(d.planning_joints) == ["left_shoulder_joint", "left_elbow_joint",
                                       "left_wrist_joint"]
    assert [(h.name, h.position) for h in d.held_joints] == [
        ("right_shoulder_joint", 0.0), ("right_elbow_joint", -0.4), ("right_wrist_joint", 0.0)]
    assert list(d.task_axes) == ["x", "y", "z"]  # a 3-DOF arm places its tool, no more
    spec.planning_joints.extend(["left_shoulder_joint", "left_elbow_joint"])
    d2 = isochron_stub.DescribeRobot(pb.DescribeRobotRequest(robot=spec), timeout=60)
    assert list(d2.planning_joints) == ["left_shoulder_joint", "left_elbow_joint"]
    assert "left_wrist_joint" in {h.name for h in d2.held_joints}


def test_a_builtin_robot_is_described_as_listrobots_lists_it(isochron_stub):
    listed = {r.name: r for r in isochron_stub.ListRobots(pb.ListRobotsRequest()).robots}
    d = isochron_stub.DescribeRobot(
        pb.DescribeRobotRequest(robot=pb.RobotSpec(name="ur5")), timeout=60)
    ur5 = listed["ur5"]
    assert [j.name for j in d.joints] == [j.name for j in ur5.joints]
    for jd, j in zip(d.joints, ur5.joints, strict=True):
        assert (jd.lower, jd.upper, jd.max_velocity, jd.max_acceleration, jd.max_jerk) == (
            j.lower, j.upper, j.max_velocity, j.max_acceleration, j.max_jerk)
    assert d.default_tool_frame == ur5.tool_frame and not d.held_joints
    assert list(d.task_axes) == ["x", "y", "z", "rx", "ry", "rz"]


@pytest.mark.parametrize(("spec", "reason", "field"), [
    (pb.RobotSpec(), "MISSING_ROBOT", "robot"),
    (pb.RobotSpec(name="nope"), "UNKNOWN_ROBOT", "robot.name"),
    (pb.RobotSpec(urdf="<robot"), "MALFORMED_URDF", "robot.urdf"),
    (pb.RobotSpec(name="ur5", tool_frame="gripper"), "UNKNOWN_FRAME", "robot.tool_frame"),
    (pb.RobotSpec(urdf=rs.urdf(rs.ARM7_GRIPPER), planning_joints=["finger_joint2"]),
     "MIMIC_JOINT", "robot.planning_joints[0]"),
    (pb.RobotSpec(urdf=rs.urdf(rs.ARM7_GRIPPER), held_positions={"finger_joint1": math.inf}),
     "INVALID_NUMBER", 'robot.held_positions["finger_joint1"]'),
    (pb.RobotSpec(urdf=rs.urdf(rs.TWO_ARM), tool_frame="torso"), "INVALID_VALUE",
     "robot.tool_frame"),
])
def test_bad_describe_requests(isochron_stub, spec, reason, field):
    err = call_error(isochron_stub.DescribeRobot, pb.DescribeRobotRequest(robot=spec),
                     timeout=60)
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    assert (err.reason, err.violations[0][0]) == (reason, field)
