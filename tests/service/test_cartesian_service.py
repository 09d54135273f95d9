"""Cartesian requests through the service: the lecture's 2-DOF straight line (Fig. 2-4).

Oracles: the planar arm's closed-form forward kinematics (l1 = 1.0 m, l2 = 0.8 m,
x = l1 cos q1 + l2 cos(q1 + q2), y = l1 sin q1 + l2 sin(q1 + q2)) applied to an independent
evaluation of the returned pieces, and the geometric line from j1 to j4; the workspace
radius l1 + l2 for the unreachable pose.
"""

from __future__ import annotations

import math

import grpc
import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from isochron.v1 import isochron_pb2 as pb
from svc_helpers import call_error, dur, evaluate_pieces

L1, L2 = 1.0, 0.8
J1, J4 = np.array([1.2, 0.4]), np.array([0.4, 1.2])


def point(xy, t) -> pb.CartesianPoint:
    return pb.CartesianPoint(pose=pb.Pose(position=pb.Vector3(x=xy[0], y=xy[1]),
                                          orientation=pb.Quaternion(w=1.0)),
                             time_from_start=dur(t), shape=pb.SEGMENT_SHAPE_LINE)


def line_request(end=J4, methods=("linear", "cubic_spline")) -> pb.PlanRequest:
    return pb.PlanRequest(
        robot=pb.RobotSpec(name="planar_2dof"), methods=list(methods),
        cartesian_waypoints=pb.CartesianWaypoints(points=[point(J1, 0.0), point(end, 2.0)]),
        cartesian_tolerance=pb.CartesianTolerance(position=1e-3))


def tip(q: np.ndarray) -> np.ndarray:
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack([L1 * np.cos(q1) + L2 * np.cos(q12), L1 * np.sin(q1) + L2 * np.sin(q12)], 1)


def distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    s = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


def test_cartesian_line_stays_within_tolerance_of_the_line_by_closed_form_fk(isochron_stub):
    response = isochron_stub.Plan(line_request(), timeout=300)
    assert list(response.joint_names) == ["joint1", "joint2"]
    assert {d.name for d in response.diagnostics} >= {"ik_branch"}
    assert [r.method for r in response.results] == ["linear", "cubic_spline"]
    for r in response.results:
        assert r.status == pb.METHOD_STATUS_OK, (r.method, r.reason, r.message)
        duration = r.duration.seconds + r.duration.nanos * 1e-9
        assert abs(duration - 2.0) < 1e-9
        t = np.linspace(0.0, duration, 4001)
        xy = tip(evaluate_pieces(r.trajectory, t, 0))
        np.testing.assert_allclose(xy[0], J1, atol=1e-6)
        np.testing.assert_allclose(xy[-1], J4, atol=1e-6)
        off_line = distance_to_segment(xy, J1, J4).max()
        dev = r.cartesian_deviation
        # the path deviation is the distance to the line: an upper bound, and tight
        assert off_line <= dev.max_position_error * (1 + 1e-6) + 1e-12, r.method
        assert dev.max_position_error <= 1.02 * off_line + 1e-9, r.method
        assert dev.within_tolerance and off_line <= 1e-3 * (1 + 1e-6), r.method
        # the timing deviation is never below the path deviation (same-parameter point)
        assert dev.max_timing_position_error >= dev.max_position_error * (1 - 1e-9)
        assert dev.knot_count >= 2


def test_a_timing_bound_holds_the_same_parameter_error_too(isochron_stub):
    """With `timing_position`, the knots also bound the distance to the requested point at
    the same path parameter. Oracle: the time law of two points given at 0 s and 2 s, at rest
    at both (a cubic Hermite with zero end slopes: s = 3 u^2 - 2 u^3, u = t / 2 s), the line
    eq. 3 at s(t), and the closed-form FK of the returned pieces."""
    request = line_request(methods=("linear",))
    request.cartesian_tolerance.timing_position = 2e-3
    (r,) = isochron_stub.Plan(request, timeout=300).results
    dev = r.cartesian_deviation
    assert r.status == pb.METHOD_STATUS_OK and dev.within_tolerance
    t = np.linspace(0.0, 2.0, 20001)
    u = t / 2.0
    requested = J1 + (3 * u**2 - 2 * u**3)[:, None] * (J4 - J1)
    err = np.linalg.norm(tip(evaluate_pieces(r.trajectory, t, 0)) - requested, axis=1).max()
    assert err <= dev.max_timing_position_error * (1 + 1e-6) + 1e-12
    assert dev.max_timing_position_error <= 2e-3 * (1 + 1e-9)
    (free,) = isochron_stub.Plan(line_request(methods=("linear",)), timeout=300).results
    # unbounded, its knots miss the timing bound: the bound costs knots
    assert free.cartesian_deviation.max_timing_position_error > 2e-3
    assert dev.knot_count > free.cartesian_deviation.knot_count


def test_a_negative_timing_bound_is_invalid_argument_naming_the_field(isochron_stub):
    request = line_request()
    request.cartesian_tolerance.timing_position = -1.0
    err = call_error(isochron_stub.Plan, request, timeout=60)
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    assert [f for f, _ in err.violations] == ["cartesian_tolerance.timing_position"]


def test_unreachable_cartesian_pose_is_failed_precondition_naming_the_point(isochron_stub):
    far = np.array([3.0, 0.0])  # beyond the reach l1 + l2 = 1.8 m
    assert np.linalg.norm(far) > L1 + L2
    err = call_error(isochron_stub.Plan, line_request(end=far), timeout=120)
    assert err.code == grpc.StatusCode.FAILED_PRECONDITION
    assert err.reason == "UNREACHABLE_POSE"
    assert err.violations and err.violations[0][0].startswith("cartesian_waypoints.points")


def three_point_request(middle, end) -> pb.PlanRequest:
    points = [point(J1, 0.0), point(middle, 2.0), point(end, 4.0)]
    return pb.PlanRequest(robot=pb.RobotSpec(name="planar_2dof"), methods=["linear"],
                          cartesian_waypoints=pb.CartesianWaypoints(points=points))


def test_an_unreachable_middle_point_is_named_by_its_index_in_field_and_message(isochron_stub):
    far = np.array([0.0, 2.5])  # point 1 only: beyond the reach l1 + l2 = 1.8 m
    assert np.linalg.norm(far) > L1 + L2 and np.linalg.norm(J4) < L1 + L2
    err = call_error(isochron_stub.Plan, three_point_request(far, J4), timeout=120)
    assert (err.code, err.reason) == (grpc.StatusCode.FAILED_PRECONDITION, "UNREACHABLE_POSE")
    assert [f for f, _ in err.violations] == ["cartesian_waypoints.points[1]"]
    assert "point 1" in err.message


def test_a_segment_through_the_inner_hole_is_named_by_the_point_it_leads_to(isochron_stub):
    """Reachable end points, but the line to point 2 passes 0.05 m from the base, inside the
    inner radius |l1 - l2| = 0.2 m that the arm cannot reach."""
    a, b = np.array([1.0, 0.05]), np.array([-1.0, 0.05])
    for p in (J1, a, b):
        assert abs(L1 - L2) < np.linalg.norm(p) < L1 + L2
    closest = distance_to_segment(np.zeros((1, 2)), a, b)[0]
    assert closest < abs(L1 - L2)
    err = call_error(isochron_stub.Plan, three_point_request(a, b), timeout=120)
    assert err.code == grpc.StatusCode.FAILED_PRECONDITION, err.message
    assert [f for f, _ in err.violations] == ["cartesian_waypoints.points[2]"], err.message
    assert "point 2" in err.message


def _xy(draw):
    """Mostly reachable points of the planar arm (radius 0.3 .. 1.7 m), sometimes not."""
    r = draw(st.one_of(*[st.floats(0.3, 1.7)] * 6, st.sampled_from([0.0, 2.5, math.nan])))
    a = draw(st.floats(-math.pi, math.pi))
    return r * math.cos(a), r * math.sin(a)


@st.composite
def cartesian_requests(draw):
    n = draw(st.integers(1, 4))
    timed = draw(st.booleans())
    points = []
    for i in range(n):
        x, y = _xy(draw)
        p = pb.CartesianPoint(
            pose=pb.Pose(position=pb.Vector3(x=x, y=y),
                         orientation=pb.Quaternion(w=draw(st.sampled_from([1.0, 0.5])),
                                                   z=draw(st.sampled_from([0.0, 0.5])))),
            shape=draw(st.sampled_from([pb.SEGMENT_SHAPE_LINE] * 4 + [
                pb.SEGMENT_SHAPE_ARC_CENTER, pb.SEGMENT_SHAPE_ARC_THROUGH])))
        if p.shape == pb.SEGMENT_SHAPE_ARC_CENTER:
            p.arc_center.CopyFrom(pb.Vector3(x=0.0, y=0.0))
        if p.shape == pb.SEGMENT_SHAPE_ARC_THROUGH:
            vx, vy = _xy(draw)
            p.arc_via.CopyFrom(pb.Vector3(x=vx, y=vy))
        if timed:
            p.time_from_start.CopyFrom(dur(float(i) * draw(st.sampled_from([1.0, 2.0]))))
        points.append(p)
    return pb.PlanRequest(robot=pb.RobotSpec(name="planar_2dof"), methods=["linear"],
                          cartesian_waypoints=pb.CartesianWaypoints(points=points))


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(req=cartesian_requests())
def test_arbitrary_cartesian_requests_answer_a_result_or_a_clear_error(isochron_stub, req):
    try:
        response = isochron_stub.Plan(req, timeout=60)
    except grpc.RpcError as e:
        assert e.code() in (grpc.StatusCode.INVALID_ARGUMENT,
                            grpc.StatusCode.FAILED_PRECONDITION), (e.code(), e.details())
        event(f"error {e.code().name}")
        return
    event("planned")
    for r in response.results:
        if r.status == pb.METHOD_STATUS_OK:
            coeffs = [c for piece in r.trajectory.pieces for j in piece.joints
                      for c in j.coefficients]
            assert np.all(np.isfinite(coeffs))
        else:
            assert r.reason
