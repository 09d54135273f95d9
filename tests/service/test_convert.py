"""Wire encoding of the service: the fast sample encoder against the protobuf library.

Oracle: the protobuf library's own serialisation of the same TrajectoryPoint messages.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from google.protobuf import duration_pb2
from isochron.v1 import isochron_pb2 as pb

from service.wire import encode_sample_points


@pytest.mark.parametrize("dof", [1, 6, 16, 64])
def test_fast_sample_encoding_equals_the_protobuf_library(dof):
    rng = np.random.default_rng(dof)
    m = 37
    q, v, a = (rng.normal(size=(m, dof)) * 10.0 ** rng.integers(-300, 300, (m, dof))
               for _ in range(3))
    q[0, 0], v[1, 0] = -0.0, 0.0  # signed zero travels as written
    ns = [0, 1, 999_999_999, 1_000_000_000, 60_000_000_000, 2**40 + 7] + list(
        rng.integers(0, 10**12, m - 6))
    expected = pb.SampleResponse()
    for i in range(m):
        expected.points.add(positions=q[i], velocities=v[i], accelerations=a[i],
                            time_from_start=duration_pb2.Duration(
                                seconds=int(ns[i]) // 10**9, nanos=int(ns[i]) % 10**9))
    raw = encode_sample_points([int(x) for x in ns], q, v, a)
    assert raw == expected.SerializeToString()
    parsed = pb.SampleResponse.FromString(raw)
    np.testing.assert_array_equal(np.array([p.positions for p in parsed.points]), q)
    assert parsed.points[0].HasField("time_from_start")


def library_trajectory(traj) -> pb.PiecewiseTrajectory:
    """The PiecewiseTrajectory built message by message with the protobuf library."""
    out = pb.PiecewiseTrajectory(breakpoints=(traj.breaks - traj.breaks[0]).tolist())
    for i in range(traj.pieces):
        piece = out.pieces.add()
        for j in range(traj.dof):
            p = piece.joints.add(coefficients=traj.poly[i, :, j].tolist())
            if traj.harmonic is not None:
                p.sine, p.cosine, p.angular_frequency = traj.harmonic[i, :, j].tolist()
    return out


@pytest.mark.parametrize(("pieces", "order", "dof", "harmonic"),
                         [(1, 1, 1, False), (7, 4, 6, False), (181, 7, 6, False),
                          (3, 2, 20, False), (5, 2, 3, True), (4, 3, 2, True),
                          (300, 2, 6, True), (9, 7, 12, True)])
def test_fast_trajectory_encoding_equals_the_protobuf_library(pieces, order, dof, harmonic):
    from service.wire import encode_trajectory_bytes
    from solvers.trajectory import Trajectory

    rng = np.random.default_rng(pieces * 100 + order)
    breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 2.0, pieces))])
    poly = rng.normal(size=(pieces, order, dof))
    poly[0, 0, 0] = 0.0
    harm = None
    if harmonic:
        harm = rng.normal(size=(pieces, 3, dof))
        harm[0, 0, :] = 0.0  # a zero sine amplitude is omitted on the wire
        harm[1 % pieces, 1, 0] = 0.0
        harm[2 % pieces, 2, :] = -0.0  # a negative zero is written (protobuf's rule)
        harm[3 % pieces, :, 1 % dof] = 0.0  # a polynomial without any harmonic field
    traj = Trajectory(breaks, poly, harm)
    expected = library_trajectory(traj)
    assert encode_trajectory_bytes(traj) == expected.SerializeToString()


def test_cartesian_error_field_comes_from_the_index_attribute_not_the_message():
    from service.convert import _cartesian_field
    from solvers.kinematics.ik import PathTrackingError, UnreachablePoseError
    from solvers.problem import SolverError

    # the message numbers a dense path sample; the attribute names the requested point
    err = UnreachablePoseError(2, 0.5, 0.0, "waypoint 17 is 0.5 m from the workspace")
    assert _cartesian_field(err) == "cartesian_waypoints.points[2]"
    lost = PathTrackingError("IK_BRANCH_LOST", 0, "pose 40: branch lost")
    assert _cartesian_field(lost) == "cartesian_waypoints.points[0]"
    plain = SolverError("UNREACHABLE_POSE", "point 3 is unreachable")  # no index attribute
    assert _cartesian_field(plain) == "cartesian_waypoints.points"
    plain.index = None  # the path IK's "whole path" case
    assert _cartesian_field(plain) == "cartesian_waypoints.points"


def test_plan_response_bytes_equal_the_protobuf_library():
    """The PlanResponse assembled from per-method wire bytes is the message the protobuf
    library serializes when built field by field from the same results."""
    from bench.bench_service import request_6dof
    from service import convert, validate
    from service.config import ServerConfig
    from solvers.plan import plan
    from solvers.problem import Deadline, Diagnostic
    from solvers.result import CartesianDeviation, MethodResult

    req = request_6dof(n=9, seed=4)
    inp = validate.validate_plan(req, ServerConfig())
    problem, shared = convert.build_problem(inp, Deadline.none())
    shared = [*shared, Diagnostic("held_joint", [0.25], "rad", "wrist_3")]  # a robot's
    results = plan(problem, convert.select_methods(inp, problem), inp.options)
    # a Cartesian figure on one result (a zero and a negative zero among them) and a failed
    # method whose message is not ASCII
    results[0].cartesian_deviation = CartesianDeviation(1e-3, 0.0, True, 7, 0.5, 2e-3, -0.0,
                                                        0.25)
    results.append(MethodResult("linear", "FAILED", "NUMERICAL_ERROR", "ü: pas de solution",
                                solve_time=1.5e-3))
    raw = convert.encode_plan_response(inp.joint_names, [
        convert.encode_result_bytes(r, inp.joint_names, sample_period=0.004) for r in results],
        "rid", convert.encode_plan_diagnostics(shared))
    expected = pb.PlanResponse(joint_names=inp.joint_names, request_id="rid")
    for r in results:
        one = expected.results.add(method=r.method, reason=r.reason or "",
                                   message=r.message or "")
        one.status = {"OK": pb.METHOD_STATUS_OK, "FAILED": pb.METHOD_STATUS_FAILED,
                      "NOT_APPLICABLE": pb.METHOD_STATUS_NOT_APPLICABLE}[r.status]
        one.solve_time.FromNanoseconds(round(r.solve_time * 1e9))
        if r.trajectory is None:
            continue
        dev = r.cartesian_deviation
        if dev is not None:
            one.cartesian_deviation.CopyFrom(pb.CartesianDeviation(
                max_position_error=dev.max_position_error,
                max_orientation_error=dev.max_orientation_error,
                within_tolerance=dev.within_tolerance, knot_count=dev.knot_count,
                path_parameter_of_max=dev.path_parameter_of_max,
                max_timing_position_error=dev.timing_position_error,
                max_timing_orientation_error=dev.timing_orientation_error,
                max_speed_deviation=dev.speed_deviation))
        one.trajectory.CopyFrom(library_trajectory(r.trajectory))
        one.duration.FromNanoseconds(round(r.trajectory.duration * 1e9))
        one.limits_ok, one.passes_through_waypoints = r.limits_ok, r.passes_through_waypoints
        one.continuity = pb.Continuity.Value(f"CONTINUITY_{r.continuity}")
        for name, c in zip(inp.joint_names, r.joint_checks, strict=True):
            jc = one.joint_checks.add(joint_name=name)
            for msg, lc in ((jc.velocity, c.velocity), (jc.acceleration, c.acceleration),
                            (jc.jerk, c.jerk)):
                msg.limit = lc.limit if np.isfinite(lc.limit) else 0.0
                msg.peak, msg.ok, msg.worst_excess = lc.peak, lc.ok, lc.worst_excess
                msg.time_of_peak, msg.unbounded = lc.time_of_peak, lc.unbounded
        for d in r.diagnostics:
            values = np.asarray(d.values if d.values is not None else [], dtype=float)
            one.diagnostics.add(name=d.name, unit=d.unit or "", text=d.text or "",
                                values=values.ravel().tolist(),
                                shape=list(values.shape) if values.ndim >= 2 else [])
        n = len(r.trajectory.sample_times(0.004))
        one.diagnostics.add(name="sample_count", values=[float(n)],
                            text="samples at the 4 ms controller period, first at t = 0, "
                                 "last at the end")
    expected.diagnostics.extend(convert.encode_diagnostic(d) for d in shared)
    assert pb.PlanResponse.FromString(raw) == expected
    assert raw == expected.SerializeToString()


@pytest.mark.parametrize("nanos", [0, 1, 999_999_999, 1_000_000_000, 1_500_000_001, -1,
                                   -999_999_999, -1_500_000_000, -2_000_000_000, 10**18,
                                   315_576_000_000 * 10**9])
def test_duration_bytes_equal_the_protobuf_library(nanos):
    from service.wire import duration_bytes

    expected = duration_pb2.Duration()
    expected.FromNanoseconds(nanos)
    assert duration_bytes(nanos) == expected.SerializeToString()


@pytest.mark.parametrize("values", [None, [], [0.0], [-0.0, np.nan, -np.inf, 1e-310],
                                    np.arange(12.0).reshape(3, 4), np.zeros((0, 3)),
                                    np.ones((2, 1, 3)), 7.5])
@pytest.mark.parametrize(("name", "unit", "text"), [("grid", "rad", ""), ("", "", ""),
                                                    ("x", "", "µ, ∞ and ü travel as UTF-8")])
def test_diagnostic_bytes_equal_the_protobuf_library(values, name, unit, text):
    from service.wire import diagnostic_bytes

    arr = None if values is None else np.asarray(values, dtype=float)
    expected = pb.Diagnostic(name=name, unit=unit, text=text)
    if arr is not None:
        expected.values.extend(arr.ravel().tolist())
        if arr.ndim >= 2:
            expected.shape.extend(arr.shape)
    assert diagnostic_bytes(name, unit, arr, text) == expected.SerializeToString()


def test_joint_check_bytes_equal_the_protobuf_library():
    """Every field pattern: an unlimited quantity (limit travels as 0), zero and negative
    zero doubles, an excess, an unbounded quantity, an empty joint name."""
    from service.wire import joint_check_bytes
    from solvers.checks import JointCheck, LimitCheck

    checks = [JointCheck(LimitCheck(2.0, 1.5, 0.25), LimitCheck(np.inf, 3.0, 1.0, True),
                         LimitCheck(10.0, 12.5, -0.0)),
              JointCheck(LimitCheck(0.0, 0.0, 0.0), LimitCheck(4.0, -0.0, 0.0),
                         LimitCheck(np.inf, np.inf, 2.0, True))]
    # every field at its default: the check is still there, empty
    empty = SimpleNamespace(limit=0.0, peak=0.0, ok=False, worst_excess=0.0, time_of_peak=0.0,
                            unbounded=False)
    checks.append(SimpleNamespace(velocity=empty, acceleration=empty, jerk=empty))
    for name in ("j1", "", "épaule", "j" * 200):  # a long name: a two-byte length
        for check in checks:
            expected = pb.JointCheck(joint_name=name)
            for msg, lc in ((expected.velocity, check.velocity),
                            (expected.acceleration, check.acceleration),
                            (expected.jerk, check.jerk)):
                msg.limit = lc.limit if np.isfinite(lc.limit) else 0.0
                msg.peak, msg.ok, msg.worst_excess = lc.peak, lc.ok, lc.worst_excess
                msg.time_of_peak, msg.unbounded = lc.time_of_peak, lc.unbounded
            assert joint_check_bytes(name, check) == expected.SerializeToString()


@pytest.mark.parametrize("n", [0, 1, 127, 128, 300, 16383, 16384, 2**21 - 1, 2**21, 2**32 - 1])
def test_varint_equals_the_protobuf_library(n):
    """Every varint length up to five bytes, at and across each boundary: the protobuf
    library's packed uint32 field of the one value is its tag, length and varint."""
    from service.wire import varint

    raw = pb.Diagnostic(shape=[n]).SerializeToString()
    assert raw == b"\x22" + bytes((len(varint(n)),)) + varint(n)
