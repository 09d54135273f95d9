"""The Jacobian methods (lecture eq. 1-2): resolved-rate tracking and the cubic with
task-space pass-through velocities (§4.2, last alternative).

Oracles: the planar arm's closed-form Jacobian solved with numpy.linalg.solve, the
smoothstep time law s = 3 tau^2 - 2 tau^3 that two timed points imply (cubic Hermite with
zero end slopes), Pinocchio loaded directly from the URDF, scipy's Slerp, and the closed-form
bound of the damped least-squares gain sigma / (sigma^2 + lambda^2) <= 1 / (2 lambda).
"""

from __future__ import annotations

from pathlib import Path as FilePath

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation, Slerp

from solvers.cartesian.jacobian import dls_inverse
from solvers.cartesian.reference import prepare
from solvers.cartesian.request import CartesianPoint, CartesianRequest
from solvers.kinematics.model import get_robot
from solvers.methods import METHODS
from solvers.plan import plan
from solvers.problem import Deadline, MotionType, Problem, SolverError

L1, L2 = 1.0, 0.8
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
ROBOTS_DIR = FilePath(__file__).resolve().parents[2] / "robots"


def jacobian_planar(q):
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def ik_planar_elbow_up(x, y):
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    q2 = np.arccos(np.clip(c2, -1, 1))
    return np.array([np.arctan2(y, x) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2)), q2])


def smoothstep(tau):
    return 3 * tau**2 - 2 * tau**3


def _prepare(robot, points, **kw):
    req = CartesianRequest(tuple(points), **kw)
    problem, _ = prepare(robot, req, robot.default_limits(), MotionType.COORDINATED,
                         Deadline.none())
    return problem


def _diag(result, name):
    return next(d for d in result.diagnostics if d.name == name)


def test_cubic_task_velocities_at_knots_equal_closed_form_jacobian_solve():
    robot = get_robot("planar_2dof")
    a, b, duration = np.array([1.2, 0.3, 0.0]), np.array([0.5, 1.0, 0.0]), 2.0
    problem = _prepare(robot, [CartesianPoint(a, IDENTITY, time=0.0),
                               CartesianPoint(b, IDENTITY, time=duration)],
                       position_tolerance=1e-4)
    res = plan(problem, ["cubic_task_velocities"])[0]
    assert res.ok and res.cartesian_deviation.within_tolerance
    s_knots = np.array(_diag(res, "cartesian_knots").values)
    assert len(s_knots) >= 3
    velocities = np.asarray(_diag(res, "pass_through_velocities").values)
    for i, s in enumerate(s_knots):
        tau = 0.0 if s == 0 else 1.0 if s == 1 else brentq(lambda x, s=s: smoothstep(x) - s, 0, 1)
        xy = a[:2] + s * (b - a)[:2]
        q = ik_planar_elbow_up(*xy)
        xdot = (b - a)[:2] * 6 * tau * (1 - tau) / duration  # d/dt of eq. 3 at s(t)
        expected = np.linalg.solve(jacobian_planar(q), xdot)
        np.testing.assert_allclose(velocities[i], expected, atol=1e-8)
        np.testing.assert_allclose(res.trajectory.evaluate(tau * duration, 1), expected,
                                   atol=1e-8)
        np.testing.assert_allclose(res.trajectory.evaluate(tau * duration), q, atol=1e-8)


def _near_full_extension(robot, x0=1.7999):
    return _prepare(robot, [CartesianPoint(np.array([x0, 0.0, 0.0]), IDENTITY, time=0.0),
                            CartesianPoint(np.array([1.2, 0.3, 0.0]), IDENTITY, time=1.0)],
                    position_tolerance=1e-4)


def test_cubic_task_velocities_refuses_a_knot_near_a_singularity():
    robot = get_robot("planar_2dof")
    problem = _near_full_extension(robot)
    sigma = np.linalg.svd(jacobian_planar(ik_planar_elbow_up(1.7999, 0.0)), compute_uv=False)
    assert sigma[-1] < 0.05  # the start is near full extension
    res = plan(problem, ["cubic_task_velocities"],
               {"cubic_task_velocities": {"singular_threshold": 0.05}})[0]
    assert res.status == "FAILED" and res.reason == "SINGULAR_PATH"
    assert "knot 0" in res.message
    flagged = plan(problem, ["cubic_task_velocities"],
                   {"cubic_task_velocities": {"singular_threshold": 0.05,
                                              "refuse_singular": 0.0}})[0]
    assert flagged.ok
    assert 0 in _diag(flagged, "singular_knots").values


def test_resolved_rate_tracks_a_ur5_line_closely_away_from_singularities():
    robot = get_robot("ur5")
    p0, r0 = robot.fk(robot.home)
    r1 = Rotation.from_rotvec([0.2, -0.1, 0.4]).as_matrix() @ r0
    p1 = p0 + np.array([0.15, 0.2, -0.05])
    duration = 2.0
    problem = _prepare(robot, [
        CartesianPoint(p0, Rotation.from_matrix(r0).as_quat(), time=0.0),
        CartesianPoint(p1, Rotation.from_matrix(r1).as_quat(), time=duration)],
        position_tolerance=1e-6, orientation_tolerance=1e-6)
    res = plan(problem, ["resolved_rate"])[0]
    assert res.ok and res.cartesian_deviation.within_tolerance
    assert _diag(res, "damped_steps").values[0] == 0
    model = pin.buildModelFromUrdf(str(ROBOTS_DIR / "ur5.urdf"))
    data = model.createData()
    fid = model.getFrameId("tool0")
    t = np.linspace(0.0, duration, 1500)
    s = smoothstep(t / duration)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([r0, r1]))
    for ti, si, q in zip(t, s, res.trajectory.evaluate(t), strict=True):
        pin.forwardKinematics(model, data, q)
        pl = pin.updateFramePlacement(model, data, fid)
        assert np.linalg.norm(pl.translation - (p0 + si * (p1 - p0))) < 1.05e-6, ti
        err = (slerp([si])[0].inv() * Rotation.from_matrix(pl.rotation)).magnitude()
        assert err < 1.05e-6, ti
    tracking = _diag(res, "tracking_error").values
    assert tracking[0] < 1e-6 and tracking[1] < 1e-6


def test_damped_least_squares_bounds_the_joint_speed_where_the_inverse_blows_up():
    """Radial tool velocity at q2 -> 0 (full extension): the exact inverse grows like 1/q2.
    With lambda^2 = lambda_max^2 (1 - sigma^2 / sigma0^2) the damped gain is
    g(sigma) = sigma / (lambda_max^2 + sigma^2 (1 - lambda_max^2 / sigma0^2)), whose maximum
    (lambda_max < sigma0) is 1 / (2 lambda_max sqrt(1 - lambda_max^2 / sigma0^2))."""
    lam, sigma0 = 0.05, 0.2
    bound = 1.0 / (2 * lam * np.sqrt(1 - lam**2 / sigma0**2))
    exact, damped = [], []
    for q2 in 10.0 ** -np.arange(2, 9):
        jac = jacobian_planar(np.array([0.0, q2]))
        radial = np.array([-1.0, 0.0])  # inwards along x, 1 m/s
        assert np.linalg.svd(jac, compute_uv=False)[-1] < sigma0
        exact.append(np.linalg.norm(np.linalg.solve(jac, radial)))
        inv, _, lam2 = dls_inverse(jac, sigma0=sigma0, lambda_max=lam)
        assert lam2 > 0
        damped.append(np.linalg.norm(inv @ radial))
    assert exact[-1] > 1e5 * exact[0]  # ~ 1 / q2: unbounded at the singularity
    assert np.all(np.isfinite(damped)) and max(damped) <= bound + 1e-9


def test_resolved_rate_near_a_singularity_damps_and_reports_its_tracking_error():
    robot = get_robot("planar_2dof")
    problem = _near_full_extension(robot, 1.79999)
    res = plan(problem, ["resolved_rate"],
               {"resolved_rate": {"singular_threshold": 0.05}})[0]
    assert res.ok
    assert np.all(np.isfinite(res.trajectory.poly))
    assert _diag(res, "damped_steps").values[0] > 0
    assert min(_diag(res, "min_singular_value").values) < 0.05
    tracking = _diag(res, "tracking_error").values[0]
    assert tracking > 1e-4  # the price of damping, reported ...
    # ... and measured: tracking error is the same-parameter (timing) error at the steps;
    # the path deviation (to the nearest path point) is never above it
    dev = res.cartesian_deviation
    assert dev.timing_position_error >= 0.999 * tracking
    assert dev.max_position_error <= dev.timing_position_error * (1 + 1e-9)
    assert not res.cartesian_deviation.within_tolerance


def test_jacobian_methods_do_not_apply_to_joint_space_requests():
    robot = get_robot("planar_2dof")
    problem = Problem(joint_names=robot.joint_names, positions=np.array([[0.0, 1.0], [0.5, 1.2]]),
                      limits=robot.default_limits(), robot=robot)
    for name in ("resolved_rate", "cubic_task_velocities"):
        with pytest.raises(SolverError) as err:
            METHODS[name].solve(problem)
        assert err.value.not_applicable


def test_redundant_arm_uses_the_minimum_norm_pseudo_inverse():
    """7 joints, 6 task rows: q_dot^i reproduces x_dot^i (J q_dot = x_dot) and has no
    component in the Jacobian's null space (scipy.linalg.null_space): the pseudo-inverse."""
    from scipy.linalg import null_space

    from solvers.kinematics.model import load_urdf

    text = (FilePath(__file__).resolve().parents[1] / "data" / "arm7_redundant.urdf").read_text()
    robot = load_urdf(text)
    q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])
    p0, r0 = robot.fk(q0)
    quat = Rotation.from_matrix(r0).as_quat()
    problem = _prepare(robot, [CartesianPoint(p0, quat, time=0.0),
                               CartesianPoint(p0 + np.array([0.0, 0.15, -0.05]), quat,
                                              time=2.0)],
                       seed=q0, position_tolerance=1e-4)
    results = {r.method: r for r in plan(problem, ["cubic_task_velocities", "resolved_rate"])}
    res = results["cubic_task_velocities"]
    assert res.ok and res.cartesian_deviation.within_tolerance
    s_knots = np.array(_diag(res, "cartesian_knots").values)
    velocities = np.asarray(_diag(res, "pass_through_velocities").values)
    knots_q = res.trajectory.evaluate(
        problem.cartesian.timelaw.time_of(s_knots))
    for i, s in enumerate(s_knots):
        tau = 0.0 if s == 0 else 1.0 if s == 1 else brentq(lambda x, s=s: smoothstep(x) - s,
                                                            0, 1)
        xdot = np.concatenate([[0.0, 0.15, -0.05], np.zeros(3)]) * 6 * tau * (1 - tau) / 2.0
        jac = robot.jacobian(knots_q[i])
        np.testing.assert_allclose(jac @ velocities[i], xdot, atol=1e-8)
        assert np.max(np.abs(null_space(jac).T @ velocities[i])) < 1e-8
    rr = results["resolved_rate"]
    assert rr.ok and rr.cartesian_deviation.within_tolerance
    assert _diag(rr, "tracking_error").values[0] < 1e-6


def test_resolved_rate_chooses_fewer_steps_for_a_looser_tolerance():
    robot = get_robot("scara")
    p0, r0 = robot.fk(robot.home)
    quat = Rotation.from_matrix(r0).as_quat()
    counts = []
    for tol in (1e-3, 1e-6):
        problem = _prepare(robot, [CartesianPoint(p0, quat),
                                   CartesianPoint(np.array([0.25, 0.45, 0.2]), quat)],
                           position_tolerance=tol, orientation_tolerance=tol)
        res = plan(problem, ["resolved_rate"])[0]
        assert res.ok and res.cartesian_deviation.within_tolerance
        assert res.cartesian_deviation.knot_count == res.trajectory.pieces + 1
        counts.append(res.cartesian_deviation.knot_count)
    assert counts[0] < counts[1]


def test_resolved_rate_steps_at_the_time_law_phase_switches_keep_fourth_order():
    """The time law from the limits is a trapezoid in s, its speed kinked at the phase
    switches; with those as step boundaries RK4 keeps its order: the tool's position error
    at the integration steps (raw Pinocchio FK against the requested path at s(t)) falls at
    least ten-fold from 16 to 32 steps (2^4 = 16 for fourth order; a step across a kink
    would make it first order there)."""
    robot = get_robot("ur5")
    start = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])
    p0, r0 = robot.fk(start)
    quat = Rotation.from_matrix(r0).as_quat()
    problem = _prepare(robot, [CartesianPoint(p0, quat),
                               CartesianPoint(p0 + np.array([0.45, 0.3, 0.1]), quat)],
                       position_tolerance=1e-3, orientation_tolerance=1e-2)
    ref = problem.cartesian
    model = pin.buildModelFromUrdf(str(ROBOTS_DIR / "ur5.urdf"))
    data = model.createData()
    fid = model.getFrameId("tool0")
    errors = []
    for steps in (16, 32):
        res = plan(problem, ["resolved_rate"], {"resolved_rate": {"steps": steps}})[0]
        assert res.ok, res.message
        t = res.trajectory.breaks
        assert len(t) == steps + 1
        worst = 0.0
        for ti, q in zip(t, res.trajectory.evaluate(t), strict=True):
            pin.forwardKinematics(model, data, q)
            pl = pin.updateFramePlacement(model, data, fid)
            want = ref.path.positions(ref.timelaw.s(np.array([ti])))[0]
            worst = max(worst, float(np.linalg.norm(pl.translation - want)))
        errors.append(worst)
    assert errors[1] * 10 <= errors[0], errors
