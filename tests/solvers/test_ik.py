"""Inverse kinematics against independent oracles.

Oracles: closed-form forward kinematics written here (planar arm, SCARA, UR5 standard DH
product), the planar arm's analytic two-solution IK (law of cosines), the UR5's analytic
eight-solution IK (Hawkins' closed form, each solution checked by the DH product), analytic
workspace distances (|p| − (l1 + l2), (l1 − l2) − |p|, the SCARA quill stroke).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solvers.kinematics.ik import (
    PathTrackingError,
    UnreachablePoseError,
    ik,
    ik_branches,
    ik_path,
    interpolate_pose,
    quaternion_to_rotation,
)
from solvers.kinematics.model import builtin_robots, load_urdf
from solvers.problem import Cancelled, Deadline, SolverError

DATA = Path(__file__).resolve().parents[1] / "data"
L1, L2 = 1.0, 0.8
UR5_DH = [
    (0.089159, 0.0, np.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, np.pi / 2),
    (0.09465, 0.0, -np.pi / 2),
    (0.0823, 0.0, 0.0),
]
RNG = np.random.default_rng(77)


def robots():
    return builtin_robots()


def wrap(x):
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------- oracles
def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def planar_fk(q):
    return np.array([L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1]),
                     L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1]), 0.0])


def planar_analytic_ik(x, y):
    """Law of cosines: {elbow sign: (q1, q2)} for a reachable point."""
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    out = {}
    for sign in (1, -1):
        q2 = sign * np.arccos(np.clip(c2, -1, 1))
        q1 = np.arctan2(y, x) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
        out[sign] = np.array([wrap(q1), q2])
    return out


def scara_fk(q):
    x = 0.35 * np.cos(q[0]) + 0.30 * np.cos(q[0] + q[1])
    y = 0.35 * np.sin(q[0]) + 0.30 * np.sin(q[0] + q[1])
    return np.array([x, y, 0.40 + q[2] - 0.05]), rot_z(q[0] + q[1] + q[3])


def dh(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])


def ur5_fk(q):
    t = np.eye(4)
    for qi, row in zip(q, UR5_DH, strict=True):
        t = t @ dh(qi, *row)
    return t


def ur5_analytic_ik(t):
    """All analytic UR5 solutions of the 4x4 pose t (Hawkins 2013, standard DH)."""
    d4, d6 = 0.10915, 0.0823
    a2, a3 = -0.425, -0.39225
    sols = []
    p05 = t @ np.array([0, 0, -d6, 1.0])
    r = np.hypot(p05[0], p05[1])
    if r < d4:
        return sols
    t60 = np.linalg.inv(t)
    for s1 in (1, -1):
        th1 = np.arctan2(p05[1], p05[0]) + s1 * np.arccos(d4 / r) + np.pi / 2
        c5 = (t[0, 3] * np.sin(th1) - t[1, 3] * np.cos(th1) - d4) / d6
        if abs(c5) > 1:
            continue
        for s5 in (1, -1):
            th5 = s5 * np.arccos(c5)
            x, y = t60[:3, 0], t60[:3, 1]
            th6 = np.arctan2((-x[1] * np.sin(th1) + y[1] * np.cos(th1)) / np.sin(th5),
                             (x[0] * np.sin(th1) - y[0] * np.cos(th1)) / np.sin(th5))
            t14 = (np.linalg.inv(dh(th1, *UR5_DH[0])) @ t
                   @ np.linalg.inv(dh(th5, *UR5_DH[4]) @ dh(th6, *UR5_DH[5])))
            px, py = t14[0, 3], t14[1, 3]
            c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1:
                continue
            for s3 in (1, -1):
                th3 = s3 * np.arccos(c3)
                th2 = np.arctan2(py, px) - np.arctan2(a3 * np.sin(th3), a2 + a3 * np.cos(th3))
                t34 = np.linalg.inv(dh(th2, *UR5_DH[1]) @ dh(th3, *UR5_DH[2])) @ t14
                th4 = np.arctan2(t34[1, 0], t34[0, 0])
                sols.append(np.array([th1, th2, th3, th4, th5, th6]))
    return sols


def fk_pose(robot, q):
    return robot.fk(q)


# ---------------------------------------------------------------- round trips
def test_planar_ik_round_trip_reaches_random_reachable_points():
    robot = robots()["planar_2dof"]
    for q in RNG.uniform(-3.0, 3.0, size=(30, 2)):
        target = planar_fk(q)
        sol = ik(robot, (target, np.eye(3)), seed=RNG.uniform(-3, 3, 2))
        assert sol.converged
        np.testing.assert_allclose(planar_fk(sol.q), target, atol=1e-9)


def test_scara_ik_round_trip_reaches_position_and_yaw():
    robot = robots()["scara"]
    lo, hi = robot.seed_box()
    for q in RNG.uniform(lo, hi, size=(30, 4)):
        p, rot = scara_fk(q)
        sol = ik(robot, (p, rot), seed=robot.home)
        p2, rot2 = scara_fk(sol.q)
        np.testing.assert_allclose(p2, p, atol=1e-9)
        np.testing.assert_allclose(rot2, rot, atol=1e-9)


def test_ur5_ik_round_trip_reaches_full_pose():
    robot = robots()["ur5"]
    for q in RNG.uniform(-np.pi, np.pi, size=(20, 6)):
        t = ur5_fk(q)
        sol = ik(robot, (t[:3, 3], t[:3, :3]), seed=robot.home)
        t2 = ur5_fk(sol.q)
        np.testing.assert_allclose(t2, t, atol=1e-9)


def test_redundant_7_joint_arm_ik_round_trip():
    robot = load_urdf((DATA / "arm7_redundant.urdf").read_text())
    assert robot.dof == 7 and len(robot.task_mask) == 6
    lo, hi = robot.lower, robot.upper
    for q in RNG.uniform(0.8 * lo, 0.8 * hi, size=(15, 7)):
        p, rot = robot.fk(q)
        sol = ik(robot, (p, rot), seed=robot.home)
        assert sol.converged
        assert robot.within_limits(sol.q)
        p2, rot2 = robot.fk(sol.q)
        np.testing.assert_allclose(p2, p, atol=1e-9)
        np.testing.assert_allclose(rot2, rot, atol=1e-9)


def test_redundant_arm_follows_a_line_continuously():
    robot = load_urdf((DATA / "arm7_redundant.urdf").read_text())
    q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])
    p0, r0 = robot.fk(q0)
    poses = [(p0 + s * np.array([0.0, 0.25, -0.1]), r0) for s in np.linspace(0, 1, 30)]
    res = ik_path(robot, poses, seed=q0)
    assert res.max_residual < 1e-9 and res.max_orientation_residual < 1e-9
    assert np.max(np.abs(np.diff(res.q, axis=0))) < 0.1
    pos, _ = robot.fk_many(res.q)
    np.testing.assert_allclose(pos, np.array([p for p, _ in poses]), atol=1e-9)


# ---------------------------------------------------------------- branches
def test_planar_two_elbow_branches_equal_the_law_of_cosines_solutions():
    robot = robots()["planar_2dof"]
    for _ in range(20):
        radius = RNG.uniform(0.3, 1.75)
        angle = RNG.uniform(-np.pi, np.pi)
        x, y = radius * np.cos(angle), radius * np.sin(angle)
        analytic = planar_analytic_ik(x, y)
        sols = ik_branches(robot, (np.array([x, y, 0.0]), np.eye(3)))
        assert sorted(s.label for s in sols) == ["elbow+", "elbow-"]
        for s in sols:
            ref = analytic[1 if s.label == "elbow+" else -1]
            np.testing.assert_allclose(wrap(s.q - ref), 0.0, atol=1e-8)


def test_ur5_branches_are_the_analytic_solutions_each_with_its_own_label():
    robot = robots()["ur5"]
    checked = 0
    while checked < 6:
        q = RNG.uniform(-np.pi, np.pi, 6)
        if min(abs(np.sin(q[2])), abs(np.sin(q[4]))) < 0.2:
            continue  # keep clear of the elbow / wrist singularities (slow DLS convergence)
        t = ur5_fk(q)
        analytic = ur5_analytic_ik(t)
        for a in analytic:  # the oracle checks itself
            np.testing.assert_allclose(ur5_fk(a), t, atol=1e-9)
        if min(robot.min_singular_value(a) for a in analytic) < 1e-2:
            continue
        labels = [robot.branch_label(a) for a in analytic]
        assert len(set(labels)) == len(analytic)  # the labels separate the branches
        found = ik_branches(robot, (t[:3, 3], t[:3, :3]))
        assert len(found) == len(analytic)
        for s in found:
            a = analytic[labels.index(s.label)]
            np.testing.assert_allclose(wrap(s.q - a), 0.0, atol=1e-7)
        checked += 1


def test_scara_has_two_elbow_branches_with_the_same_tool_pose():
    robot = robots()["scara"]
    q = np.array([0.4, 1.1, -0.07, 0.3])
    pose = scara_fk(q)
    sols = ik_branches(robot, pose)
    assert sorted(s.label for s in sols) == ["elbow+", "elbow-"]
    for s in sols:
        p, rot = scara_fk(s.q)
        np.testing.assert_allclose(p, pose[0], atol=1e-9)
        np.testing.assert_allclose(rot, pose[1], atol=1e-9)
    qa, qb = (s.q for s in sols)
    assert qa[1] == pytest.approx(-qb[1], abs=1e-8)  # mirror elbows


# ---------------------------------------------------------------- paths
def _planar_line(n=61):
    # x = 1.2, y in [-0.9, 0.9]: every point has two IK solutions (0.2 < |p| < 1.8)
    return [(np.array([1.2, y, 0.0]), np.eye(3)) for y in np.linspace(-0.9, 0.9, n)]


@pytest.mark.parametrize("branch", ["elbow+", "elbow-"])
def test_planar_line_stays_on_one_branch_and_equals_the_analytic_branch(branch):
    robot = robots()["planar_2dof"]
    poses = _planar_line()
    res = ik_path(robot, poses, branch=branch)
    assert res.branch == branch
    sign = 1 if branch == "elbow+" else -1
    for q, (p, _) in zip(res.q, poses, strict=True):
        assert robot.branch_label(q) == branch
        np.testing.assert_allclose(q, planar_analytic_ik(p[0], p[1])[sign], atol=1e-8)
    assert res.max_residual < 1e-9


def test_seeded_path_keeps_the_seed_branch_although_home_is_on_the_other():
    robot = robots()["planar_2dof"]
    assert robot.branch_label(robot.home) == "elbow+"
    poses = _planar_line()
    seed = planar_analytic_ik(1.2, -0.9)[-1]
    res = ik_path(robot, poses, seed=seed)
    assert res.branch == "elbow-"
    assert {robot.branch_label(q) for q in res.q} == {"elbow-"}


def _ur5_line(samples: int):
    """(robot, start joints, poses of a 0.32 m line from there, the start's branch label)."""
    robot = robots()["ur5"]
    q0 = np.array([0.3, -1.2, 1.4, -0.5, 0.9, 0.8])
    t0 = ur5_fk(q0)
    poses = [(t0[:3, 3] + s * np.array([0.05, 0.3, 0.1]), t0[:3, :3])
             for s in np.linspace(0, 1, samples)]
    return robot, q0, poses, robot.branch_label(q0)


def _assert_analytic_branch(robot, qs, poses, label):
    """Every knot on ``label`` and equal to the analytic solution of that branch."""
    for q, (p, rot) in zip(qs, poses, strict=True):
        assert robot.branch_label(q) == label
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = rot, p
        analytic = {robot.branch_label(a): a for a in ur5_analytic_ik(t)}
        # continuous: equal to the analytic solution of that branch up to 2π per joint
        np.testing.assert_allclose(wrap(q - analytic[label]), 0.0, atol=1e-7)


def test_ur5_line_keeps_its_branch_and_matches_the_analytic_solution_of_that_branch():
    robot, _, poses, label = _ur5_line(40)
    for target_label in {label, "shoulder+,elbow-,wrist-"}:
        res = ik_path(robot, poses, branch=target_label)
        assert res.branch == target_label
        _assert_analytic_branch(robot, res.q, poses, target_label)
        assert np.max(np.abs(np.diff(res.q, axis=0))) < 0.25


def test_path_sampled_twice_as_densely_gives_the_same_knots():
    robot = robots()["ur5"]
    q0 = np.array([-0.4, -1.0, 1.9, -1.1, -1.3, 0.2])
    t0 = ur5_fk(q0)
    end = t0[:3, :3] @ quaternion_to_rotation([0.0, np.sin(0.3), 0.0, np.cos(0.3)])
    a, b = (t0[:3, 3], t0[:3, :3]), (t0[:3, 3] + np.array([0.2, -0.1, 0.15]), end)
    coarse = [interpolate_pose(a, b, s) for s in np.linspace(0, 1, 11)]
    fine = [interpolate_pose(a, b, s) for s in np.linspace(0, 1, 21)]
    rc = ik_path(robot, coarse, seed=q0)
    rf = ik_path(robot, fine, seed=q0)
    assert rc.branch == rf.branch == robot.branch_label(q0)
    np.testing.assert_allclose(rc.q, rf.q[::2], atol=1e-8)


def test_path_through_the_wrist_singularity_is_refused_not_jumped():
    robot = robots()["ur5"]
    base = np.array([0.2, -1.3, 1.5, -0.7, 0.0, 0.4])
    qs = np.array([base + np.array([0, 0, 0, 0, s, 0]) for s in np.linspace(-0.3, 0.3, 13)])
    poses = [robot.fk(q) for q in qs]  # the tool moves through q5 = 0 (wrist singular)
    with pytest.raises(PathTrackingError) as err:
        ik_path(robot, poses, branch=robot.branch_label(qs[0]))
    assert err.value.reason == "SINGULAR_PATH"
    assert "singular" in err.value.message
    # lost on the step into the first pose past q5 = 0 (sample 6), where sin(q5) flips sign
    assert err.value.index == int(np.flatnonzero(qs[:, 4] > 0)[0]) == 7


def test_long_paths_follow_the_branch_as_sample_by_sample_following_does(monkeypatch):
    """Past 2 x FOLLOW_STRIDE samples every FOLLOW_STRIDE-th is followed and the rest solved
    together: on a 201-sample UR5 line the knots equal the analytic solution of the branch,
    the fast way was taken, and a path through the wrist singularity is still refused where
    sample-by-sample following refuses it."""
    from solvers.kinematics import ik_follow

    taken = []
    original = ik_follow._follow_coarse_then_all

    def spy(*args):
        out = original(*args)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(ik_follow, "_follow_coarse_then_all", spy)
    robot, _, poses, label = _ur5_line(201)
    res = ik_path(robot, poses, branch=label)
    assert taken == [True]
    _assert_analytic_branch(robot, res.q, poses, label)
    assert res.max_residual < 1e-9
    base = np.array([0.2, -1.3, 1.5, -0.7, 0.0, 0.4])
    qs = np.array([base + np.array([0, 0, 0, 0, s, 0]) for s in np.linspace(-0.3, 0.3, 61)])
    with pytest.raises(PathTrackingError) as err:
        ik_path(robot, [robot.fk(q) for q in qs], branch=robot.branch_label(qs[0]))
    assert err.value.reason == "SINGULAR_PATH"
    assert err.value.index == int(np.flatnonzero(qs[:, 4] > 0)[0])


def test_unreachable_waypoint_names_its_index_and_the_analytic_distance():
    robot = robots()["planar_2dof"]
    poses = _planar_line(9)
    poses[5] = (np.array([1.6, 1.2, 0.0]), np.eye(3))  # |p| = 2.0 > l1 + l2 = 1.8
    with pytest.raises(UnreachablePoseError) as err:
        ik_path(robot, poses)
    assert err.value.reason == "UNREACHABLE_POSE"
    assert err.value.index == 5
    assert err.value.distance == pytest.approx(2.0 - (L1 + L2), abs=1e-7)
    assert "waypoint 5" in err.value.message and "0.2 m" in err.value.message


def test_point_inside_the_inner_hole_is_unreachable_by_l1_minus_l2_minus_its_radius():
    robot = robots()["planar_2dof"]
    with pytest.raises(UnreachablePoseError) as err:
        ik(robot, (np.array([0.05, 0.05, 0.0]), np.eye(3)), index=3)
    assert err.value.index == 3
    assert err.value.distance == pytest.approx((L1 - L2) - np.hypot(0.05, 0.05), abs=1e-7)


def test_first_waypoint_unreachable_and_scara_above_its_quill_stroke():
    robot = robots()["scara"]
    # z range of the flange: 0.40 - 0.05 + [-0.20, 0] = [0.15, 0.35] m; ask for 0.45 m
    with pytest.raises(UnreachablePoseError) as err:
        ik_path(robot, [(np.array([0.4, 0.2, 0.45]), np.eye(3))])
    assert err.value.index == 0
    assert err.value.distance == pytest.approx(0.10, abs=1e-7)


def test_unknown_branch_is_a_clear_error():
    robot = robots()["planar_2dof"]
    with pytest.raises(SolverError) as err:
        ik_path(robot, _planar_line(5), branch="elbow?")
    assert err.value.reason == "IK_BRANCH_NOT_FOUND" and "elbow+" in err.value.message


def test_expired_deadline_stops_the_search():
    robot = robots()["ur5"]
    t = ur5_fk(np.array([0.1, -1.0, 1.0, 0.2, 0.5, 0.3]))
    with pytest.raises(Cancelled):
        ik_branches(robot, (t[:3, 3], t[:3, :3]), deadline=Deadline.after(0.0))
    with pytest.raises(Cancelled):
        ik_path(robot, [(t[:3, 3], t[:3, :3])] * 3, deadline=Deadline.after(0.0))


@pytest.mark.parametrize("pose", [
    (np.array([np.nan, 0, 0]), np.eye(3)),
    (np.zeros(3), 2 * np.eye(3)),
    (np.zeros(3), np.diag([1.0, 1.0, -1.0])),
    (np.zeros(2), np.eye(3)),
])
def test_invalid_poses_are_rejected_with_value_error(pose):
    with pytest.raises(ValueError):
        ik(robots()["ur5"], pose)


def test_ur5_point_beyond_reach_reports_its_position_distance_from_the_workspace():
    from scipy.optimize import minimize

    robot = robots()["ur5"]
    target = np.array([1.2, 0.3, 0.4])
    rot = ur5_fk(np.array([0.1, -1.0, 1.0, 0.2, 0.5, 0.3]))[:3, :3]
    # oracle: the smallest |target - p(q)| by scipy from many starts, on the DH closed form
    best = min(
        minimize(lambda q: float(np.sum((ur5_fk(q)[:3, 3] - target) ** 2)), x0,
                 method="BFGS", options={"gtol": 1e-12}).fun
        for x0 in np.random.default_rng(5).uniform(-np.pi, np.pi, (12, 6))
    )
    with pytest.raises(UnreachablePoseError) as err:
        ik_path(robot, [(target, rot)])
    assert err.value.index == 0
    assert err.value.distance == pytest.approx(np.sqrt(best), abs=1e-6)
    assert f"{err.value.distance:.6g} m from the workspace" in err.value.message


def test_path_singular_on_the_seed_branch_uses_another_branch_unless_strict():
    robot = robots()["ur5"]
    base = np.array([0.2, -1.3, 1.5, -0.7, 0.0, 0.4])
    qs = np.array([base + np.array([0, 0, 0, 0, s, 0]) for s in np.linspace(-0.3, 0.3, 13)])
    poses = [robot.fk(q) for q in qs]
    with pytest.raises(SolverError) as err:
        ik_path(robot, poses, seed=qs[0], strict_seed_branch=True)
    assert err.value.reason == "SINGULAR_PATH"
    res = ik_path(robot, poses, seed=qs[0])
    assert res.seed_branch == robot.branch_label(qs[0]) != res.branch
    assert res.attempts and res.attempts[0][0] == res.seed_branch
    # the branch used is continuous and every knot is on it, at the requested poses
    assert {robot.branch_label(q) for q in res.q} == {res.branch}
    assert np.max(np.abs(np.diff(res.q, axis=0))) < 0.25
    assert res.max_residual < 1e-9 and res.max_orientation_residual < 1e-9


def test_multi_start_seeds_are_the_halton_sequence_after_zero():
    """scipy.stats.qmc.Halton (unscrambled) against the radical inverse written here."""
    from solvers.kinematics.ik import halton

    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71]

    def radical_inverse(i, base):
        f, r = 1.0, 0.0
        while i > 0:
            f /= base
            r += f * (i % base)
            i //= base
        return r

    for d in (1, 2, 6, 7, 20):
        got = halton(50, d)
        want = np.array([[radical_inverse(i, primes[k]) for k in range(d)]
                         for i in range(1, 51)])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
