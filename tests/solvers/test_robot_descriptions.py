"""Real-shaped robot descriptions: mimic joints, continuous joints, planning groups, trees.

Oracles: Pinocchio built directly from the same URDF text (``pin.buildModelFromXML(text,
mimic=True)``, configuration vector written here), the closed-form FK of the chain
(``robot_shapes.chain_fk``: a product of homogeneous matrices of the joint records), and,
for planning groups, a held joint staying where it was put in every sample.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import robot_shapes as rs

from solvers.kinematics.errors import PlanningGroupError, UrdfError
from solvers.kinematics.ik import ik, ik_path
from solvers.kinematics.loader import load_urdf

SHAPES = {"arm7_gripper": rs.ARM7_GRIPPER, "continuous_wrist": rs.CONTINUOUS_WRIST,
          "gantry": rs.GANTRY, "two_arm": rs.TWO_ARM}
RNG = np.random.default_rng(20261215)


def pin_q(model: pin.Model, values: dict[str, float]) -> np.ndarray:
    """Pinocchio's configuration from joint values by name (mimic joints have none)."""
    out = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        if jm.nq == 0:
            continue
        v = values[model.names[i]]
        out.extend([math.cos(v), math.sin(v)] if jm.nq == 2 else [v])
    return np.array(out)


def random_values(robot, n):
    lo, hi = robot.seed_box()
    return RNG.uniform(lo, hi, (n, robot.dof))


# ---------------------------------------------------------------- FK against both oracles
@pytest.mark.parametrize("decorated", [False, True], ids=["plain", "decorated"])
@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_every_frame_matches_pinocchio_and_the_closed_form(shape, decorated):
    joints = SHAPES[shape]
    text = rs.urdf(joints, shape)
    if decorated:
        text = rs.decorate(text)
    robot = load_urdf(text)
    oracle = pin.buildModelFromXML(text, mimic=True)
    data = oracle.createData()
    qs = random_values(robot, 12)
    if shape == "continuous_wrist":
        qs[:, [0, 5]] = RNG.uniform(-12, 12, (12, 2))  # plain angles far beyond ±π
    for frame in rs.leaf_links(joints) + [robot.tool_frame]:
        pos, rot, jac = robot.fk_jacobians(qs, frame)
        fid = oracle.getFrameId(frame)
        for k, q in enumerate(qs):
            by_name = dict(zip(robot.joint_names, q, strict=True))
            p_cf, r_cf = rs.chain_fk(joints, by_name, frame)
            np.testing.assert_allclose(pos[k], p_cf, atol=1e-12)
            np.testing.assert_allclose(rot[k], r_cf, atol=1e-12)
            qp = pin_q(oracle, by_name)
            pin.forwardKinematics(oracle, data, qp)
            pl = pin.updateFramePlacement(oracle, data, fid)
            np.testing.assert_allclose(pos[k], pl.translation, atol=1e-12)
            j_ref = pin.computeFrameJacobian(oracle, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(jac[k], j_ref, atol=1e-12)
            p1, r1 = robot.fk(q, frame)  # the single-sample path agrees too
            np.testing.assert_allclose(p1, p_cf, atol=1e-12)
            np.testing.assert_allclose(robot.jacobian(q, frame), j_ref, atol=1e-12)


def test_mimic_finger_follows_its_leader():
    robot = load_urdf(rs.urdf(rs.ARM7_GRIPPER))
    assert "finger_joint2" not in robot.joint_names
    (m,) = robot.mimic_joints
    assert (m.name, m.leader, m.multiplier, m.offset, m.kind) == (
        "finger_joint2", "finger_joint1", 1.0, 0.0, "prismatic")
    q = np.concatenate([rs.ARM7_READY, [0.03]])
    left, _ = robot.fk(q, "left_finger")
    right, _ = robot.fk(q, "right_finger")
    assert np.linalg.norm(left - right) == pytest.approx(0.06, abs=1e-12)  # 2 × 0.03 apart
    assert robot.mimic_positions(q) == {"finger_joint2": pytest.approx(0.03)}


def test_mimic_multiplier_and_offset_against_the_closed_form():
    """Planar 2-link arm whose elbow mimics the shoulder: q2 = -2 q1 + 0.3."""
    joints = [rs.J("j1", "revolute", "base", "l1", axis=(0, 0, 1)),
              rs.J("j2", "revolute", "l1", "l2", (1.0, 0, 0), axis=(0, 0, 1), lower=-10,
                   upper=10, mimic=("j1", -2.0, 0.3)),
              rs.J("tip", "fixed", "l2", "tool", (0.8, 0, 0))]
    robot = load_urdf(rs.urdf(joints))
    assert robot.dof == 1 and robot.tool_frame == "tool"
    th = np.linspace(-2, 2, 9)
    pos, _, jac = robot.fk_jacobians(th[:, None])
    q2 = -2 * th + 0.3
    np.testing.assert_allclose(pos[:, 0], np.cos(th) + 0.8 * np.cos(th + q2), atol=1e-12)
    np.testing.assert_allclose(pos[:, 1], np.sin(th) + 0.8 * np.sin(th + q2), atol=1e-12)
    # d/dθ of the closed form: the mimic's column enters with its multiplier
    np.testing.assert_allclose(jac[:, 0, 0], -np.sin(th) + 0.8 * np.sin(th + q2), atol=1e-12)


# ---------------------------------------------------------------- planning groups
def test_default_tool_frame_and_chains_pick_the_arm_not_the_fingers():
    robot = load_urdf(rs.urdf(rs.ARM7_GRIPPER))
    assert robot.tool_frame == "hand_tcp"
    assert robot.chain_joints() == rs.ARM7_JOINTS
    assert robot.chain_joints("left_finger") == (*rs.ARM7_JOINTS, "finger_joint1")
    # the right finger moves through the mimic: its group plans the leader
    assert robot.chain_joints("right_finger") == (*rs.ARM7_JOINTS, "finger_joint1")
    two = load_urdf(rs.urdf(rs.TWO_ARM))
    assert two.chain_joints("left_tool") == ("left_shoulder_joint", "left_elbow_joint",
                                             "left_wrist_joint")
    assert two.chain_joints("torso") == ()


def test_held_joints_stay_put_in_every_sample():
    robot = load_urdf(rs.urdf(rs.ARM7_GRIPPER))
    group = robot.planning_group(rs.ARM7_JOINTS, {"finger_joint1": 0.025})
    assert group.dof == 7 and group.joint_names == rs.ARM7_JOINTS
    assert [(h.name, h.position, h.leader) for h in group.held_joints()] == [
        ("finger_joint1", 0.025, ""), ("finger_joint2", 0.025, "finger_joint1")]
    qs = random_values(group, 20)
    for frame in ("left_finger", "right_finger", "hand_tcp"):
        pos, rot, jac = group.fk_jacobians(qs, frame)
        full = np.hstack([qs, np.full((20, 1), 0.025)])
        pos_f, rot_f, jac_f = robot.fk_jacobians(full, frame)
        for k in range(20):
            by_name = dict(zip(rs.ARM7_JOINTS, qs[k], strict=True)) | {"finger_joint1": 0.025}
            p_cf, r_cf = rs.chain_fk(rs.ARM7_GRIPPER, by_name, frame)
            np.testing.assert_allclose(pos[k], p_cf, atol=1e-12)
            np.testing.assert_allclose(rot[k], r_cf, atol=1e-12)
        np.testing.assert_allclose(jac, jac_f[:, :, :7], atol=1e-15)
    # the default hold is the neutral position: 0 moved inside the limits
    default = robot.planning_group(rs.ARM7_JOINTS)
    assert [h.position for h in default.held_joints()] == [0.0, 0.0]
    arm_only = robot.planning_group(rs.ARM7_JOINTS[:3] + rs.ARM7_JOINTS[4:] + ("finger_joint1",))
    (held4,) = [h for h in arm_only.held_joints() if h.name == "arm_joint4"]
    assert held4.position == -0.0698  # 0 is outside [-3.0718, -0.0698]


def test_whole_group_is_the_robot_itself_and_groups_are_cached():
    robot = load_urdf(rs.urdf(rs.TWO_ARM))
    assert robot.planning_group(robot.joint_names) is robot
    a = robot.planning_group(["right_wrist_joint", "right_shoulder_joint", "right_elbow_joint"])
    b = robot.planning_group(["right_shoulder_joint", "right_elbow_joint", "right_wrist_joint"])
    assert a is b and a.joint_names[0] == "right_shoulder_joint"
    assert a.task_axes == ("x", "y", "z")
    assert a.root_model is robot and not a.is_whole


@pytest.mark.parametrize(("joints", "held", "kind", "field"), [
    (["finger_joint2"], None, "mimic", "planning_joints"),
    (["nope"], None, "unknown", "planning_joints"),
    (["arm_joint1", "arm_joint1"], None, "duplicate", "planning_joints"),
    ([], None, "empty", "planning_joints"),
    (list(rs.ARM7_JOINTS), {"finger_joint2": 0.01}, "mimic", "held_positions"),
    (list(rs.ARM7_JOINTS), {"arm_joint1": 0.1}, "planned", "held_positions"),
    (list(rs.ARM7_JOINTS), {"finger_joint1": 0.5}, "range", "held_positions"),
    (list(rs.ARM7_JOINTS), {"finger_joint1": math.nan}, "range", "held_positions"),
])
def test_bad_planning_groups_name_the_joint_and_field(joints, held, kind, field):
    robot = load_urdf(rs.urdf(rs.ARM7_GRIPPER))
    with pytest.raises(PlanningGroupError) as err:
        robot.planning_group(joints, held)
    assert err.value.kind == kind and err.value.field == field
    if joints and kind != "empty":
        assert err.value.joint in str(err.value)


# ---------------------------------------------------------------- continuous joints
def test_continuous_joints_take_plain_angles_without_limits():
    robot = load_urdf(rs.urdf(rs.CONTINUOUS_WRIST))
    assert robot.dof == 6 and robot.pin_model.nq == 8 and robot.pin_model.nv == 6
    kinds = [j.kind for j in robot.joints]
    assert kinds == ["continuous", "revolute", "revolute", "revolute", "revolute", "continuous"]
    assert robot.lower[0] == -np.inf and robot.upper[5] == np.inf
    q = rs.CONTINUOUS_WRIST_START.copy()
    p0, r0 = robot.fk(q)
    q[5] += 2 * np.pi
    p1, r1 = robot.fk(q)
    np.testing.assert_allclose(p1, p0, atol=1e-12)
    np.testing.assert_allclose(r1, r0, atol=1e-12)


def test_continuous_wrist_turns_past_pi_without_a_jump():
    """The tool turns 5 rad about its own z: wrist 3 runs continuously from 0 to 5 rad."""
    robot = load_urdf(rs.urdf(rs.CONTINUOUS_WRIST))
    q0 = rs.CONTINUOUS_WRIST_START
    p0, r0 = robot.fk(q0)
    turn = np.linspace(0.0, 5.0, 41)
    poses = [(p0, r0 @ rs._axis_rotation((0, 0, 1), a)) for a in turn]
    res = ik_path(robot, poses, seed=q0)
    assert res.max_residual < 1e-9
    np.testing.assert_allclose(res.q[:, 5] - q0[5], turn, atol=1e-8)  # no wrap to ±π
    np.testing.assert_allclose(res.q[:, :5], np.tile(q0[:5], (41, 1)), atol=1e-8)


def test_ik_on_a_continuous_joint_robot_reaches_the_pose():
    robot = load_urdf(rs.urdf(rs.CONTINUOUS_WRIST))
    target_q = np.array([2.5, -1.0, 1.2, -1.5, -1.2, 4.0])
    pose = robot.fk(target_q)
    sol = ik(robot, pose, seed=rs.CONTINUOUS_WRIST_START)
    assert sol.converged
    p, r = rs.chain_fk(rs.CONTINUOUS_WRIST, dict(zip(robot.joint_names, sol.q, strict=True)),
                       "tool0")
    np.testing.assert_allclose(p, pose[0], atol=1e-9)
    np.testing.assert_allclose(r, pose[1], atol=1e-9)


# ---------------------------------------------------------------- gantry, two arms
def test_gantry_rail_carries_the_arm_along_a_line_longer_than_its_reach():
    robot = load_urdf(rs.urdf(rs.GANTRY))
    q0 = rs.GANTRY_START
    p0, r0 = robot.fk(q0)
    poses = [(p0 + [s, 0.0, 0.0], r0) for s in np.linspace(0.0, 1.3, 27)]
    res = ik_path(robot, poses, seed=q0)
    assert res.max_residual < 1e-9
    for q, (p, r) in zip(res.q, poses, strict=True):
        p_cf, r_cf = rs.chain_fk(rs.GANTRY, dict(zip(robot.joint_names, q, strict=True)),
                                 "tool0")
        np.testing.assert_allclose(p_cf, p, atol=1e-9)
        np.testing.assert_allclose(r_cf, r, atol=1e-9)
    assert res.q[-1, 0] - res.q[0, 0] > 0.4  # the rail moved: the arm alone reaches 0.85 m


def test_two_arm_tree_group_of_the_left_tool_holds_the_right_arm():
    robot = load_urdf(rs.urdf(rs.TWO_ARM))
    left = robot.planning_group(robot.chain_joints("left_tool"),
                                {"right_elbow_joint": 0.7})
    q = rs.TWO_ARM_START["left"]
    p_left, _ = left.fk(q, "left_tool")
    p_right, _ = left.fk(q, "right_tool")
    names = dict(zip(left.joint_names, q, strict=True)) | {"right_elbow_joint": 0.7}
    np.testing.assert_allclose(p_left, rs.chain_fk(rs.TWO_ARM, names, "left_tool")[0],
                               atol=1e-12)
    np.testing.assert_allclose(p_right, rs.chain_fk(rs.TWO_ARM, names, "right_tool")[0],
                               atol=1e-12)
    # IK of the group moves only the left arm
    target = (p_left + [0.05, 0.02, -0.03], np.eye(3))
    sol = ik(left, target, frame="left_tool", seed=q)
    assert sol.converged and sol.q.shape == (3,)


# ---------------------------------------------------------------- limits, warnings, errors
def test_urdf_velocity_limits_are_used_and_missing_ones_are_inf():
    joints = [j if j.name != "elbow_joint" else rs.J(j.name, j.type, j.parent, j.child, j.xyz,
                                                     j.rpy, j.axis, j.lower, j.upper, None)
              for j in rs.CONTINUOUS_WRIST]
    robot = load_urdf(rs.urdf(joints))
    v = dict(zip(robot.joint_names, robot.max_velocity, strict=True))
    assert v["shoulder_pan_joint"] == 3.15 and v["wrist_3_joint"] == 3.15
    assert v["elbow_joint"] == np.inf
    assert np.all(np.isinf(robot.max_acceleration))  # URDF cannot hold them


def test_warnings_name_what_was_ignored_and_the_meshes_not_opened():
    robot = load_urdf(rs.decorate(rs.urdf(rs.ARM7_GRIPPER)))
    text = "\n".join(robot.warnings)
    for needle in ("<transmission>", "<gazebo>", "<ros2_control>", "link <visual>",
                   "link <inertial>", "<dynamics>", "effort", "not opened",
                   rs.MESH_FILES[0], rs.MESH_FILES[1]):
        assert needle in text


@pytest.mark.parametrize(("edit", "message"), [
    (lambda js: js + [rs.J("x", "revolute", "hand", "extra", mimic=("finger_joint2", 1, 0))],
     "itself a mimic joint"),
    (lambda js: js + [rs.J("x", "revolute", "hand", "extra", mimic=("finger_joint1", 1, 0))],
     "revolute or both prismatic"),
    (lambda js: js + [rs.J("x", "prismatic", "hand", "extra", mimic=("finger_joint1", 0.0, 0))],
     "multiplier 0"),
    (lambda js: js + [rs.J("x", "revolute", "hand", "extra", mimic=("arm_joint8", 1, 0))],
     "fixed joint"),
])
def test_bad_mimic_relations_are_urdf_errors(edit, message):
    with pytest.raises(UrdfError, match=message):
        load_urdf(rs.urdf(edit(list(rs.ARM7_GRIPPER))))


def test_a_revolute_joint_without_limits_names_the_joint_and_field():
    text = rs.urdf(rs.ARM7_GRIPPER).replace('lower="-1.7628" upper="1.7628" ', "")
    with pytest.raises(UrdfError, match=r"joint 'arm_joint2'.*limit\.lower"):
        load_urdf(text)
