"""Kinematic models against independent oracles.

Oracles: closed-form direct geometric models written here (2-DOF planar arm, SCARA), the
standard Denavit-Hartenberg product of homogeneous matrices with the public UR5 parameters,
central finite differences of those closed forms for the Jacobians, and the analytic
manipulability l1 l2 |sin q2| of the planar arm.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers.kinematics import model as km
from solvers.kinematics.model import FrameError, UrdfError, builtin_robots, load_urdf

DATA = Path(__file__).resolve().parents[1] / "data"
L1, L2 = 1.0, 0.8  # planar arm link lengths, m (robots/planar_2dof.urdf)
SCARA_H, SCARA_A1, SCARA_A2, SCARA_FLANGE = 0.40, 0.35, 0.30, 0.05
UR5_DH = [  # (d, a, alpha), public UR5 standard DH
    (0.089159, 0.0, np.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, np.pi / 2),
    (0.09465, 0.0, -np.pi / 2),
    (0.0823, 0.0, 0.0),
]
RNG = np.random.default_rng(20261212)


# ---------------------------------------------------------------- closed-form oracles
def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def planar_fk(q):
    x = L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1])
    y = L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1])
    return np.array([x, y, 0.0]), rot_z(q[0] + q[1])


def scara_fk(q):
    x = SCARA_A1 * np.cos(q[0]) + SCARA_A2 * np.cos(q[0] + q[1])
    y = SCARA_A1 * np.sin(q[0]) + SCARA_A2 * np.sin(q[0] + q[1])
    z = SCARA_H + q[2] - SCARA_FLANGE
    return np.array([x, y, z]), rot_z(q[0] + q[1] + q[3])


def dh_matrix(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def ur5_dh_fk(q):
    t = np.eye(4)
    for qi, (d, a, alpha) in zip(q, UR5_DH, strict=True):
        t = t @ dh_matrix(qi, d, a, alpha)
    return t[:3, 3], t[:3, :3]


def fd_jacobian(fk, q, h=1e-6):
    """Central finite differences: linear rows dp/dq, angular rows vee(dR Rᵀ)/dq."""
    q = np.asarray(q, float)
    jac = np.zeros((6, q.size))
    _, r0 = fk(q)
    for i in range(q.size):
        dq = np.zeros(q.size)
        dq[i] = h
        pp, rp = fk(q + dq)
        pm, rm = fk(q - dq)
        jac[:3, i] = (pp - pm) / (2 * h)
        w = ((rp - rm) / (2 * h)) @ r0.T
        jac[3:, i] = [w[2, 1], w[0, 2], w[1, 0]]
    return jac


def random_q(robot, n):
    lo, hi = robot.seed_box()
    return RNG.uniform(lo, hi, size=(n, robot.dof))


CLOSED_FORMS = {"planar_2dof": planar_fk, "scara": scara_fk, "ur5": ur5_dh_fk}


# ---------------------------------------------------------------- built-in robots
def test_builtin_robots_are_the_three_lecture_robots_with_velocity_acceleration_jerk_limits():
    robots = builtin_robots()
    assert {"planar_2dof", "scara", "ur5"} <= set(robots)
    assert [r.dof for r in (robots["planar_2dof"], robots["scara"], robots["ur5"])] == [2, 4, 6]
    for robot in robots.values():
        assert robot.description
        for j in robot.joints:
            assert 0 < j.max_velocity < np.inf
            assert 0 < j.max_acceleration < np.inf
            assert 0 < j.max_jerk < np.inf
            assert j.lower < j.upper
    ur5 = robots["ur5"]
    assert ur5.tool_frame == "tool0"
    np.testing.assert_allclose(ur5.lower, -2 * np.pi)
    np.testing.assert_allclose(ur5.upper, 2 * np.pi)
    np.testing.assert_allclose(ur5.max_velocity, 3.15)
    assert robots["scara"].joints[2].kind == "prismatic"


def test_builtin_robots_are_loaded_once_per_process():
    a, b = builtin_robots(), builtin_robots()
    assert all(a[k] is b[k] for k in a)


def test_robots_dir_follows_the_environment_override(monkeypatch, tmp_path):
    monkeypatch.setenv("ISOCHRON_ROBOTS_DIR", str(tmp_path))
    assert km.robots_dir() == tmp_path
    monkeypatch.delenv("ISOCHRON_ROBOTS_DIR")
    assert (km.robots_dir() / "ur5.urdf").is_file()


# ---------------------------------------------------------------- forward kinematics
@pytest.mark.parametrize("name", ["planar_2dof", "scara", "ur5"])
def test_fk_equals_the_independent_closed_form(name):
    robot = builtin_robots()[name]
    oracle = CLOSED_FORMS[name]
    for q in random_q(robot, 25):
        p, r = robot.fk(q)
        p_ref, r_ref = oracle(q)
        np.testing.assert_allclose(p, p_ref, atol=1e-12)
        np.testing.assert_allclose(r, r_ref, atol=1e-12)


@pytest.mark.parametrize("name", ["planar_2dof", "scara", "ur5"])
def test_fk_many_equals_the_closed_form_on_every_sample(name):
    robot = builtin_robots()[name]
    qs = random_q(robot, 400)
    pos, rot = robot.fk_many(qs)
    assert pos.shape == (400, 3) and rot.shape == (400, 3, 3)
    for i in range(0, 400, 7):
        p_ref, r_ref = CLOSED_FORMS[name](qs[i])
        np.testing.assert_allclose(pos[i], p_ref, atol=1e-12)
        np.testing.assert_allclose(rot[i], r_ref, atol=1e-12)


def test_fk_of_an_intermediate_frame_is_the_elbow_of_the_planar_arm():
    robot = builtin_robots()["planar_2dof"]
    q = np.array([0.4, -1.1])
    p, _ = robot.fk(q, frame="link2")
    np.testing.assert_allclose(p, [L1 * np.cos(0.4), L1 * np.sin(0.4), 0.0], atol=1e-12)


def test_unknown_frame_and_bad_joint_vectors_are_clear_errors():
    robot = builtin_robots()["ur5"]
    with pytest.raises(FrameError, match="no frame 'flange'"):
        robot.fk(np.zeros(6), frame="flange")
    with pytest.raises(ValueError, match="shape"):
        robot.fk(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        robot.jacobian(np.full(6, np.nan))
    with pytest.raises(ValueError, match="shape"):
        robot.fk_many(np.zeros((3, 5)))


# ---------------------------------------------------------------- Jacobians
@pytest.mark.parametrize("name", ["planar_2dof", "scara", "ur5"])
def test_jacobian_equals_finite_differences_of_the_closed_form(name):
    robot = builtin_robots()[name]
    for q in random_q(robot, 10):
        np.testing.assert_allclose(robot.jacobian(q), fd_jacobian(CLOSED_FORMS[name], q),
                                   atol=1e-7)


def test_planar_jacobian_is_the_textbook_matrix():
    robot = builtin_robots()["planar_2dof"]
    q1, q2 = 0.3, 0.9
    ref = np.array([
        [-L1 * np.sin(q1) - L2 * np.sin(q1 + q2), -L2 * np.sin(q1 + q2)],
        [L1 * np.cos(q1) + L2 * np.cos(q1 + q2), L2 * np.cos(q1 + q2)],
    ])
    np.testing.assert_allclose(robot.task_jacobian(np.array([q1, q2])), ref, atol=1e-12)


def test_fk_jacobian_and_jacobians_agree_with_the_closed_form():
    robot = builtin_robots()["ur5"]
    qs = random_q(robot, 5)
    jacs = robot.jacobians(qs)
    for q, jac in zip(qs, jacs, strict=True):
        p, r, j1 = robot.fk_jacobian(q)
        p_ref, r_ref = ur5_dh_fk(q)
        np.testing.assert_allclose(p, p_ref, atol=1e-12)
        np.testing.assert_allclose(r, r_ref, atol=1e-12)
        np.testing.assert_allclose(j1, fd_jacobian(ur5_dh_fk, q), atol=1e-7)
        np.testing.assert_allclose(jac, j1, atol=1e-12)


# ---------------------------------------------------------------- singularity measures
def test_planar_manipulability_is_l1_l2_abs_sin_q2_and_vanishes_stretched():
    robot = builtin_robots()["planar_2dof"]
    for q in random_q(robot, 20):
        assert robot.manipulability(q) == pytest.approx(L1 * L2 * abs(np.sin(q[1])), abs=1e-12)
    assert robot.min_singular_value(np.array([0.7, 0.0])) == pytest.approx(0.0, abs=1e-12)
    assert robot.min_singular_value(np.array([0.7, 1.2])) > 0.1


def test_ur5_wrist_singularity_at_q5_zero_is_detected():
    robot = builtin_robots()["ur5"]
    q = np.array([0.3, -1.2, 1.4, -0.5, 0.0, 0.8])
    assert robot.min_singular_value(q) < 1e-10
    q[4] = 0.9
    assert robot.min_singular_value(q) > 1e-2
    # an independent measure: det of the finite-difference Jacobian
    assert abs(np.linalg.det(fd_jacobian(ur5_dh_fk, q))) == pytest.approx(
        robot.manipulability(q), rel=1e-5)


def test_task_masks_follow_what_each_robot_can_control():
    robots = builtin_robots()
    assert robots["planar_2dof"].task_axes == ("x", "y")
    assert robots["scara"].task_axes == ("x", "y", "z", "rz")
    assert robots["ur5"].task_axes == ("x", "y", "z", "rx", "ry", "rz")
    # a URDF sent in a request gets its mask from the Jacobian rank
    assert load_urdf((DATA / "planar_missing_meshes.urdf").read_text()).task_axes == ("x", "y")
    assert load_urdf((DATA / "arm7_redundant.urdf").read_text()).task_axes == km.TASK_AXES
    scara_text = (km.robots_dir() / "scara.urdf").read_text()
    assert load_urdf(scara_text).task_axes == ("x", "y", "z", "rz")


# ---------------------------------------------------------------- URDF loading
def test_urdf_naming_missing_mesh_files_still_loads_its_kinematics():
    text = (DATA / "planar_missing_meshes.urdf").read_text()
    robot = load_urdf(text)
    assert robot.dof == 2 and robot.tool_frame == "tool0"
    for q in random_q(robot, 10):
        p, r = robot.fk(q)
        p_ref, r_ref = planar_fk(q)
        np.testing.assert_allclose(p, p_ref, atol=1e-12)
        np.testing.assert_allclose(r, r_ref, atol=1e-12)
    # Pinocchio itself builds the kinematic model without opening geometry...
    assert pin.buildModelFromXML(text).nq == 2
    # ...and what it is given has no file name or URI left at all
    _, kinematic_xml, _ = km.sanitize_urdf(text)
    for needle in ("filename", "<mesh", "package://", "file://", "nonexistent", "gazebo",
                   "texture", "http"):
        assert needle not in kinematic_xml


def test_continuous_joint_takes_the_plain_angle_with_pinocchio_cos_sin_kept_inside():
    text = (km.robots_dir() / "planar_2dof.urdf").read_text()
    text = text.replace('type="revolute"', 'type="continuous"', 1)
    robot = load_urdf(text)
    assert robot.dof == 2
    assert (robot.pin_model.nq, robot.pin_model.nv) == (3, 2)  # Pinocchio's (cos, sin) joint
    assert robot.joints[0].kind == "continuous"
    assert robot.lower[0] == -np.inf and robot.upper[0] == np.inf
    q = np.array([7.0, 0.4])  # beyond 2 pi: still the closed form
    np.testing.assert_allclose(robot.fk(q)[0], planar_fk(q)[0], atol=1e-12)


def test_velocity_limits_come_from_the_urdf_and_default_tool_frame_is_the_deepest_link():
    text = (DATA / "arm7_redundant.urdf").read_text().replace('"tool0"', '"flange"')
    robot = load_urdf(text)
    assert robot.tool_frame == "flange"
    np.testing.assert_allclose(robot.max_velocity, [1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14])
    assert np.all(np.isinf(robot.max_acceleration))


_GOOD_JOINT = """<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint>"""


def _robot(body):
    return f'<robot name="r"><link name="a"/><link name="b"/><link name="c"/>{body}</robot>'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("this is not xml <", "not well-formed XML"),
        ("", "empty"),
        ('<?xml version="1.0"?><sdf version="1.6"/>', "expected <robot>"),
        ('<robot name="r"><link name="a"/></robot>', "no movable joint"),
        (_robot('<joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint>'),
         "no movable joint"),
        (_robot(_GOOD_JOINT.replace("revolute", "floating")), "type 'floating'"),
        (_robot(_GOOD_JOINT.replace("revolute", "planar")), "type 'planar'"),
        (_robot(_GOOD_JOINT.replace("revolute", "spherical")), "type 'spherical'"),
        (_robot(_GOOD_JOINT.replace('<limit lower="-1" upper="1" velocity="1"/>', "")),
         "no <limit"),
        (_robot(_GOOD_JOINT.replace('lower="-1" ', "")), "needs both lower and upper"),
        (_robot(_GOOD_JOINT.replace('upper="1"', 'upper="-2"')), "lower limit"),
        (_robot(_GOOD_JOINT.replace('upper="1"', 'upper="nan"')), "not finite"),
        (_robot(_GOOD_JOINT.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>')), "zero axis"),
        (_robot(_GOOD_JOINT.replace('<axis xyz="0 0 1"/>', '<origin xyz="0 nan 0"/>')),
         "NaN or inf"),
        (_robot(_GOOD_JOINT.replace('link="b"', 'link="zz"')), "not defined"),
        (_robot(_GOOD_JOINT + _GOOD_JOINT.replace('"j1"', '"j2"')), "child of two joints"),
        (_robot(_GOOD_JOINT.replace("</joint>", '<mimic joint="j0"/></joint>')),
         "mimics joint 'j0', which is not defined"),
        ('<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot name="r">&x;</robot>',
         "DOCTYPE"),
    ],
)
def test_malformed_urdf_raises_urdf_error_saying_why(text, message):
    with pytest.raises(UrdfError, match=message):
        load_urdf(text)


def test_two_root_links_is_malformed():
    with pytest.raises(UrdfError, match="root link"):
        load_urdf(_robot(_GOOD_JOINT))  # link c is not connected


def test_fixed_world_root_joint_and_branching_tree_load():
    text = (km.robots_dir() / "planar_2dof.urdf").read_text().replace(
        '<link name="base_link"/>',
        '<link name="world"/><link name="base_link"/><link name="camera"/>'
        '<joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/>'
        '<origin xyz="0 0 0.5"/></joint>'
        '<joint name="cam_joint" type="fixed"><parent link="base_link"/><child link="camera"/>'
        '<origin xyz="0.1 0 0"/></joint>')
    robot = load_urdf(text)
    assert robot.dof == 2 and robot.tool_frame == "tool0"
    q = np.array([0.3, 0.5])
    np.testing.assert_allclose(robot.fk(q)[0], planar_fk(q)[0] + [0, 0, 0.5], atol=1e-12)
    np.testing.assert_allclose(robot.fk(q, "camera")[0], [0.1, 0, 0.5], atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_corrupted_urdf_either_loads_or_raises_urdf_error(data):
    text = (km.robots_dir() / "scara.urdf").read_text()
    n_cuts = data.draw(st.integers(1, 4))
    for _ in range(n_cuts):
        i = data.draw(st.integers(0, len(text) - 1))
        j = data.draw(st.integers(i, min(len(text), i + 40)))
        text = text[:i] + data.draw(st.sampled_from(["", "<", '"', "x", "nan", "-1"])) + text[j:]
    try:
        robot = load_urdf(text)
    except UrdfError:
        return
    q = np.zeros(robot.dof)
    p, r = robot.fk(np.clip(q, robot.lower, robot.upper))
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(r))


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
def test_loading_a_urdf_never_touches_the_files_it_names(tmp_path):
    """strace as the oracle: no system call names any mesh or texture path of the URDF."""
    script = tmp_path / "load.py"
    script.write_text(
        "import sys, pinocchio as pin\n"
        "from solvers.kinematics.model import load_urdf\n"
        "text = open(sys.argv[1]).read()\n"
        "load_urdf(text)\n"
        "pin.buildModelFromXML(text)\n"
    )
    log = tmp_path / "strace.log"
    urdf = DATA / "planar_missing_meshes.urdf"
    run = subprocess.run(["strace", "-f", "-e", "trace=file", "-o", str(log), sys.executable,
                          str(script), str(urdf)], capture_output=True, text=True, timeout=120)
    if run.returncode != 0 and "ptrace" in run.stderr:
        pytest.skip(f"strace cannot trace here: {run.stderr.strip()[:200]}")
    assert run.returncode == 0, run.stderr
    calls = log.read_text()
    assert str(urdf) in calls  # the trace works: it saw the test open the URDF itself
    for name in ("/nonexistent/isochron", "no_such_package", "meshes/relative", "link2.dae",
                 "texture.png"):
        assert name not in calls
