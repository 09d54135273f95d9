"""Every RPC of TrajectoryService against a real server over a real channel.

Oracles: the registry and the robot models themselves (listings), the lecture's linear
interpolation (eq. 8-9: segment time max_j |dq_j| / V_j), the request's own waypoints and
times, an independent numpy evaluation of the returned pieces, and local evaluation of the
parametric form (Trajectory rebuilt from the pieces) for the streamed samples.
"""

from __future__ import annotations

import grpc
import numpy as np
import pytest
from isochron.v1 import isochron_pb2 as pb
from scipy.optimize import minimize_scalar
from svc_helpers import (
    JOINTS6,
    dur,
    evaluate_pieces,
    joint_request,
    random_walk,
)

from solvers.kinematics.model import builtin_robots
from solvers.methods import METHODS
from solvers.trajectory import Trajectory


def rebuild(traj: pb.PiecewiseTrajectory) -> Trajectory:
    """A solvers Trajectory from the response's pieces (the client's view)."""
    breaks = np.asarray(traj.breakpoints)
    order = max(len(p.coefficients) for piece in traj.pieces for p in piece.joints)
    dof = len(traj.pieces[0].joints)
    poly = np.zeros((len(traj.pieces), order, dof))
    harmonic = np.zeros((len(traj.pieces), 3, dof))
    for i, piece in enumerate(traj.pieces):
        for j, p in enumerate(piece.joints):
            poly[i, : len(p.coefficients), j] = p.coefficients
            harmonic[i, :, j] = (p.sine, p.cosine, p.angular_frequency)
    return Trajectory(breaks, poly, harmonic)


def seconds(d) -> float:
    return d.seconds + d.nanos * 1e-9


# --------------------------------------------------------------------------- listings
def test_list_methods_lists_every_registered_method_with_its_options(isochron_stub):
    response = isochron_stub.ListMethods(pb.ListMethodsRequest(), timeout=10)
    assert [m.name for m in response.methods] == list(METHODS)
    for info in response.methods:
        method = METHODS[info.name]
        assert info.description == method.description and info.source == method.source
        assert [(o.name, o.unit, o.default_value) for o in info.options] == [
            (o.name, o.unit, float(o.default)) for o in method.options]


def test_list_robots_gives_the_models_joints_and_limits(isochron_stub):
    models = builtin_robots()
    response = isochron_stub.ListRobots(pb.ListRobotsRequest(), timeout=10)
    assert sorted(r.name for r in response.robots) == sorted(models)
    assert {"planar_2dof", "scara", "ur5"} <= set(models)
    for robot in response.robots:
        model = models[robot.name]
        assert robot.tool_frame == model.tool_frame
        assert [j.name for j in robot.joints] == [j.name for j in model.joints]
        for got, want in zip(robot.joints, model.joints, strict=True):
            assert (got.lower, got.upper) == (want.lower, want.upper)
            assert got.max_velocity == want.max_velocity
            assert got.max_acceleration == want.max_acceleration


# --------------------------------------------------------------------------- Plan
def test_plan_linear_duration_is_the_lecture_segment_time(isochron_stub):
    q = np.array([[0.0, 0.0], [1.0, -3.0], [1.5, -2.0]])
    request = joint_request(q, names=["a", "b"], velocity=None, methods=["linear"])
    request.limits.extend([pb.JointLimits(joint_name="a", max_velocity=0.5, max_acceleration=1),
                           pb.JointLimits(joint_name="b", max_velocity=2.0, max_acceleration=1)])
    response = isochron_stub.Plan(request, timeout=10)
    (result,) = response.results
    assert result.status == pb.METHOD_STATUS_OK
    # eq. 8-9, coordinated: each segment lasts max_j |dq_j| / V_j
    v = np.array([0.5, 2.0])
    expected = np.sum(np.max(np.abs(np.diff(q, axis=0)) / v, axis=1))
    assert seconds(result.duration) == pytest.approx(expected, abs=1e-9)
    assert result.trajectory.breakpoints[-1] == pytest.approx(expected, abs=1e-12)
    # the velocity of segment 0 is dq / T0 for each joint; the check finds that peak
    t0 = np.max(np.abs(q[1] - q[0]) / v)
    vel = evaluate_pieces(result.trajectory, np.array([t0 / 2]), 1)[0]
    np.testing.assert_allclose(vel, (q[1] - q[0]) / t0, rtol=1e-12)
    peaks = [c.velocity.peak for c in result.joint_checks]
    assert peaks[0] == pytest.approx(0.5, rel=1e-9)  # joint a runs at its limit
    assert [c.joint_name for c in result.joint_checks] == ["a", "b"]
    assert result.joint_checks[0].acceleration.unbounded  # velocity jumps at the knots
    assert result.passes_through_waypoints and response.request_id


def test_plan_default_runs_every_method_that_applies_without_robot(isochron_stub):
    response = isochron_stub.Plan(joint_request(random_walk(5, 3)), timeout=60)
    expected = [name for name, m in METHODS.items() if not m.needs_robot and not m.on_request]
    assert [r.method for r in response.results] == expected
    assert list(response.joint_names) == ["j0", "j1", "j2"]


def test_plan_results_pass_through_the_given_waypoints_at_the_given_times(isochron_stub):
    q = random_walk(6, 3, seed=1)
    times = [0.0, 1.0, 2.5, 3.0, 4.5, 6.0]
    request = joint_request(q, times=times, velocity=10.0, acceleration=50.0)
    response = isochron_stub.Plan(request, timeout=60)
    (linear,) = [r for r in response.results if r.method == "linear"]
    assert linear.passes_through_waypoints and seconds(linear.duration) == 6.0
    np.testing.assert_allclose(evaluate_pieces(linear.trajectory, np.asarray(times), 0), q,
                               atol=1e-9)
    # every method claiming to pass through the waypoints does, at some time (time-optimal
    # methods choose their own times): distance minimised by scipy near the best sample
    for r in response.results:
        if not r.passes_through_waypoints:
            continue
        grid = np.linspace(0.0, seconds(r.duration), 20001)
        samples = evaluate_pieces(r.trajectory, grid, 0)
        step = grid[1] - grid[0]
        for k, target in enumerate(q):
            best = grid[np.argmin(np.linalg.norm(samples - target, axis=1))]
            found = minimize_scalar(
                lambda t, target=target, r=r: np.linalg.norm(
                    evaluate_pieces(r.trajectory, np.array([t]), 0)[0] - target),
                bounds=(max(best - step, 0.0), best + step), method="bounded",
                options={"xatol": 1e-12})
            assert found.fun <= 1e-6, (r.method, k, found.fun)


def test_plan_reported_peaks_match_an_independent_dense_evaluation(isochron_stub):
    response = isochron_stub.Plan(joint_request(random_walk(8, 6, seed=2)), timeout=60)
    for r in response.results:
        if r.status != pb.METHOD_STATUS_OK:
            assert r.reason and r.message, r.method
            continue
        t = np.linspace(0.0, seconds(r.duration), 20001)
        assert seconds(r.duration) == pytest.approx(r.trajectory.breakpoints[-1], abs=1e-9)
        for d, attr in ((1, "velocity"), (2, "acceleration")):
            peak = np.max(np.abs(evaluate_pieces(r.trajectory, t, d)), axis=0)
            for j, check in enumerate(r.joint_checks):
                lc = getattr(check, attr)
                if lc.unbounded:
                    continue
                # the server samples 4001 points plus both sides of every knot: between
                # its samples a peak can hide by O(dt^2), ~1e-5 relative
                assert lc.peak >= peak[j] * (1 - 1e-4) - 1e-9, (r.method, attr, j)
                assert lc.peak <= peak[j] * 1.02 + 1e-6, (r.method, attr, j)
                assert lc.ok == (lc.peak <= lc.limit * (1 + 1e-6) + 1e-12 or lc.limit == 0)
        assert r.limits_ok == all(c.velocity.ok and c.acceleration.ok and c.jerk.ok
                                  for c in r.joint_checks)


def test_plan_with_robot_takes_model_limits_and_reports_model_joint_order(isochron_stub):
    q = np.array([[0.0, 0.0], [1.0, 0.4]])  # request order: joint2, joint1
    request = joint_request(q, names=["joint2", "joint1"], velocity=None, methods=["linear"],
                            robot="planar_2dof")
    response = isochron_stub.Plan(request, timeout=10)
    model = builtin_robots()["planar_2dof"]
    assert list(response.joint_names) == list(model.joint_names)
    (result,) = response.results
    v = np.array([j.max_velocity for j in model.joints])
    q_model = q[:, [1, 0]]
    expected = np.max(np.abs(q_model[1] - q_model[0]) / v)
    assert seconds(result.duration) == pytest.approx(expected, abs=1e-9)
    end = evaluate_pieces(result.trajectory, np.array([expected]), 0)[0]
    np.testing.assert_allclose(end, q_model[1], atol=1e-12)
    assert [c.velocity.limit for c in result.joint_checks] == v.tolist()


def test_plan_request_limit_overrides_the_model_limit(isochron_stub):
    q = np.array([[0.0, 0.0], [1.0, 0.0]])
    request = joint_request(q, names=["joint1", "joint2"], velocity=None, methods=["linear"],
                            robot="planar_2dof")
    request.limits.append(pb.JointLimits(joint_name="joint1", max_velocity=0.25))
    (result,) = isochron_stub.Plan(request, timeout=10).results
    assert seconds(result.duration) == pytest.approx(4.0, abs=1e-9)
    assert result.joint_checks[0].velocity.limit == 0.25


def test_given_pass_through_velocities_reach_the_method_that_takes_them(isochron_stub):
    if "cubic_given_velocities" not in METHODS:
        pytest.skip("cubic_given_velocities is not registered")
    q = random_walk(4, 2, seed=5)
    times = [0.0, 1.0, 2.0, 3.5]
    v = np.array([[0.0, 0.0], [0.3, -0.2], [-0.1, 0.25], [0.0, 0.0]])
    request = joint_request(q, times=times, velocity=10.0, acceleration=50.0,
                            methods=["cubic_given_velocities"])
    for point, row in zip(request.joint_waypoints.points[1:3], v[1:3], strict=True):
        point.velocities.extend(row.tolist())
    (r,) = isochron_stub.Plan(request, timeout=30).results
    assert r.status == pb.METHOD_STATUS_OK, r.message
    got = evaluate_pieces(r.trajectory, np.array(times[1:3]) + 1e-12, 1)
    np.testing.assert_allclose(got, v[1:3], atol=1e-9)  # the request's own velocities
    # matrix diagnostics travel row-major with their shape
    matrices = [d for d in r.diagnostics if len(d.shape) >= 2]
    for d in matrices:
        assert int(np.prod(d.shape)) == len(d.values), d.name
    given = [d for d in matrices if list(d.shape) == [4, 2]
             and np.allclose(np.reshape(d.values, (4, 2)), v)]
    assert given, [(d.name, list(d.shape)) for d in r.diagnostics]


def test_plan_returns_the_request_id_in_the_body_and_the_metadata(isochron_stub):
    request = joint_request(random_walk(3, 2), methods=["linear"])
    response, call = isochron_stub.Plan.with_call(request, timeout=10)
    metadata = dict(call.initial_metadata())
    assert metadata["x-request-id"] == response.request_id and len(response.request_id) >= 16
    response2, call2 = isochron_stub.Plan.with_call(
        request, timeout=10, metadata=(("x-request-id", "cell-7.req-42"),))
    assert response2.request_id == "cell-7.req-42"
    assert dict(call2.initial_metadata())["x-request-id"] == "cell-7.req-42"


def test_plan_reports_the_sample_count_at_the_requested_period(isochron_stub):
    request = joint_request([[0.0], [1.0]], methods=["linear"], velocity=0.5)
    request.sample_period.CopyFrom(dur(0.004))
    (result,) = isochron_stub.Plan(request, timeout=10).results
    (diag,) = [d for d in result.diagnostics if d.name == "sample_count"]
    assert diag.values[0] == 501  # 2 s at 4 ms: t = 0, 0.004, ..., 2.0


def test_unimplemented_method_answers_unimplemented(isochron_channel):
    call = isochron_channel.unary_unary("/isochron.v1.TrajectoryService/NoSuchMethod")
    with pytest.raises(grpc.RpcError) as info:
        call(b"", timeout=5)
    assert info.value.code() == grpc.StatusCode.UNIMPLEMENTED


# --------------------------------------------------------------------------- Sample
def test_sample_starts_at_zero_ends_exactly_at_the_end_in_chunks(isochron_stub):
    plan = joint_request([[0.0, 0.0], [1.0, 0.3]], methods=["linear"], velocity=0.3)
    chunks = list(isochron_stub.Sample(
        pb.SampleRequest(plan=plan, method="linear", sample_period=dur(0.007), chunk_size=100),
        timeout=10))
    points = [p for c in chunks for p in c.points]
    duration = 1.0 / 0.3
    expected = int(np.floor(duration / 0.007)) + 2  # regular samples + the end itself
    assert len(points) == expected == chunks[0].total_points
    assert [c.chunk_index for c in chunks] == list(range(len(chunks)))
    assert all(len(c.points) == 100 for c in chunks[:-1])
    assert all(list(c.joint_names) == ["j0", "j1"] for c in chunks)
    assert seconds(points[0].time_from_start) == 0.0
    assert seconds(points[-1].time_from_start) == pytest.approx(duration, abs=1e-9)
    np.testing.assert_allclose(points[-1].positions, [1.0, 0.3], atol=1e-12)
    assert chunks[0].HasField("result") and not chunks[0].result.HasField("trajectory")
    assert chunks[0].result.method == "linear"
    assert not any(c.HasField("result") for c in chunks[1:])


def test_sample_of_a_60s_6_joint_trajectory_at_500hz_equals_the_parametric_form(isochron_stub):
    times = np.linspace(0.0, 60.0, 13)
    q = random_walk(13, 6, seed=3)
    plan = joint_request(q, times=times, velocity=10.0, acceleration=100.0, methods=["linear"])
    (planned,) = isochron_stub.Plan(plan, timeout=30).results
    traj = rebuild(planned.trajectory)
    assert traj.duration == 60.0
    chunks = list(isochron_stub.Sample(
        pb.SampleRequest(plan=plan, method="linear", sample_period=dur(0.002)), timeout=60))
    n = 30001
    assert chunks[0].total_points == n and sum(len(c.points) for c in chunks) == n
    assert len(chunks) == 31  # default chunk size 1000
    ns = np.array([p.time_from_start.seconds * 10**9 + p.time_from_start.nanos
                   for c in chunks for p in c.points])
    np.testing.assert_array_equal(ns, np.arange(n) * 2_000_000)  # 0, 2 ms, ..., 60 s
    t = traj.sample_times(0.002)
    for d, attr in ((0, "positions"), (1, "velocities"), (2, "accelerations")):
        got = np.array([getattr(p, attr) for c in chunks for p in c.points])
        assert got.shape == (n, 6)
        np.testing.assert_allclose(got, traj.evaluate(t, d), rtol=0, atol=1e-9)
    assert list(chunks[0].joint_names) == list(JOINTS6)


@pytest.mark.parametrize("method", list(METHODS))
def test_sample_of_every_method_equals_its_planned_pieces(isochron_stub, method):
    plan = joint_request(random_walk(4, 3, seed=4), methods=[method])
    (planned,) = isochron_stub.Plan(plan, timeout=60).results
    request = pb.SampleRequest(plan=plan, method=method, sample_period=dur(0.01))
    if planned.status != pb.METHOD_STATUS_OK:
        with pytest.raises(grpc.RpcError) as info:
            list(isochron_stub.Sample(request, timeout=60))
        assert info.value.code() == grpc.StatusCode.FAILED_PRECONDITION
        return
    chunks = list(isochron_stub.Sample(request, timeout=60))
    points = [p for c in chunks for p in c.points]
    t = np.array([seconds(p.time_from_start) for p in points])
    assert t[0] == 0.0 and t[-1] == pytest.approx(seconds(planned.duration), abs=1e-9)
    for d, attr in ((0, "positions"), (1, "velocities")):
        got = np.array([getattr(p, attr) for p in points])
        # times travel rounded to the ns; compare at those times, in the interior
        want = evaluate_pieces(planned.trajectory, t, d)
        np.testing.assert_allclose(got[1:-1], want[1:-1], atol=1e-6, err_msg=method)
    np.testing.assert_allclose(points[-1].positions,
                               evaluate_pieces(planned.trajectory, t[-1:], 0)[0], atol=1e-9)


def test_plan_with_inline_urdf_takes_its_velocity_limits_and_request_accelerations(
        isochron_stub):
    from pathlib import Path

    urdf = (Path(__file__).resolve().parents[2] / "robots" / "planar_2dof.urdf").read_text()
    q = np.array([[0.0, 0.0], [1.0, -0.5]])
    request = joint_request(q, names=["joint1", "joint2"], velocity=None, methods=["linear"])
    request.robot.urdf = urdf
    # a URDF holds no acceleration limits: the request gives them
    request.limits.extend(pb.JointLimits(joint_name=n, max_acceleration=5.0)
                          for n in ("joint1", "joint2"))
    (result,) = isochron_stub.Plan(request, timeout=30).results
    # velocity="2.0" in the URDF: eq. 8-9 segment time max |dq| / V
    assert seconds(result.duration) == pytest.approx(1.0 / 2.0, abs=1e-9)
    assert [c.velocity.limit for c in result.joint_checks] == [2.0, 2.0]


def test_a_method_run_on_request_only_is_listed_so_and_runs_when_named(isochron_stub):
    """ListMethods marks the on-request methods (the registry's flag); a Plan without a method
    list leaves them out, a Plan naming one runs it."""
    listed = {m.name: m.on_request for m in isochron_stub.ListMethods(
        pb.ListMethodsRequest(), timeout=30).methods}
    assert listed == {name: m.on_request for name, m in METHODS.items()}
    on_request = [name for name, flag in listed.items() if flag]
    assert "topp_jerk" in on_request
    request = pb.PlanRequest(
        robot=pb.RobotSpec(name="planar_2dof"),
        joint_waypoints=pb.JointWaypoints(joint_names=["joint1", "joint2"], points=[
            pb.JointPoint(positions=[0.0, 0.0]), pb.JointPoint(positions=[0.5, -0.3])]))
    default = [r.method for r in isochron_stub.Plan(request, timeout=120).results]
    assert not set(on_request) & set(default)
    request.methods.append("topp_jerk")
    (named,) = isochron_stub.Plan(request, timeout=120).results
    assert named.method == "topp_jerk" and named.status == pb.METHOD_STATUS_OK, named.message
