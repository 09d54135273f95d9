"""Batched forward kinematics and Jacobians against Pinocchio called directly.

Oracle: for every sample, ``pin.forwardKinematics`` + ``pin.updateFramePlacement`` and
``pin.computeFrameJacobian(..., LOCAL_WORLD_ALIGNED)`` on a model that Pinocchio builds itself
from the same URDF text (``pin.buildModelFromXML``, so continuous joints are Pinocchio's
(cos θ, sin θ) joints and mimic joints its own), with the configuration vector written here.
Robots: the built-in ones and random chains and trees (revolute on aligned, negative and
oblique axes, prismatic, continuous, fixed joints, non-trivial origins, mimic joints).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from solvers.kinematics.batched import BatchedKinematics
from solvers.kinematics.model import builtin_robots, load_urdf

ROBOTS = Path(__file__).resolve().parents[2] / "robots"
TOL = 1e-12


def pin_config(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration for one value per velocity coordinate (written here)."""
    out = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        if jm.nq == 0:  # mimic: no coordinate of its own
            continue
        v = q[jm.idx_v]
        out.extend([np.cos(v), np.sin(v)] if jm.nq == 2 else [v])
    return np.array(out)


def pin_reference(model: pin.Model, qs: np.ndarray, fid: int):
    data = model.createData()
    pos, rot, jac = [], [], []
    for q in qs:
        qp = pin_config(model, q)
        pin.forwardKinematics(model, data, qp)
        pl = pin.updateFramePlacement(model, data, fid)
        pos.append(np.array(pl.translation))
        rot.append(np.array(pl.rotation))
        j = pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
        jac.append(np.array(j).reshape(6, model.nv))  # nv = 1 comes back as a vector
    return np.array(pos), np.array(rot), np.array(jac)


def assert_matches(batched_out, ref):
    for got, want in zip(batched_out, ref, strict=True):
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


# ---------------------------------------------------------------- built-in robots
@pytest.mark.parametrize("name", ["planar_2dof", "scara", "ur5"])
def test_builtin_robot_every_frame_matches_pinocchio(name):
    robot = builtin_robots()[name]
    oracle = pin.buildModelFromXML((ROBOTS / f"{name}.urdf").read_text())
    assert oracle.nq == oracle.nv == robot.dof  # no continuous joint among them
    rng = np.random.default_rng(7)
    lo, hi = robot.seed_box()
    qs = rng.uniform(lo, hi, (40, robot.dof))
    for frame in robot.frames:
        ref = pin_reference(oracle, qs, oracle.getFrameId(frame))
        assert_matches(robot.fk_jacobians(qs, frame), ref)
        assert_matches(robot.fk_many(qs, frame), ref[:2])
        np.testing.assert_allclose(robot.jacobians(qs, frame), ref[2], rtol=0, atol=TOL)


def test_fk_jacobians_agrees_with_the_single_sample_methods():
    robot = builtin_robots()["ur5"]
    qs = np.random.default_rng(3).uniform(-3, 3, (5, 6))
    pos, rot, jac = robot.fk_jacobians(qs)
    for k, q in enumerate(qs):
        p1, r1 = robot.fk(q)
        np.testing.assert_allclose(pos[k], p1, atol=TOL)
        np.testing.assert_allclose(rot[k], r1, atol=TOL)
        np.testing.assert_allclose(jac[k], robot.jacobian(q), atol=TOL)


def test_batched_rejects_bad_shapes_and_nan():
    robot = builtin_robots()["ur5"]
    with pytest.raises(ValueError, match="shape"):
        robot.fk_jacobians(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="shape"):
        robot.jacobians(np.zeros(6))
    bad = np.zeros((2, 6))
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        robot.fk_many(bad)


def test_zero_samples_give_empty_arrays():
    robot = builtin_robots()["scara"]
    pos, rot, jac = robot.fk_jacobians(np.zeros((0, 4)))
    assert pos.shape == (0, 3) and rot.shape == (0, 3, 3) and jac.shape == (0, 6, 4)


# ---------------------------------------------------------------- random chains
def _vec(rng, scale):
    return " ".join(f"{v:.17g}" for v in rng.uniform(-scale, scale, 3))


def _axis(rng) -> str:
    kind = rng.integers(4)
    if kind == 0:  # aligned, positive
        a = np.eye(3)[rng.integers(3)]
    elif kind == 1:  # aligned, negative
        a = -np.eye(3)[rng.integers(3)]
    else:  # oblique, not normalised (the parser normalises)
        a = rng.normal(size=3)
    return " ".join(f"{v:.17g}" for v in a)


def random_urdf(rng, n_joints: int, tree: bool, mimic: bool) -> str:
    """A random kinematic tree: revolute / prismatic / continuous / fixed joints."""
    links = ["base"]
    parts = ['<robot name="random">', '<link name="base"/>']
    movable = []
    for k in range(n_joints):
        parent = links[rng.integers(len(links))] if tree else links[-1]
        child = f"l{k}"
        links.append(child)
        kind = ["revolute", "prismatic", "continuous", "fixed"][rng.integers(4)]
        rpy = _vec(rng, np.pi) if rng.random() < 0.7 else "0 0 0"
        body = [f'<parent link="{parent}"/>', f'<child link="{child}"/>',
                f'<origin xyz="{_vec(rng, 0.5)}" rpy="{rpy}"/>']
        if kind != "fixed":
            body.append(f'<axis xyz="{_axis(rng)}"/>')
            if kind != "continuous":
                body.append('<limit lower="-3" upper="3" velocity="2" effort="1"/>')
            if mimic and movable and rng.random() < 0.3:
                leader, leader_kind = movable[rng.integers(len(movable))]
                if leader_kind == kind and kind != "continuous":
                    body.append(f'<mimic joint="{leader}" multiplier="{rng.uniform(-2, 2):.6f}" '
                                f'offset="{rng.uniform(-0.5, 0.5):.6f}"/>')
            movable.append((f"j{k}", kind))
        parts.append(f'<link name="{child}"/>')
        parts.append(f'<joint name="j{k}" type="{kind}">' + "".join(body) + "</joint>")
    parts.append("</robot>")
    return "\n".join(parts)


@pytest.mark.parametrize("seed", range(24))
def test_random_chain_every_frame_matches_pinocchio(seed):
    rng = np.random.default_rng(1000 + seed)
    text = random_urdf(rng, n_joints=int(rng.integers(1, 10)), tree=seed % 2 == 1,
                       mimic=seed % 3 == 2)
    model = pin.buildModelFromXML(text, mimic=seed % 3 == 2)
    batched = BatchedKinematics(model)
    qs = rng.uniform(-4, 4, (25, model.nv))
    for fid in range(len(model.frames)):
        ref = pin_reference(model, qs, fid)
        assert_matches(batched.fk_jacobian(qs, fid), ref)
        assert_matches(batched.fk(qs, fid), ref[:2])


def test_random_chains_cover_every_joint_type():
    """The random generator above does produce each Pinocchio joint type tested."""
    seen = set()
    for seed in range(24):
        rng = np.random.default_rng(1000 + seed)
        text = random_urdf(rng, n_joints=int(rng.integers(1, 10)), tree=seed % 2 == 1,
                           mimic=seed % 3 == 2)
        model = pin.buildModelFromXML(text, mimic=seed % 3 == 2)
        seen |= {model.joints[i].shortname() for i in range(1, model.njoints)}
    for kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned",
                 "JointModelRevoluteUnboundedUnaligned", "JointModelMimic"):
        assert kind in seen
    assert seen & {"JointModelRX", "JointModelRY", "JointModelRZ"}
    assert seen & {"JointModelPX", "JointModelPY", "JointModelPZ"}
    assert seen & {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"}


def test_continuous_joint_takes_the_plain_angle():
    """θ and θ + 2π give the same pose; the input is θ, not (cos θ, sin θ)."""
    text = """<robot name="c"><link name="a"/><link name="b"/><link name="t"/>
      <joint name="j" type="continuous"><parent link="a"/><child link="b"/>
        <axis xyz="0 0 1"/></joint>
      <joint name="f" type="fixed"><parent link="b"/><child link="t"/>
        <origin xyz="0.5 0 0"/></joint></robot>"""
    model = pin.buildModelFromXML(text)
    assert (model.nq, model.nv) == (2, 1)
    batched = BatchedKinematics(model)
    th = np.array([[0.3], [0.3 + 2 * np.pi], [-2.0]])
    pos, _, jac = batched.fk_jacobian(th, model.getFrameId("t"))
    np.testing.assert_allclose(pos[:, 0], 0.5 * np.cos(th[:, 0]), atol=TOL)  # closed form
    np.testing.assert_allclose(pos[:, 1], 0.5 * np.sin(th[:, 0]), atol=TOL)
    np.testing.assert_allclose(jac[:, 0, 0], -0.5 * np.sin(th[:, 0]), atol=TOL)
    np.testing.assert_allclose(jac[:, 5, 0], 1.0, atol=TOL)


def test_robot_model_of_a_random_urdf_matches_pinocchio():
    """RobotModel (through load_urdf's sanitiser) against Pinocchio on the raw text."""
    rng = np.random.default_rng(77)
    text = random_urdf(rng, n_joints=8, tree=False, mimic=False)
    robot = load_urdf(text)
    oracle = pin.buildModelFromXML(text)
    assert robot.joint_names == tuple(oracle.names)[1:]
    qs = rng.uniform(-2.5, 2.5, (30, robot.dof))
    for frame in robot.frames:
        ref = pin_reference(oracle, qs, oracle.getFrameId(frame))
        assert_matches(robot.fk_jacobians(qs, frame), ref)


@pytest.mark.parametrize("count", [1, 2, 8, 9])
def test_small_batches_match_pinocchio_as_large_ones_do(count):
    """Up to ``robot.SMALL_BATCH`` samples the model calls Pinocchio per sample, above it the
    batched kernels: both against Pinocchio on the raw URDF text, on built-in robots and a
    random chain with continuous and prismatic joints, and on a planning group."""
    from solvers.kinematics import robot as robot_module

    assert robot_module.SMALL_BATCH == 8  # the parametrisation straddles it
    rng = np.random.default_rng(count)
    text = random_urdf(rng, n_joints=7, tree=False, mimic=False)
    cases = [(builtin_robots()[n], pin.buildModelFromXML((ROBOTS / f"{n}.urdf").read_text()))
             for n in ("scara", "ur5")] + [(load_urdf(text), pin.buildModelFromXML(text))]
    for robot, oracle in cases:
        qs = rng.uniform(-2.5, 2.5, (count, robot.dof))
        frame = robot.frames[-1]
        ref = pin_reference(oracle, qs, oracle.getFrameId(frame))
        assert_matches(robot.fk_jacobians(qs, frame), ref)
        assert_matches(robot.fk_many(qs, frame), ref[:2])
    ur5 = builtin_robots()["ur5"]
    oracle = pin.buildModelFromXML((ROBOTS / "ur5.urdf").read_text())
    group = ur5.planning_group(ur5.joint_names[:3])
    held = {h.name: h.position for h in group.held_joints()}
    qs = rng.uniform(-2.0, 2.0, (count, 3))
    full = np.array([[*q, *(held[n] for n in ur5.joint_names[3:])] for q in qs])
    ref = pin_reference(oracle, full, oracle.getFrameId(ur5.frames[-1]))
    pos, rot, jac = group.fk_jacobians(qs, ur5.frames[-1])
    assert_matches((pos, rot, jac), (ref[0], ref[1], ref[2][:, :, :3]))
