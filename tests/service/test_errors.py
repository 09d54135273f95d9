"""Each class of bad input gets its canonical code, a fixed reason and the field path.

Oracle: the request itself (which field was broken, with which value). Every error must be a
``google.rpc.Status`` with exactly one ``ErrorInfo`` (domain isochron.dev, the request id in
its metadata) and, for bad input, a ``BadRequest`` naming the field and the bad value.
"""

from __future__ import annotations

import math

import grpc
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from isochron.v1 import isochron_pb2 as pb
from svc_helpers import call_error, dur, joint_request, random_walk

from solvers.methods import METHODS

INVALID = grpc.StatusCode.INVALID_ARGUMENT
FAILED = grpc.StatusCode.FAILED_PRECONDITION


def base() -> pb.PlanRequest:
    return joint_request(random_walk(5, 3, seed=7), methods=["linear"])


def with_times(req, times):
    for p, t in zip(req.joint_waypoints.points, times, strict=True):
        p.time_from_start.CopyFrom(dur(t))
    return req


def set_pos(i, j, value):
    def edit(req):
        req.joint_waypoints.points[i].positions[j] = value
        return req
    return edit


def edit(fn):
    def apply(req):
        fn(req)
        return req
    return apply


_URDF_NO_ACCEL = """<?xml version="1.0"?>
<robot name="one">
  <link name="base"/><link name="l1"/>
  <joint name="q1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="2"/>
  </joint>
</robot>"""


def _no_accel_urdf(req):
    req.ClearField("limits")
    req.robot.urdf = _URDF_NO_ACCEL
    req.joint_waypoints.CopyFrom(pb.JointWaypoints(
        joint_names=["q1"], points=[pb.JointPoint(positions=[0.0]),
                                    pb.JointPoint(positions=[0.5])]))


def _missing_robot_joint(req, full=False):
    req.ClearField("limits")
    req.robot.name = "planar_2dof"
    names = ["joint1", "joint2"] if full else ["joint1"]
    req.joint_waypoints.CopyFrom(pb.JointWaypoints(
        joint_names=names, points=[pb.JointPoint(positions=[0.0] * len(names))]))


def _out_of_range(req):
    req.ClearField("limits")
    req.robot.name = "planar_2dof"
    req.joint_waypoints.CopyFrom(pb.JointWaypoints(
        joint_names=["joint1", "joint2"], points=[pb.JointPoint(positions=[0.0, 0.0]),
                                                  pb.JointPoint(positions=[0.5, 4.0])]))


CASES = [
    # name, edit, code, reason, field, text in the description
    ("nan_position", set_pos(3, 2, math.nan), INVALID, "INVALID_NUMBER",
     "joint_waypoints.points[3].positions[2]", "nan"),
    ("inf_position", set_pos(1, 0, -math.inf), INVALID, "INVALID_NUMBER",
     "joint_waypoints.points[1].positions[0]", "-inf"),
    ("nan_velocity", edit(lambda r: r.joint_waypoints.points[0].velocities.extend(
        [0.0, math.nan, 0.0])), INVALID, "INVALID_NUMBER",
     "joint_waypoints.points[0].velocities[1]", "nan"),
    ("inf_limit", edit(lambda r: setattr(r.limits[2], "max_velocity", math.inf)), INVALID,
     "INVALID_NUMBER", "limits[2].max_velocity", "inf"),
    ("wrong_joint_count", edit(lambda r: r.joint_waypoints.points[1].positions.pop()), INVALID,
     "JOINT_COUNT_MISMATCH", "joint_waypoints.points[1].positions", "2 positions for 3"),
    ("wrong_velocity_count", edit(lambda r: r.joint_waypoints.points[2].velocities.extend(
        [0.0])), INVALID, "JOINT_COUNT_MISMATCH", "joint_waypoints.points[2].velocities",
     "1 velocities for 3"),
    ("some_interior_velocities_missing", edit(lambda r: r.joint_waypoints.points[1].velocities
        .extend([0.1, 0.2, 0.3])), INVALID, "INVALID_VALUE",
     "joint_waypoints.points[2].velocities", "every interior point"),
    ("duplicate_joint_name", edit(lambda r: r.joint_waypoints.joint_names.__setitem__(2, "j0")),
     INVALID, "DUPLICATE_JOINT", "joint_waypoints.joint_names[2]", "'j0'"),
    ("unknown_joint_in_limits", edit(lambda r: setattr(r.limits[1], "joint_name", "elbow")),
     INVALID, "UNKNOWN_JOINT", "limits[1].joint_name", "'elbow'"),
    ("duplicate_limits", edit(lambda r: setattr(r.limits[1], "joint_name", "j0")), INVALID,
     "DUPLICATE_JOINT", "limits[1].joint_name", "'j0'"),
    ("unknown_robot_joint", edit(lambda r: (r.ClearField("limits"),
                                            setattr(r.robot, "name", "planar_2dof"))),
     INVALID, "UNKNOWN_JOINT", "joint_waypoints.joint_names[0]", "'j0'"),
    ("held_joint_is_planned", edit(lambda r: (_missing_robot_joint(r),
                                              r.robot.held_positions.update({"joint1": 0.1}))),
     INVALID, "INVALID_VALUE", 'robot.held_positions["joint1"]', "planned"),
    ("held_position_out_of_range", edit(lambda r: (_missing_robot_joint(r),
                                                   r.robot.held_positions.update({"joint2": 9.0}))),
     INVALID, "POSITION_OUT_OF_RANGE", 'robot.held_positions["joint2"]', "9.0"),
    ("unknown_tool_frame", edit(lambda r: (r.ClearField("limits"),
                                           r.robot.MergeFrom(pb.RobotSpec(
                                               name="planar_2dof", tool_frame="gripper")),
                                           _missing_robot_joint(r, full=True))),
     INVALID, "UNKNOWN_FRAME", "robot.tool_frame", "'gripper'"),
    ("unknown_motion_type", edit(lambda r: setattr(r, "motion_type", 42)), INVALID,
     "INVALID_VALUE", "motion_type", "42"),
    ("non_increasing_times", lambda r: with_times(r, [0, 1, 1, 2, 3]), INVALID,
     "NON_INCREASING_TIMES", "joint_waypoints.points[2].time_from_start", "1.0 s after 1.0"),
    ("decreasing_times", lambda r: with_times(r, [0, 1, 2, 1.5, 3]), INVALID,
     "NON_INCREASING_TIMES", "joint_waypoints.points[3].time_from_start", "1.5"),
    ("first_time_not_zero", lambda r: with_times(r, [0.5, 1, 2, 3, 4]), INVALID,
     "INVALID_TIME", "joint_waypoints.points[0].time_from_start", "0.5"),
    ("some_times_missing", edit(lambda r: r.joint_waypoints.points[4].time_from_start.CopyFrom(
        dur(4.0))), INVALID, "INVALID_TIME", "joint_waypoints.points[0].time_from_start",
     "every point"),
    ("zero_limit", edit(lambda r: setattr(r.limits[1], "max_acceleration", 0.0)), INVALID,
     "INVALID_LIMIT", "limits[1].max_acceleration", "0.0"),
    ("negative_limit", edit(lambda r: setattr(r.limits[0], "max_jerk", -3.0)), INVALID,
     "INVALID_LIMIT", "limits[0].max_jerk", "-3.0"),
    ("limit_missing_no_robot", edit(lambda r: r.limits.pop()), INVALID, "MISSING_LIMIT",
     "limits", "'j2'"),
    ("acceleration_missing_no_robot", edit(lambda r: r.limits[1].ClearField(
        "max_acceleration")), INVALID, "MISSING_LIMIT", "limits[1].max_acceleration", "'j1'"),
    ("urdf_without_acceleration_limits", edit(_no_accel_urdf), INVALID, "MISSING_LIMIT",
     "limits", "max_acceleration"),
    ("unknown_robot", edit(lambda r: setattr(r.robot, "name", "r2d2")), INVALID,
     "UNKNOWN_ROBOT", "robot.name", "'r2d2'"),
    ("malformed_urdf", edit(lambda r: setattr(r.robot, "urdf", "<robot name='x'><link")),
     INVALID, "MALFORMED_URDF", "robot.urdf", "malformed"),
    ("position_outside_robot_range", edit(_out_of_range), INVALID, "POSITION_OUT_OF_RANGE",
     "joint_waypoints.points[1].positions[1]", "4.0"),
    ("unknown_method", edit(lambda r: r.methods.append("teleport")), INVALID,
     "UNKNOWN_METHOD", "methods[1]", "'teleport'"),
    ("duplicate_method", edit(lambda r: r.methods.append("linear")), INVALID,
     "DUPLICATE_METHOD", "methods[1]", "'linear'"),
    ("unknown_option", edit(lambda r: r.method_options["linear"].values.__setitem__(
        "warp", 1.0)), INVALID, "UNKNOWN_OPTION", 'method_options["linear"].values["warp"]',
     "'warp'"),
    ("options_of_unknown_method", edit(lambda r: r.method_options["nope"].values.__setitem__(
        "x", 1.0)), INVALID, "UNKNOWN_METHOD", 'method_options["nope"]', "'nope'"),
    ("missing_motion", edit(lambda r: r.ClearField("joint_waypoints")), INVALID,
     "MISSING_MOTION", "joint_waypoints", "no motion"),
    ("no_waypoints", edit(lambda r: r.joint_waypoints.ClearField("points")), INVALID,
     "NO_WAYPOINTS", "joint_waypoints.points", "at least one"),
    ("no_joints", edit(lambda r: r.joint_waypoints.ClearField("joint_names")), INVALID,
     "JOINT_COUNT_MISMATCH", "joint_waypoints.joint_names", "at least one"),
    ("negative_sample_period", edit(lambda r: r.sample_period.CopyFrom(dur(-0.004))), INVALID,
     "INVALID_SAMPLE_PERIOD", "sample_period", "-0.004"),
    ("too_many_waypoints", lambda r: joint_request(np.zeros((10_001, 1)), methods=["linear"]),
     INVALID, "REQUEST_TOO_LARGE", "joint_waypoints.points", "10001 waypoints"),
    ("too_many_joints", lambda r: joint_request(np.zeros((2, 65)), methods=["linear"]),
     INVALID, "REQUEST_TOO_LARGE", "joint_waypoints.joint_names", "65 joints"),
    ("cartesian_without_robot", lambda r: pb.PlanRequest(
        cartesian_waypoints=pb.CartesianWaypoints(points=[pb.CartesianPoint()] * 2)),
     INVALID, "MISSING_ROBOT", "robot", "need a robot"),
    ("zero_quaternion", lambda r: pb.PlanRequest(
        robot=pb.RobotSpec(name="planar_2dof"),
        cartesian_waypoints=pb.CartesianWaypoints(points=[
            pb.CartesianPoint(pose=pb.Pose(orientation=pb.Quaternion(w=1))),
            pb.CartesianPoint(pose=pb.Pose(position=pb.Vector3(x=1)))])),
     INVALID, "INVALID_QUATERNION", "cartesian_waypoints.points[1].pose.orientation", "zero"),
    # over the --max-abs-position cap (default 1e4): an automatic solver grid would be huge
    ("huge_position", set_pos(2, 1, 2.2e8), INVALID, "POSITION_OUT_OF_RANGE",
     "joint_waypoints.points[2].positions[1]", "220000000"),
]


@pytest.mark.parametrize(("name", "mutate", "code", "reason", "field", "text"), CASES,
                         ids=[c[0] for c in CASES])
def test_bad_plan_request_gets_code_reason_and_field_path(isochron_stub, name, mutate, code,
                                                          reason, field, text):
    err = call_error(isochron_stub.Plan, mutate(base()), timeout=30)
    assert err.code == code, err
    assert err.reason == reason, err
    assert err.domain == "isochron.dev"
    assert len(err.metadata["request_id"]) >= 16
    fields = [f for f, _ in err.violations]
    assert field in fields, err.violations
    description = dict(err.violations)[field]
    assert text in description, description
    assert field in err.message


def test_several_bad_fields_are_all_reported(isochron_stub):
    req = base()
    req.joint_waypoints.points[1].positions[0] = math.nan
    req.joint_waypoints.points[4].positions[2] = math.inf
    req.limits[0].max_velocity = -1.0
    err = call_error(isochron_stub.Plan, req, timeout=30)
    fields = {f for f, _ in err.violations}
    assert {"joint_waypoints.points[1].positions[0]",
            "joint_waypoints.points[4].positions[2]"} <= fields
    assert err.reason == "INVALID_NUMBER"


def test_grid_points_over_the_cap_are_refused(isochron_stub):
    grid = [(m.name, o.name) for m in METHODS.values() for o in m.options if "grid" in o.name]
    if not grid:
        pytest.skip("no registered method has a grid option")
    method, option = grid[0]
    req = base()
    req.method_options[method].values[option] = 1e7
    err = call_error(isochron_stub.Plan, req, timeout=30)
    assert (err.code, err.reason) == (INVALID, "REQUEST_TOO_LARGE")
    assert f'method_options["{method}"].values["{option}"]' in dict(err.violations)


# --------------------------------------------------------------------------- Sample
def sample(**kw) -> pb.SampleRequest:
    return pb.SampleRequest(plan=base(), **kw)


SAMPLE_CASES = [
    ("missing_method", sample(sample_period=dur(0.01)), INVALID, "MISSING_METHOD", "method"),
    ("unknown_method", sample(method="warp", sample_period=dur(0.01)), INVALID,
     "UNKNOWN_METHOD", "method"),
    ("zero_period", sample(method="linear", sample_period=dur(0.0)), INVALID,
     "INVALID_SAMPLE_PERIOD", "sample_period"),
    ("too_many_samples", sample(method="linear", sample_period=dur(1e-7)), INVALID,
     "TOO_MANY_SAMPLES", "sample_period"),
    ("chunk_too_large", sample(method="linear", sample_period=dur(0.01), chunk_size=10**6),
     INVALID, "REQUEST_TOO_LARGE", "chunk_size"),
    ("bad_plan_field_is_prefixed", pb.SampleRequest(
        plan=set_pos(2, 1, math.nan)(base()), method="linear", sample_period=dur(0.01)),
     INVALID, "INVALID_NUMBER", "plan.joint_waypoints.points[2].positions[1]"),
    ("no_plan", pb.SampleRequest(method="linear"), INVALID, "MISSING_MOTION", "plan"),
]


@pytest.mark.parametrize(("name", "request_", "code", "reason", "field"), SAMPLE_CASES,
                         ids=[c[0] for c in SAMPLE_CASES])
def test_bad_sample_request_gets_code_reason_and_field_path(isochron_stub, name, request_,
                                                            code, reason, field):
    err = call_error(isochron_stub.Sample, request_, timeout=30)
    assert (err.code, err.reason) == (code, reason), err
    assert field in [f for f, _ in err.violations], err.violations


def test_sample_of_a_method_that_does_not_apply_is_failed_precondition(isochron_stub):
    robot_only = [m.name for m in METHODS.values() if m.needs_robot]
    if not robot_only:
        pytest.skip("no registered method needs a robot")
    err = call_error(isochron_stub.Sample, sample(method=robot_only[0],
                                                  sample_period=dur(0.01)), timeout=30)
    assert err.code == FAILED and err.reason == "NOT_APPLICABLE"


# --------------------------------------------------------------------------- fuzz
_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.sampled_from([0.0, -1.0, 1e308, 1e-308]))


@st.composite
def plan_requests(draw):
    dof = draw(st.integers(1, 4))
    names = draw(st.lists(st.sampled_from(["a", "b", "c", "d", "joint1", ""]), min_size=dof,
                          max_size=dof))
    n = draw(st.integers(0, 5))
    points = []
    for _ in range(n):
        k = draw(st.integers(max(dof - 1, 0), dof + 1))
        p = pb.JointPoint(positions=draw(st.lists(_number, min_size=k, max_size=k)))
        if draw(st.booleans()):
            p.time_from_start.CopyFrom(dur(draw(st.floats(-1, 10))))
        points.append(p)
    req = pb.PlanRequest(joint_waypoints=pb.JointWaypoints(joint_names=names, points=points))
    for name in draw(st.lists(st.sampled_from(names + ["zz"]), max_size=dof + 1)):
        lim = pb.JointLimits(joint_name=name)
        for attr in ("max_velocity", "max_acceleration", "max_jerk"):
            if draw(st.booleans()):
                setattr(lim, attr, draw(_number))
        req.limits.append(lim)
    req.methods.extend(draw(st.lists(st.sampled_from(list(METHODS) + ["bogus"]),
                                     max_size=2)))
    if draw(st.booleans()):
        req.robot.name = draw(st.sampled_from(["planar_2dof", "nope"]))
    return req


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(req=plan_requests())
def test_arbitrary_requests_never_crash_hang_or_return_nan(isochron_stub, req):
    try:
        response = isochron_stub.Plan(req, timeout=30)
    except grpc.RpcError as e:
        assert e.code() in (INVALID, FAILED), (e.code(), e.details())
        return
    for r in response.results:
        assert r.status in (pb.METHOD_STATUS_OK, pb.METHOD_STATUS_FAILED,
                            pb.METHOD_STATUS_NOT_APPLICABLE)
        if r.status != pb.METHOD_STATUS_OK:
            assert r.reason
            continue
        coeffs = [c for piece in r.trajectory.pieces for j in piece.joints
                  for c in j.coefficients]
        assert np.all(np.isfinite(coeffs)) and np.all(np.isfinite(r.trajectory.breakpoints))
        for c in r.joint_checks:
            assert all(math.isfinite(x) for x in (c.velocity.peak, c.acceleration.peak,
                                                  c.jerk.peak))


def test_an_error_carries_the_same_request_id_in_metadata_and_error_info(isochron_stub):
    from svc_helpers import rich_error

    with pytest.raises(grpc.RpcError) as info:
        isochron_stub.Plan(pb.PlanRequest(), timeout=10,
                           metadata=(("x-request-id", "plc-3.cycle-9"),))
    assert dict(info.value.initial_metadata())["x-request-id"] == "plc-3.cycle-9"
    assert rich_error(info.value).metadata["request_id"] == "plc-3.cycle-9"


#: the largest google.protobuf.Duration, s (10 000 years; from the protobuf spec)
DURATION_MAX_S = 315_576_000_000


@pytest.mark.parametrize("positions, velocity, acceleration", [
    ([[0.0], [1.0]], 1e-300, 2.0),       # a velocity limit of 1e-300 rad/s
    ([[0.0], [1.0]], 1e-300, 1e-300),    # limits of 1e-300 rad/s, rad/s^2
], ids=["tiny_velocity", "tiny_limits"])
def test_absurd_magnitudes_fail_per_method_never_internal(isochron_stub, positions, velocity,
                                                          acceleration):
    """Oracle: eq. 13's lower bound on the duration, distance / max velocity = 1e300 s, is far
    beyond what a Duration can hold: no limit-respecting trajectory can be answered, yet the
    RPC answers (never INTERNAL), each method OK with finite numbers or a clear reason."""
    distance = abs(positions[1][0] - positions[0][0])
    assert distance / velocity > DURATION_MAX_S
    request = joint_request(positions, velocity=velocity, acceleration=acceleration)
    response = isochron_stub.Plan(request, timeout=120)
    assert response.results
    reasons = set()
    for r in response.results:
        if r.status == pb.METHOD_STATUS_OK:
            seconds = r.duration.seconds + r.duration.nanos * 1e-9
            assert 0 < seconds <= DURATION_MAX_S, r.method
            assert not r.limits_ok, r.method  # shorter than the lower bound: limits broken
            for check in r.joint_checks:
                for q in (check.velocity, check.acceleration, check.jerk):
                    assert not math.isnan(q.peak) and not math.isnan(q.worst_excess)
        else:
            assert r.reason and r.message, r.method
            reasons.add(r.reason)
    assert "TRAJECTORY_OUT_OF_RANGE" in reasons
