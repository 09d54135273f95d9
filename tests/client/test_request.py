"""YAML / dict request specs to PlanRequest (no server).

Oracles: scipy's rotation conversions for ``rpy``; the proto fields written by hand for the
mapping; every file in examples/ must load.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from isochron.v1 import isochron_pb2 as pb
from isochron_client import RequestError, build_plan_request, load_request
from isochron_client.request import quaternion_from_rpy
from scipy.spatial.transform import Rotation

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.3, -0.7, 2.9), (np.pi, 0.1, -1.2)])
def test_rpy_is_extrinsic_xyz_as_in_ros(rpy):
    # R = Rz(yaw) Ry(pitch) Rx(roll) == scipy's extrinsic "xyz".
    expected = Rotation.from_euler("xyz", rpy).as_quat()  # x y z w
    got = np.array(quaternion_from_rpy(*rpy))
    assert min(np.abs(got - expected).max(), np.abs(got + expected).max()) < 1e-12


def test_joint_spec_maps_onto_the_proto_fields():
    request = build_plan_request({
        "robot": "ur5",
        "joint_waypoints": {"joint_names": ["a", "b"], "points": [
            {"positions": [0, 1], "time": 0},
            {"positions": [2, 3], "velocities": [0.5, 0], "time": 1.5}]},
        "limits": {"a": {"max_velocity": 2, "max_jerk": "1e2"}},
        "methods": "linear, toppra",
        "method_options": {"toppra": {"grid_points": 200}},
        "motion_type": "axis_by_axis",
        "sample_period": 0.002,
    })
    expected = pb.PlanRequest(
        robot=pb.RobotSpec(name="ur5"),
        joint_waypoints=pb.JointWaypoints(joint_names=["a", "b"], points=[
            pb.JointPoint(positions=[0, 1]), pb.JointPoint(positions=[2, 3],
                                                           velocities=[0.5, 0])]),
        limits=[pb.JointLimits(joint_name="a", max_velocity=2.0, max_jerk=100.0)],
        methods=["linear", "toppra"],
        motion_type=pb.MOTION_TYPE_AXIS_BY_AXIS,
    )
    expected.joint_waypoints.points[0].time_from_start.FromNanoseconds(0)
    expected.joint_waypoints.points[1].time_from_start.FromNanoseconds(1_500_000_000)
    expected.method_options["toppra"].values["grid_points"] = 200.0
    expected.sample_period.FromNanoseconds(2_000_000)
    assert request == expected
    assert not request.limits[0].HasField("max_acceleration")  # unset stays unset


def test_numpy_shorthand_equals_the_spelled_out_spec():
    q = np.array([[0.0, 1.0], [2.0, 3.0], [1.0, 1.0]])
    short = build_plan_request(joint_names=["a", "b"], positions=q, times=np.array([0, 1, 2.5]),
                               limits={"max_velocity": [1.0, 2.0], "max_acceleration": 3.0})
    long = build_plan_request({
        "joint_waypoints": {"joint_names": ["a", "b"], "points": [
            {"positions": [0, 1], "time": 0}, {"positions": [2, 3], "time": 1},
            {"positions": [1, 1], "time": 2.5}]},
        "limits": {"a": {"max_velocity": 1.0, "max_acceleration": 3.0},
                   "b": {"max_velocity": 2.0, "max_acceleration": 3.0}},
    })
    assert short == long


def test_cartesian_spec_with_arcs_and_rpy():
    request = build_plan_request({"robot": {"name": "scara", "tool_frame": "tool0"},
                                  "cartesian_waypoints": {
        "orientation": "euler_zyz", "knot_placement": "uniform", "points": [
            {"position": [0.5, 0, 0.25], "orientation": [0, 0, 0, 1]},
            {"position": [0.2, 0, 0.25], "rpy": [0, 0, 1.0], "shape": "arc_through",
             "via": [0.35, 0.15, 0.25], "time": 2},
            {"position": [0.2, 0.2], "shape": "ARC_CENTER", "center": [0.2, 0.1, 0.25]}]}})
    cw = request.cartesian_waypoints
    assert cw.orientation == pb.ORIENTATION_INTERPOLATION_EULER_ZYZ
    assert cw.knot_placement == pb.KNOT_PLACEMENT_UNIFORM
    assert [p.shape for p in cw.points] == [0, pb.SEGMENT_SHAPE_ARC_THROUGH,
                                            pb.SEGMENT_SHAPE_ARC_CENTER]
    assert cw.points[1].arc_via.y == 0.15 and cw.points[2].arc_center.y == 0.1
    assert cw.points[2].pose.position.z == 0.0  # planar shorthand [x, y]
    assert not cw.points[2].pose.HasField("orientation")  # not invented
    q = cw.points[1].pose.orientation
    assert (q.z, q.w) == pytest.approx((np.sin(0.5), np.cos(0.5)), abs=1e-15)
    assert request.robot.tool_frame == "tool0"


@pytest.mark.parametrize("spec, path", [
    ({"robt": "ur5"}, "robt"),
    ({"joint_waypoints": {"points": [{"position": [0]}]}}, "joint_waypoints.points[0].position"),
    ({"motion_type": "diagonal"}, "motion_type"),
    ({"cartesian_waypoints": {"points": [{"position": [0, 0, 0], "shape": "spiral"}]}},
     "cartesian_waypoints.points[0].shape"),
    ({"limits": {"a": {"max_velocity": "fast"}}}, "limits.a.max_velocity"),
    ({"joint_waypoints": {"points": []}, "cartesian_waypoints": {"points": []}},
     "cartesian_waypoints"),
])
def test_malformed_specs_name_the_offending_key(spec, path):
    with pytest.raises(RequestError) as info:
        build_plan_request(spec)
    assert info.value.path == path


def test_values_are_left_for_the_service_to_validate():
    # NaN is passed through untouched: the service answers it with its field path.
    request = build_plan_request(joint_names=["a"], positions=[[0.0], [float("nan")]])
    assert np.isnan(request.joint_waypoints.points[1].positions[0])


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.name)
def test_every_example_file_loads(path):
    request = load_request(path)
    assert request.WhichOneof("motion") in ("joint_waypoints", "cartesian_waypoints")


def test_json_example_for_grpcurl_is_the_yaml_example():
    from google.protobuf import json_format

    parsed = json_format.Parse((EXAMPLES / "point_to_point.json").read_text(), pb.PlanRequest())
    assert parsed == load_request(EXAMPLES / "point_to_point.yaml")


def test_keyword_fields_replace_those_of_a_plan_request():
    base = build_plan_request(joint_names=["a", "b"], positions=[[0, 0], [1, 1]],
                              methods=["linear"], limits={"a": {"max_velocity": 1.0}})
    changed = build_plan_request(base, methods=["toppra", "ruckig"],
                                 limits={"max_velocity": 2.0}, motion_type="simultaneous")
    assert list(changed.methods) == ["toppra", "ruckig"]
    assert [(lim.joint_name, lim.max_velocity) for lim in changed.limits] == [("a", 2.0),
                                                                               ("b", 2.0)]
    assert changed.joint_waypoints == base.joint_waypoints
    assert changed.motion_type == pb.MOTION_TYPE_SIMULTANEOUS
    assert list(base.methods) == ["linear"]  # the original is untouched


def test_omit_trajectories_maps_onto_the_request_flag():
    spec = {"joint_names": ["a"], "positions": [[0.0], [1.0]], "omit_trajectories": True}
    assert build_plan_request(spec).omit_trajectories is True
    assert build_plan_request({**spec, "omit_trajectories": False}).omit_trajectories is False


def test_cartesian_tolerance_maps_path_and_timing_bounds_onto_the_proto_fields():
    request = build_plan_request({
        "robot": "planar_2dof",
        "cartesian_waypoints": {"points": [{"position": [1.2, 0.4]}, {"position": [0.4, 1.2]}]},
        "cartesian_tolerance": {"position": 1e-4, "orientation": 2e-3,
                                "timing_position": 5e-4},
    })
    tol = request.cartesian_tolerance
    assert (tol.position, tol.orientation, tol.timing_position) == (1e-4, 2e-3, 5e-4)
    with pytest.raises(RequestError, match="timing"):
        build_plan_request({"robot": "planar_2dof", "cartesian_waypoints": {"points": [
            {"position": [1.2, 0.4]}, {"position": [0.4, 1.2]}]},
            "cartesian_tolerance": {"timing": 1e-3}})
