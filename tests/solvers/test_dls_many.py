"""The vectorised damped least squares (dls.refine_many) and the batched SO(3) logarithm.

Oracles: Pinocchio's log3 / Jlog3 on every sample; Pinocchio's own forward kinematics of the
returned configurations (the residual is recomputed there, not taken from the solver); the
one-pose solver (dls.refine) run row by row, which the batched one must reproduce.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import robot_shapes as rs

from solvers.kinematics import dls
from solvers.kinematics.builtin import builtin_robots
from solvers.kinematics.loader import load_urdf
from solvers.kinematics.so3 import jlog3_many, log3_many


def test_log3_and_jlog3_match_pinocchio_from_zero_to_pi():
    rng = np.random.default_rng(5)
    axes = rng.normal(size=(1200, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    theta = np.concatenate([rng.uniform(0, np.pi, 900), [0.0, 1e-12, 1e-6, 1e-5, 2e-5, 1e-3],
                            np.pi - np.logspace(-9, -1, 294)])
    omega = axes * theta[:, None]
    rot = np.array([pin.exp3(w) for w in omega])
    ref = np.array([pin.log3(r) for r in rot])
    np.testing.assert_allclose(log3_many(rot), ref, rtol=0, atol=1e-9)
    jref = np.array([pin.Jlog3(r) for r in rot])
    np.testing.assert_allclose(jlog3_many(ref), jref, rtol=0, atol=1e-9)


def _pin_residuals(robot, qs, p_t, r_t, frame=None):
    model, data = robot.pin_model, robot.pin_model.createData()
    fid = robot.frame_id(frame)
    pos, ang = [], []
    for q, p, r in zip(qs, p_t, r_t, strict=True):
        pin.framesForwardKinematics(model, data, robot.pinocchio_configuration(q))
        pl = data.oMf[fid]
        pos.append(np.linalg.norm(p - pl.translation))
        ang.append(np.linalg.norm(pin.log3(r @ pl.rotation.T)))
    return np.array(pos), np.array(ang)


@pytest.mark.parametrize("which", ["ur5", "arm7_group", "continuous_wrist"])
def test_refine_many_reaches_the_poses_and_equals_the_one_pose_solver(which):
    rng = np.random.default_rng(11)
    if which == "ur5":
        robot = builtin_robots()["ur5"]
        base = robot.home
    elif which == "arm7_group":
        robot = load_urdf(rs.urdf(rs.ARM7_GRIPPER)).planning_group(rs.ARM7_JOINTS)
        base = rs.ARM7_READY
    else:
        robot = load_urdf(rs.urdf(rs.CONTINUOUS_WRIST))
        base = rs.CONTINUOUS_WRIST_START
    m = 60
    q_true = base + rng.uniform(-0.4, 0.4, (m, robot.dof))
    q_true = np.clip(q_true, robot.lower, robot.upper)
    p_t, r_t = robot.fk_many(q_true)
    seeds = q_true + rng.uniform(-0.08, 0.08, q_true.shape)
    q, pos, ang, ok = dls.refine_many(robot, seeds, p_t, r_t)
    assert ok.all()
    pos_pin, ang_pin = _pin_residuals(robot, q, p_t, r_t)
    assert pos_pin.max() < 1e-9 and ang_pin.max() < 1e-9
    for i in range(0, m, 7):
        one = dls.refine(robot, seeds[i], (p_t[i], r_t[i]))
        assert one.converged
        np.testing.assert_allclose(q[i], one.q, atol=1e-8)


def test_refine_many_reports_an_unreachable_pose_without_stopping_the_others():
    robot = builtin_robots()["planar_2dof"]
    q_true = np.array([[0.3, 0.8], [0.1, 1.2], [0.5, 0.4]])
    p_t, r_t = robot.fk_many(q_true)
    p_t[1] = [3.0, 0.0, 0.0]  # beyond the reach l1 + l2 = 1.8 m
    q, pos, ang, ok = dls.refine_many(robot, q_true + 0.05, p_t, r_t)
    assert ok.tolist() == [True, False, True]
    assert pos[1] == pytest.approx(3.0 - 1.8, abs=1e-6)  # the workspace distance
    assert _pin_residuals(robot, q[[0, 2]], p_t[[0, 2]], r_t[[0, 2]])[0].max() < 1e-9
