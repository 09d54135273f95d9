"""Readable request specs (Python dicts, YAML files) to ``isochron.v1.PlanRequest``.

A spec maps one to one onto the ``PlanRequest`` message, with SI units and plain lists::

    robot: planar_2dof                 # or {name: ..., tool_frame: ...}, {urdf: TEXT},
                                       #    {urdf_file: PATH (relative to the YAML file)}
    joint_waypoints:                   # either this ...
      joint_names: [shoulder, elbow]
      points:
        - {positions: [0.0, 0.0]}                          # rad (or m)
        - {positions: [1.0, 0.5], velocities: [0, 0], time: 2.0}   # rad/s, s
    cartesian_waypoints:               # ... or this
      orientation: slerp               # slerp | euler_zyz | matrix_diagnostic
      knot_placement: adaptive         # uniform | adaptive
      seed_positions: [0.3, 1.2]       # rad, near the wanted IK branch
      points:
        - {position: [0.5, 0.2, 0.0], orientation: [0, 0, 0, 1]}   # m, quaternion x y z w
        - {position: [0.3, 0.6, 0.0], rpy: [0, 0, 1.57], shape: line, time: 1.5}
        - {position: [0.1, 0.6, 0.0], shape: arc_through, via: [0.2, 0.65, 0.0]}
        - {position: [0.1, 0.4, 0.0], shape: arc_center, center: [0.1, 0.5, 0.0]}
    limits:                            # per joint; unset = the robot model's value
      shoulder: {max_velocity: 1.0, max_acceleration: 2.0, max_jerk: 20.0}
    methods: [linear, cubic_spline]    # default: all that apply
    method_options: {parabolic_blend: {blend_time: 0.2}}
    motion_type: coordinated           # axis_by_axis | simultaneous | coordinated
    cartesian_tolerance: {position: 1.0e-3, orientation: 1.0e-2}   # m, rad
    sample_period: 0.004               # s
    omit_trajectories: false           # true: checks only (large answers; use sample)

``rpy`` is roll-pitch-yaw in rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (the ROS convention).
Numpy shorthands for scripts: ``joint_names``, ``positions`` (shape (n, dof)), ``times``
(shape (n,)) and ``velocities`` (shape (n, dof)) at the top level make the joint waypoints;
``limits`` may also be ``{max_velocity: [...], max_acceleration: [...], max_jerk: [...]}``
with one value per joint (or one for all joints).

Only the shape of the spec is checked here (unknown keys, wrong types); the values (NaN,
non-increasing times, limits) are the service's to validate, so its errors come back with
their field paths.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from isochron.v1 import isochron_pb2 as pb

from isochron_client.errors import RequestError

_TOP_KEYS = {
    "robot", "joint_waypoints", "cartesian_waypoints", "limits", "methods", "method_options",
    "motion_type", "cartesian_tolerance", "sample_period", "omit_trajectories",
    # numpy shorthands for the joint waypoints
    "joint_names", "positions", "times", "velocities",
    # free text, ignored
    "description", "name",
}
_LIMIT_KEYS = ("max_velocity", "max_acceleration", "max_jerk")


def load_request(path: str | Path) -> pb.PlanRequest:
    """Read a YAML request file into a ``PlanRequest``.

    A ``robot: {urdf_file: PATH}`` is read relative to the file's directory.
    """
    path = Path(path)
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise RequestError("", f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(spec, Mapping):
        raise RequestError("", f"{path}: a request file must be a mapping")
    return build_plan_request(spec, base_dir=path.parent)


def build_plan_request(spec: Mapping[str, Any] | pb.PlanRequest | None = None,
                       base_dir: str | Path | None = None, **fields: Any) -> pb.PlanRequest:
    """A ``PlanRequest`` from a spec mapping (see the module docstring) and keyword fields.

    ``spec`` may already be a ``PlanRequest`` (returned as a copy). Keyword fields override
    the spec's keys (a given field replaces the old one whole, e.g. ``methods``, ``limits``).
    """
    if isinstance(spec, pb.PlanRequest):
        request = pb.PlanRequest()
        request.CopyFrom(spec)
        if fields:
            names = list(spec.joint_waypoints.joint_names)
            extra = _build(dict(fields), base_dir, names)
            for descriptor, _value in extra.ListFields():  # each given field replaces the old
                request.ClearField(descriptor.name)
            request.MergeFrom(extra)
        return request
    merged: dict[str, Any] = dict(spec or {})
    merged.update(fields)
    return _build(merged, base_dir, [])


def _build(merged: dict[str, Any], base_dir: str | Path | None,
           default_names: Sequence[str]) -> pb.PlanRequest:
    unknown = sorted(set(merged) - _TOP_KEYS)
    if unknown:
        raise RequestError(unknown[0], f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    request = pb.PlanRequest()

    if merged.get("robot") is not None:
        _robot(merged["robot"], request.robot, base)

    shorthand = [k for k in ("joint_names", "positions", "times", "velocities")
                 if merged.get(k) is not None]
    joints = merged.get("joint_waypoints")
    cart = merged.get("cartesian_waypoints")
    if shorthand:
        if joints is not None or cart is not None:
            raise RequestError(shorthand[0], "give either joint_waypoints, cartesian_waypoints "
                                             "or the positions/times shorthand, not several")
        joints = {k: merged[k] for k in shorthand}
    if joints is not None and cart is not None:
        raise RequestError("cartesian_waypoints", "give joint_waypoints or cartesian_waypoints, "
                                                  "not both")
    names: list[str] = []
    if joints is not None:
        names = _joint_waypoints(joints, request.joint_waypoints)
    elif cart is not None:
        _cartesian_waypoints(cart, request.cartesian_waypoints)

    if merged.get("limits") is not None:
        _limits(merged["limits"], request, names or list(default_names))
    if merged.get("methods") is not None:
        methods = merged["methods"]
        if isinstance(methods, str):
            methods = [m.strip() for m in methods.split(",") if m.strip()]
        request.methods.extend(_str_list(methods, "methods"))
    if merged.get("method_options") is not None:
        options = _mapping(merged["method_options"], "method_options")
        for method, values in options.items():
            values = _mapping(values, f"method_options.{method}")
            target = request.method_options[str(method)].values
            for key, value in values.items():
                target[str(key)] = _float(value, f"method_options.{method}.{key}")
    if merged.get("motion_type") is not None:
        request.motion_type = _enum(pb.MotionType, "MOTION_TYPE_", merged["motion_type"],
                                    "motion_type")
    if merged.get("cartesian_tolerance") is not None:
        tol = _mapping(merged["cartesian_tolerance"], "cartesian_tolerance")
        _check_keys(tol, {"position", "orientation", "timing_position"},
                    "cartesian_tolerance")
        for key in ("position", "orientation", "timing_position"):  # m, rad, m
            if key in tol:
                setattr(request.cartesian_tolerance, key,
                        _float(tol[key], f"cartesian_tolerance.{key}"))
    if merged.get("sample_period") is not None:
        set_duration(request.sample_period, _float(merged["sample_period"], "sample_period"),
                     "sample_period")
    if merged.get("omit_trajectories") is not None:
        request.omit_trajectories = bool(merged["omit_trajectories"])
    return request


# ---------------------------------------------------------------------- pieces
def _robot(robot: Any, target: pb.RobotSpec, base: Path) -> None:
    if isinstance(robot, str):
        target.name = robot
        return
    robot = _mapping(robot, "robot")
    _check_keys(robot, {"name", "urdf", "urdf_file", "tool_frame"}, "robot")
    sources = [k for k in ("name", "urdf", "urdf_file") if robot.get(k) is not None]
    if len(sources) > 1:
        raise RequestError("robot", "give one of name, urdf, urdf_file")
    if "name" in sources:
        target.name = str(robot["name"])
    elif "urdf" in sources:
        target.urdf = str(robot["urdf"])
    elif "urdf_file" in sources:
        path = Path(str(robot["urdf_file"]))
        if not path.is_absolute():
            path = base / path
        try:
            target.urdf = path.read_text()
        except OSError as exc:
            raise RequestError("robot.urdf_file", f"cannot read {path}: {exc}") from exc
    if robot.get("tool_frame") is not None:
        target.tool_frame = str(robot["tool_frame"])


def _joint_waypoints(spec: Any, target: pb.JointWaypoints) -> list[str]:
    spec = _mapping(spec, "joint_waypoints")
    _check_keys(spec, {"joint_names", "points", "positions", "times", "velocities"},
                "joint_waypoints")
    names = _str_list(spec.get("joint_names") or [], "joint_waypoints.joint_names")
    target.joint_names.extend(names)
    if spec.get("points") is not None and spec.get("positions") is not None:
        raise RequestError("joint_waypoints.points", "give points or positions, not both")
    if spec.get("positions") is not None:
        positions = _matrix(spec["positions"], "joint_waypoints.positions")
        times = spec.get("times")
        velocities = spec.get("velocities")
        if times is not None:
            times = np.asarray(times, dtype=float).reshape(-1)
            if times.shape[0] != positions.shape[0]:
                raise RequestError("joint_waypoints.times",
                                   f"{times.shape[0]} times for {positions.shape[0]} points")
        if velocities is not None:
            velocities = _matrix(velocities, "joint_waypoints.velocities")
            if velocities.shape[0] != positions.shape[0]:
                raise RequestError("joint_waypoints.velocities",
                                   f"{velocities.shape[0]} rows for {positions.shape[0]} points")
        for i, row in enumerate(positions):
            point = target.points.add()
            point.positions.extend(float(x) for x in row)
            if velocities is not None:
                point.velocities.extend(float(x) for x in velocities[i])
            if times is not None:
                set_duration(point.time_from_start, float(times[i]),
                             f"joint_waypoints.times[{i}]")
        return names
    for key in ("times", "velocities"):
        if spec.get(key) is not None:
            raise RequestError(f"joint_waypoints.{key}", "only with positions (shorthand)")
    points = spec.get("points") or []
    if not isinstance(points, Sequence) or isinstance(points, str):
        raise RequestError("joint_waypoints.points", "must be a list")
    for i, p in enumerate(points):
        where = f"joint_waypoints.points[{i}]"
        point = target.points.add()
        if isinstance(p, Mapping):
            _check_keys(p, {"positions", "velocities", "time", "time_from_start"}, where)
            point.positions.extend(_float_list(p.get("positions", []), f"{where}.positions"))
            if p.get("velocities") is not None:
                point.velocities.extend(_float_list(p["velocities"], f"{where}.velocities"))
            time = p.get("time", p.get("time_from_start"))
            if time is not None:
                set_duration(point.time_from_start, _float(time, f"{where}.time"), f"{where}.time")
        else:  # a bare list of positions
            point.positions.extend(_float_list(p, f"{where}"))
    return names


def _cartesian_waypoints(spec: Any, target: pb.CartesianWaypoints) -> None:
    spec = _mapping(spec, "cartesian_waypoints")
    _check_keys(spec, {"points", "orientation", "knot_placement", "seed_positions"},
                "cartesian_waypoints")
    if spec.get("orientation") is not None:
        target.orientation = _enum(pb.OrientationInterpolation, "ORIENTATION_INTERPOLATION_",
                                   spec["orientation"], "cartesian_waypoints.orientation")
    if spec.get("knot_placement") is not None:
        target.knot_placement = _enum(pb.KnotPlacement, "KNOT_PLACEMENT_",
                                      spec["knot_placement"], "cartesian_waypoints.knot_placement")
    if spec.get("seed_positions") is not None:
        target.seed_positions.extend(_float_list(spec["seed_positions"],
                                                 "cartesian_waypoints.seed_positions"))
    points = spec.get("points") or []
    if not isinstance(points, Sequence) or isinstance(points, str):
        raise RequestError("cartesian_waypoints.points", "must be a list")
    for i, p in enumerate(points):
        where = f"cartesian_waypoints.points[{i}]"
        p = _mapping(p, where)
        _check_keys(p, {"position", "orientation", "rpy", "shape", "via", "center", "time",
                        "time_from_start"}, where)
        point = target.points.add()
        if p.get("position") is None:
            raise RequestError(f"{where}.position", "required")
        _vector(p["position"], point.pose.position, f"{where}.position")
        if p.get("orientation") is not None and p.get("rpy") is not None:
            raise RequestError(f"{where}.rpy", "give orientation (quaternion) or rpy, not both")
        if p.get("orientation") is not None:
            q = _float_list(p["orientation"], f"{where}.orientation")
            if len(q) != 4:
                raise RequestError(f"{where}.orientation", "a quaternion is [x, y, z, w]")
            point.pose.orientation.x, point.pose.orientation.y = q[0], q[1]
            point.pose.orientation.z, point.pose.orientation.w = q[2], q[3]
        elif p.get("rpy") is not None:
            rpy = _float_list(p["rpy"], f"{where}.rpy")
            if len(rpy) != 3:
                raise RequestError(f"{where}.rpy", "rpy is [roll, pitch, yaw] in rad")
            x, y, z, w = quaternion_from_rpy(*rpy)
            point.pose.orientation.x, point.pose.orientation.y = x, y
            point.pose.orientation.z, point.pose.orientation.w = z, w
        if p.get("shape") is not None:
            point.shape = _enum(pb.SegmentShape, "SEGMENT_SHAPE_", p["shape"], f"{where}.shape")
        if p.get("via") is not None:
            _vector(p["via"], point.arc_via, f"{where}.via")
        if p.get("center") is not None:
            _vector(p["center"], point.arc_center, f"{where}.center")
        time = p.get("time", p.get("time_from_start"))
        if time is not None:
            set_duration(point.time_from_start, _float(time, f"{where}.time"), f"{where}.time")


def _limits(spec: Any, request: pb.PlanRequest, names: Sequence[str]) -> None:
    if isinstance(spec, Mapping) and spec and set(spec) <= set(_LIMIT_KEYS):
        # {max_velocity: [...] or scalar, ...}: one value per joint, in joint-name order.
        if not names:
            raise RequestError("limits", "per-quantity limit arrays need joint_names")
        columns = {}
        for key, value in spec.items():
            if value is None:
                continue
            try:
                arr = np.asarray(value, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise RequestError(f"limits.{key}", "must be numbers") from None
            if arr.size == 1:
                arr = np.full(len(names), arr[0])
            if arr.size != len(names):
                raise RequestError(f"limits.{key}", f"{arr.size} values for {len(names)} joints")
            columns[key] = arr
        for j, name in enumerate(names):
            limit = request.limits.add(joint_name=name)
            for key, arr in columns.items():
                setattr(limit, key, float(arr[j]))
        return
    if isinstance(spec, Mapping):
        items = [(str(name), values, f"limits.{name}") for name, values in spec.items()]
    elif isinstance(spec, Sequence) and not isinstance(spec, str):
        items = []
        for i, entry in enumerate(spec):
            entry = _mapping(entry, f"limits[{i}]")
            if "joint_name" not in entry:
                raise RequestError(f"limits[{i}].joint_name", "required")
            rest = {k: v for k, v in entry.items() if k != "joint_name"}
            items.append((str(entry["joint_name"]), rest, f"limits[{i}]"))
    else:
        raise RequestError("limits", "a mapping joint -> {max_velocity, ...} or a list")
    for name, values, where in items:
        values = _mapping(values, where)
        _check_keys(values, set(_LIMIT_KEYS), where)
        limit = request.limits.add(joint_name=name)
        for key in _LIMIT_KEYS:
            if values.get(key) is not None:
                setattr(limit, key, _float(values[key], f"{where}.{key}"))


# ---------------------------------------------------------------------- helpers
def set_duration(target, seconds: float, where: str = "") -> None:
    """Set a ``google.protobuf.Duration`` from seconds (rounded to the nanosecond)."""
    if not math.isfinite(seconds):
        raise RequestError(where, f"a time must be finite, got {seconds}")
    target.FromNanoseconds(round(seconds * 1e9))


def duration_seconds(message) -> float:
    """Seconds of a ``google.protobuf.Duration``."""
    return message.seconds + message.nanos * 1e-9


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """Unit quaternion (x, y, z, w) of ``R = Rz(yaw) Ry(pitch) Rx(roll)``, angles in rad."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def _enum(enum, prefix: str, value: Any, where: str) -> int:
    if isinstance(value, bool):
        raise RequestError(where, f"not a valid value: {value!r}")
    if isinstance(value, int):
        return value
    text = str(value).strip().upper().replace("-", "_").replace(" ", "_")
    if not text.startswith(prefix):
        text = prefix + text
    try:
        return enum.Value(text)
    except ValueError:
        options = [n[len(prefix):].lower() for n in enum.keys() if not n.endswith("UNSPECIFIED")]
        raise RequestError(where, f"{value!r} is not one of {', '.join(options)}") from None


def _check_keys(spec: Mapping, allowed: set[str], where: str) -> None:
    unknown = sorted(str(k) for k in set(spec) - allowed)
    if unknown:
        raise RequestError(f"{where}.{unknown[0]}",
                           f"unknown key (known: {', '.join(sorted(allowed))})")


def _mapping(value: Any, where: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise RequestError(where, f"must be a mapping, got {type(value).__name__}")
    return value


def _float(value: Any, where: str) -> float:
    if isinstance(value, bool) or value is None:
        raise RequestError(where, f"must be a number, got {value!r}")
    try:
        return float(value)  # also accepts YAML 1.1's "1e-3" strings
    except (TypeError, ValueError):
        raise RequestError(where, f"must be a number, got {value!r}") from None


def _float_list(value: Any, where: str) -> list[float]:
    if isinstance(value, np.ndarray):
        value = value.reshape(-1).tolist()
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise RequestError(where, f"must be a list of numbers, got {value!r}")
    return [_float(v, f"{where}[{i}]") for i, v in enumerate(value)]


def _str_list(value: Any, where: str) -> list[str]:
    if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
        raise RequestError(where, f"must be a list of names, got {value!r}")
    return [str(v) for v in value]


def _matrix(value: Any, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RequestError(where, "must be a (points, joints) array of numbers") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise RequestError(where, f"must have shape (points, joints), got {arr.shape}")
    return arr


def _vector(value: Any, target: pb.Vector3, where: str) -> None:
    v = _float_list(value, where)
    if len(v) == 2:
        v = [*v, 0.0]  # planar shorthand: z = 0
    if len(v) != 3:
        raise RequestError(where, "a point is [x, y, z] in m")
    target.x, target.y, target.z = v
