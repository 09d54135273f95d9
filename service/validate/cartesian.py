"""Cartesian waypoints: poses, segment shapes, orientation interpolation, tolerances and
knot placement."""

from __future__ import annotations

import math

import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.config import ServerConfig
from service.validate.fields import Collector, finite, fmt, waypoint_times
from solvers.cartesian.request import CartesianPoint, CartesianRequest

_SHAPE = {
    pb.SEGMENT_SHAPE_UNSPECIFIED: "line",
    pb.SEGMENT_SHAPE_LINE: "line",
    pb.SEGMENT_SHAPE_ARC_THROUGH: "arc_through",
    pb.SEGMENT_SHAPE_ARC_CENTER: "arc_center",
}
_ORIENTATION = {
    pb.ORIENTATION_INTERPOLATION_UNSPECIFIED: "slerp",
    pb.ORIENTATION_INTERPOLATION_SLERP: "slerp",
    pb.ORIENTATION_INTERPOLATION_EULER_ZYZ: "euler_zyz",
    pb.ORIENTATION_INTERPOLATION_MATRIX_DIAGNOSTIC: "matrix_diagnostic",
}
_KNOTS = {
    pb.KNOT_PLACEMENT_UNSPECIFIED: "adaptive",
    pb.KNOT_PLACEMENT_UNIFORM: "uniform",
    pb.KNOT_PLACEMENT_ADAPTIVE: "adaptive",
}


def cartesian_motion(bad: Collector, wp: pb.CartesianWaypoints, robot, tool_frame,
                     req: pb.PlanRequest, prefix: str, config: ServerConfig):
    path = f"{prefix}cartesian_waypoints"
    if robot is None:
        raise errors.invalid(errors.MISSING_ROBOT, f"{prefix}robot",
                             "Cartesian waypoints need a robot (a built-in name or a URDF)")
    n = len(wp.points)
    if n < 2:
        raise errors.invalid(errors.NO_WAYPOINTS, f"{path}.points",
                             f"at least two Cartesian points are needed, got {n}")
    if n > config.max_waypoints:
        raise errors.invalid(errors.REQUEST_TOO_LARGE, f"{path}.points",
                             f"{n} waypoints is over the cap of {config.max_waypoints}")
    times = waypoint_times(bad, wp.points, f"{path}.points")
    points = []
    for i, p in enumerate(wp.points):
        ppath = f"{path}.points[{i}]"
        pos = finite(bad, [p.pose.position.x, p.pose.position.y, p.pose.position.z],
                      f"{ppath}.pose.position")
        o = p.pose.orientation
        quat = finite(bad, [o.x, o.y, o.z, o.w], f"{ppath}.pose.orientation")
        norm = float(np.linalg.norm(quat)) if np.all(np.isfinite(quat)) else 1.0
        if norm < 1e-9:
            bad.add(errors.INVALID_QUATERNION, f"{ppath}.pose.orientation",
                    "zero quaternion (norm 0); give a unit quaternion x y z w")
            norm = 1.0
        shape = _SHAPE.get(p.shape)
        if shape is None:
            bad.add(errors.INVALID_VALUE, f"{ppath}.shape", f"unknown segment shape {p.shape}")
            shape = "line"
        via = center = None
        if shape == "arc_through" and i > 0:
            if not p.HasField("arc_via"):
                bad.add(errors.INVALID_VALUE, f"{ppath}.arc_via",
                        "SEGMENT_SHAPE_ARC_THROUGH needs arc_via")
            via = finite(bad, [p.arc_via.x, p.arc_via.y, p.arc_via.z], f"{ppath}.arc_via")
        if shape == "arc_center" and i > 0:
            if not p.HasField("arc_center"):
                bad.add(errors.INVALID_VALUE, f"{ppath}.arc_center",
                        "SEGMENT_SHAPE_ARC_CENTER needs arc_center")
            center = finite(bad, [p.arc_center.x, p.arc_center.y, p.arc_center.z],
                             f"{ppath}.arc_center")
        points.append(CartesianPoint(
            position=pos, quaternion=quat / norm,
            time=None if times is None else float(times[i]),
            shape=shape, arc_via=via, arc_center=center))
    seed = None
    if len(wp.seed_positions):
        if len(wp.seed_positions) != robot.dof:
            bad.add(errors.JOINT_COUNT_MISMATCH, f"{path}.seed_positions",
                    f"{len(wp.seed_positions)} seed positions for {robot.dof} planning joints "
                    f"({', '.join(robot.joint_names)})")
        else:
            seed = finite(bad, wp.seed_positions, f"{path}.seed_positions")
    tol = req.cartesian_tolerance
    tolerances = []
    for name, value, default in (("position", tol.position, 1e-3),
                                 ("orientation", tol.orientation, 1e-2),
                                 ("timing_position", tol.timing_position, 0.0)):
        tpath = f"{prefix}cartesian_tolerance.{name}"
        if not math.isfinite(value):
            bad.add(errors.INVALID_NUMBER, tpath, f"must be finite, got {fmt(value)}")
        elif value < 0:
            bad.add(errors.INVALID_VALUE, tpath, f"must be positive, got {fmt(value)}")
        tolerances.append(value if value > 0 and math.isfinite(value) else default)
    orientation = _ORIENTATION.get(wp.orientation)
    if orientation is None:
        bad.add(errors.INVALID_VALUE, f"{path}.orientation",
                f"unknown orientation interpolation {wp.orientation}")
    knots = _KNOTS.get(wp.knot_placement)
    if knots is None:
        bad.add(errors.INVALID_VALUE, f"{path}.knot_placement",
                f"unknown knot placement {wp.knot_placement}")
    return CartesianRequest(
        points=tuple(points), orientation=orientation or "slerp",
        knot_placement=knots or "adaptive", position_tolerance=tolerances[0],
        orientation_tolerance=tolerances[1], timing_tolerance=tolerances[2], seed=seed,
        tool_frame=tool_frame)
