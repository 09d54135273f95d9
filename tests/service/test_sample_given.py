"""Sampling a trajectory the client already has (``SampleRequest.trajectory``), and the
input checks it and a few other requests get.

Oracles: the re-solving Sample form of the same plan (the same motion must give the same
samples), the proto's own evaluation formula (svc_helpers.evaluate_pieces, independent of
solvers.trajectory), and the arithmetic of the bad inputs themselves.
"""

from __future__ import annotations

import grpc
import numpy as np
import pytest
from isochron.v1 import isochron_pb2 as pb
from svc_helpers import call_error, dur, evaluate_pieces, joint_request, random_walk


def samples(stream):
    chunks = list(stream)
    t = np.array([p.time_from_start.seconds + p.time_from_start.nanos * 1e-9
                  for c in chunks for p in c.points])
    q, v, a = (np.array([list(getattr(p, attr)) for c in chunks for p in c.points])
               for attr in ("positions", "velocities", "accelerations"))
    return chunks, t, q, v, a


@pytest.mark.parametrize("method", ["cubic_spline", "trapezoid", "sinusoidal", "toppra",
                                    "ruckig"])
def test_sampling_the_returned_trajectory_equals_the_re_solving_form(isochron_stub, method):
    plan = joint_request(random_walk(5, 3, seed=4), velocity=1.0, acceleration=2.0, jerk=20.0,
                         methods=[method])
    response = isochron_stub.Plan(plan, timeout=120)
    (result,) = response.results
    assert result.status == pb.METHOD_STATUS_OK, result.message
    period = dur(0.004)
    resolved = pb.SampleRequest(plan=plan, method=method, sample_period=period, chunk_size=500)
    given = pb.SampleRequest(trajectory=pb.GivenTrajectory(
        joint_names=response.joint_names, trajectory=result.trajectory),
        sample_period=period, chunk_size=500)
    c1, t1, q1, v1, a1 = samples(isochron_stub.Sample(resolved, timeout=120))
    c2, t2, q2, v2, a2 = samples(isochron_stub.Sample(given, timeout=120))
    assert c1[0].HasField("result") and not c2[0].HasField("result")
    assert list(c2[0].joint_names) == list(response.joint_names)
    assert c2[0].total_points == c1[0].total_points == len(t2)
    np.testing.assert_array_equal(t1, t2)
    for x, y in ((q1, q2), (v1, v2), (a1, a2)):
        np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-12)
    # and both are the returned pieces, by the proto's formula (derivatives away from the
    # breakpoints, where a trapezoid's acceleration jumps and sides may differ)
    breaks = np.asarray(result.trajectory.breakpoints)
    inside = np.min(np.abs(t2[:, None] - breaks[None, :]), axis=1) > 1e-9
    for d, y in enumerate((q2, v2, a2)):
        keep = slice(None) if d == 0 else inside
        np.testing.assert_allclose(y[keep], evaluate_pieces(result.trajectory, t2, d)[keep],
                                   rtol=1e-9, atol=1e-9)


def _given(breaks, coefficients, names=("a",)) -> pb.SampleRequest:
    traj = pb.PiecewiseTrajectory(breakpoints=breaks, pieces=[
        pb.Piece(joints=[pb.Polynomial(coefficients=c) for c in piece])
        for piece in coefficients])
    return pb.SampleRequest(trajectory=pb.GivenTrajectory(joint_names=list(names),
                                                          trajectory=traj))


@pytest.mark.parametrize("request_, reason, field", [
    (_given([0, 1], [[[0, float("nan")]]]), "INVALID_NUMBER",
     "trajectory.trajectory.pieces[0].joints[0].coefficients[1]"),
    (_given([0, 1, 1], [[[0]], [[0]]]), "NON_INCREASING_TIMES",
     "trajectory.trajectory.breakpoints[2]"),
    (_given([0.5, 1], [[[0]]]), "INVALID_TIME", "trajectory.trajectory.breakpoints[0]"),
    (_given([0, 1], [[[0]], [[0]]]), "INVALID_VALUE", "trajectory.trajectory.breakpoints"),
    (_given([0, 1], [[[0], [1]]]), "JOINT_COUNT_MISMATCH",
     "trajectory.trajectory.pieces[0].joints"),
    (_given([0, 1], [[[0.0] * 17]]), "REQUEST_TOO_LARGE",
     "trajectory.trajectory.pieces[0].joints[0].coefficients"),
    (_given([0, 1e200], [[[0, 0, 0, 0, 1.0]]]), "TRAJECTORY_OUT_OF_RANGE",
     "trajectory.trajectory.pieces[0].joints[0]"),
    (_given([0, 1], [[[0], [0]]], names=("a", "a")), "DUPLICATE_JOINT",
     "trajectory.joint_names[1]"),
    (_given([0, 1], [[[0]]], names=()), "JOINT_COUNT_MISMATCH", "trajectory.joint_names"),
], ids=["nan_coefficient", "repeated_breakpoint", "first_breakpoint_not_0",
        "breakpoints_pieces_mismatch", "polynomials_joints_mismatch", "too_many_coefficients",
        "overflowing_values", "duplicate_joint", "no_joints"])
def test_a_given_trajectory_is_validated(isochron_stub, request_, reason, field):
    err = call_error(isochron_stub.Sample, request_, timeout=30)
    assert (err.code, err.reason) == (grpc.StatusCode.INVALID_ARGUMENT, reason)
    assert err.violations[0][0] == field


def test_too_many_given_pieces_are_refused(server_factory):
    import grpc as _grpc
    from isochron.v1 import isochron_pb2_grpc as pb_grpc

    address = server_factory(workers=1, max_grid_points=5, max_waypoints=5)  # 10 pieces
    channel = _grpc.insecure_channel(address)
    stub = pb_grpc.TrajectoryServiceStub(channel)
    err = call_error(stub.Sample, _given(list(range(12)), [[[0.0]]] * 11), timeout=30)
    assert (err.reason, err.violations[0][0]) == ("REQUEST_TOO_LARGE",
                                                   "trajectory.trajectory.pieces")
    ok = list(stub.Sample(_given(list(range(11)), [[[0.0, 1.0]]] * 10), timeout=30))
    assert ok[0].total_points > 0
    channel.close()


def test_plan_and_trajectory_together_are_refused(isochron_stub):
    req = _given([0, 1], [[[0.0]]])
    req.plan.CopyFrom(joint_request(random_walk(3, 1), methods=["linear"]))
    req.method = "linear"
    err = call_error(isochron_stub.Sample, req, timeout=30)
    assert (err.code, err.violations[0][0]) == (grpc.StatusCode.INVALID_ARGUMENT, "trajectory")


# --------------------------------------------------------------------------- small defects
@pytest.mark.parametrize("value", [-5, 2.5])
def test_toppra_grid_points_must_be_a_whole_number_at_least_0(isochron_stub, value):
    req = joint_request(random_walk(3, 2), methods=["toppra"])
    req.method_options["toppra"].values["grid_points"] = value
    err = call_error(isochron_stub.Plan, req, timeout=30)
    assert (err.code, err.reason) == (grpc.StatusCode.INVALID_ARGUMENT, "INVALID_OPTION")
    assert err.violations == [('method_options["toppra"].values["grid_points"]',
                               err.violations[0][1])]
    assert repr(float(value)) in err.violations[0][1]


def test_an_infinite_position_is_reported_once(isochron_stub):
    req = joint_request([[0.0, 0.0], [1.0, float("inf")]], methods=["linear"])
    err = call_error(isochron_stub.Plan, req, timeout=30)
    assert err.reason == "INVALID_NUMBER"
    assert err.violations == [("joint_waypoints.points[1].positions[1]", err.violations[0][1])]


def test_an_arc_error_names_the_point_at_fault(isochron_stub):
    def point(xy, t, via=None):
        p = pb.CartesianPoint(pose=pb.Pose(position=pb.Vector3(x=xy[0], y=xy[1]),
                                           orientation=pb.Quaternion(w=1.0)),
                              time_from_start=dur(t), shape=pb.SEGMENT_SHAPE_LINE)
        if via is not None:
            p.shape = pb.SEGMENT_SHAPE_ARC_THROUGH
            p.arc_via.CopyFrom(pb.Vector3(x=via[0], y=via[1]))
        return p

    # point 2's arc runs through a via point on the line between its ends: no circle
    req = pb.PlanRequest(robot=pb.RobotSpec(name="planar_2dof"), methods=["linear"],
                         cartesian_waypoints=pb.CartesianWaypoints(points=[
                             point((1.2, 0.4), 0.0), point((1.0, 0.6), 1.0),
                             point((0.6, 1.0), 2.0, via=(0.8, 0.8))]))
    err = call_error(isochron_stub.Plan, req, timeout=60)
    assert err.violations[0][0] == "cartesian_waypoints.points[2]", err
