"""Validation of Plan / Sample requests: every bad field becomes a field violation.

The request is checked completely before any solver runs; the result is a
:class:`PlanInput` of plain numpy data, still free of gRPC, that :mod:`service.convert`
turns into a :class:`solvers.problem.Problem`. Each violation names the field path
(``joint_waypoints.points[3].positions[2]``) and the bad value; they become one
``BadRequest`` (see :mod:`service.errors`). Checks: presence of the motion, finite numbers
(no NaN/inf), joint counts, unknown / duplicate / mimic joint names, the planning group and
held positions (the robot's joints a request does not plan are held), strictly increasing
waypoint times starting at 0, finite positive limits (a needed limit missing everywhere is
MISSING_LIMIT naming ``limits[...]``), robot name / URDF / tool frame, method and option
names, and the size caps of :class:`service.config.ServerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import chain

import grpc
import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors, robots
from service.config import ServerConfig
from service.errors import ServiceError, Violation
from solvers.cartesian.request import CartesianPoint, CartesianRequest
from solvers.kinematics.errors import PlanningGroupError, UrdfError
from solvers.methods import METHODS
from solvers.problem import Limits, MotionType

_q = errors.shown  # an echoed client value, cut short

#: default controller period (PlanRequest.sample_period unset), in s
DEFAULT_SAMPLE_PERIOD_S = 0.004
#: at most this many violations are listed in one error
MAX_VIOLATIONS = 50

_MOTION = {
    pb.MOTION_TYPE_UNSPECIFIED: MotionType.COORDINATED,
    pb.MOTION_TYPE_AXIS_BY_AXIS: MotionType.AXIS_BY_AXIS,
    pb.MOTION_TYPE_SIMULTANEOUS: MotionType.SIMULTANEOUS,
    pb.MOTION_TYPE_COORDINATED: MotionType.COORDINATED,
}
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


@dataclass
class PlanInput:
    """A validated PlanRequest, as plain data.

    Attributes
    ----------
    joint_names : tuple of str, length dof (the robot model's order when there is a robot)
    positions : ndarray (n, dof) of joint waypoints in rad, or None for Cartesian requests
    times : ndarray (n,) in s, or None
    velocities : ndarray (n, dof) in rad/s, or None when none are given (or only zero
        start/end velocities). Unset start/end velocities are 0; interior ones are given on
        every interior point or on none (then 0)
    pass_through_given : whether the interior velocities were given (on every interior
        point; with two points, whether any velocity was given)
    limits : Limits, arrays (dof,)
    motion : MotionType
    robot : RobotModel or None
    tool_frame : str or None
    methods : explicit method names, in request order; empty = all that apply
    options : method name -> option name -> value
    cartesian : CartesianRequest or None
    sample_period : s, for the reported sample count
    omit_trajectories : answer without the trajectories
    """

    joint_names: tuple[str, ...]
    limits: Limits
    positions: np.ndarray | None = None
    times: np.ndarray | None = None
    velocities: np.ndarray | None = None
    pass_through_given: bool = False
    motion: MotionType = MotionType.COORDINATED
    robot: object = None
    tool_frame: str | None = None
    methods: list[str] = field(default_factory=list)
    options: dict[str, dict[str, float]] = field(default_factory=dict)
    cartesian: CartesianRequest | None = None
    sample_period: float = DEFAULT_SAMPLE_PERIOD_S
    omit_trajectories: bool = False


class _Collector:
    """Gathers violations; raises them together."""

    def __init__(self) -> None:
        self.items: list[Violation] = []

    def add(self, reason: str, path: str, description: str) -> None:
        if len(self.items) < MAX_VIOLATIONS:
            self.items.append(Violation(path, description, reason))

    def raise_if_any(self) -> None:
        if self.items:
            raise errors.from_violations(self.items)

    def __bool__(self) -> bool:
        return bool(self.items)


def _fmt(value: float) -> str:
    return repr(float(value))


def duration_s(d) -> float:
    """A google.protobuf.Duration in s."""
    return d.seconds + d.nanos * 1e-9


def _check_duration(bad: _Collector, d, path: str) -> bool:
    ok = abs(d.nanos) < 1_000_000_000 and not (
        (d.seconds > 0 and d.nanos < 0) or (d.seconds < 0 and d.nanos > 0))
    if not ok:
        bad.add(errors.INVALID_TIME, path,
                f"malformed Duration (seconds={d.seconds}, nanos={d.nanos})")
    return ok


def _finite(bad: _Collector, values, path: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        for k in np.flatnonzero(~np.isfinite(arr)):
            bad.add(errors.INVALID_NUMBER, f"{path}[{k}]",
                    f"must be a finite number, got {_fmt(arr[k])}")
    return arr


# --------------------------------------------------------------------------- robot
def resolve_robot(spec: pb.RobotSpec, prefix: str = ""):
    """The RobotModel named by ``spec`` (None when no robot is given) and its tool frame."""
    source = spec.WhichOneof("source")
    if source is None:
        if spec.tool_frame:
            raise errors.invalid(errors.MISSING_ROBOT, f"{prefix}robot.tool_frame",
                                 f"tool frame {_q(spec.tool_frame)} given without a robot")
        return None, None
    if source == "name":
        available = robots.builtin()
        robot = available.get(spec.name)
        if robot is None:
            names = ", ".join(sorted(available)) or "none"
            raise errors.invalid(errors.UNKNOWN_ROBOT, f"{prefix}robot.name",
                                 f"unknown robot {_q(spec.name)} (built-in robots: {names})")
    else:
        if not spec.urdf.strip():
            raise errors.invalid(errors.MALFORMED_URDF, f"{prefix}robot.urdf",
                                 "empty URDF document")
        try:
            robot = robots.from_urdf(spec.urdf)
        except UrdfError as err:
            raise errors.invalid(errors.MALFORMED_URDF, f"{prefix}robot.urdf",
                                 f"malformed URDF: {errors.clip(err, 200)}") from err
        except NotImplementedError as err:
            raise ServiceError(grpc.StatusCode.UNIMPLEMENTED, errors.UNAVAILABLE_FEATURE,
                               "URDF models are not available in this build") from err
    tool_frame = spec.tool_frame or getattr(robot, "tool_frame", None)
    frames = getattr(robot, "frames", None)
    if spec.tool_frame and frames is not None and spec.tool_frame not in frames:
        raise errors.invalid(errors.UNKNOWN_FRAME, f"{prefix}robot.tool_frame",
                             f"unknown frame {_q(spec.tool_frame)} of robot "
                             f"{_q(getattr(robot, 'name', ''))}")
    return robot, tool_frame


# --------------------------------------------------------------------------- methods
def _methods(bad: _Collector, req: pb.PlanRequest, config: ServerConfig,
             prefix: str) -> tuple[list[str], dict[str, dict[str, float]]]:
    names: list[str] = []
    seen: set[str] = set()
    known = ", ".join(METHODS)
    for i, name in enumerate(req.methods):
        path = f"{prefix}methods[{i}]"
        if name not in METHODS:
            bad.add(errors.UNKNOWN_METHOD, path, f"unknown method {_q(name)} (known: {known})")
        elif name in seen:
            bad.add(errors.DUPLICATE_METHOD, path, f"method {_q(name)} is listed twice")
        else:
            seen.add(name)
            names.append(name)
    options: dict[str, dict[str, float]] = {}
    for method_name in sorted(req.method_options):
        path = f'{prefix}method_options["{errors.clip(method_name, errors.MAX_SHOWN)}"]'
        method = METHODS.get(method_name)
        if method is None:
            bad.add(errors.UNKNOWN_METHOD, path,
                    f"options for unknown method {_q(method_name)} (known: {known})")
            continue
        allowed = {o.name for o in method.options}
        values = {}
        for option_name, value in sorted(req.method_options[method_name].values.items()):
            opath = f'{path}.values["{errors.clip(option_name, errors.MAX_SHOWN)}"]'
            if option_name not in allowed:
                listed = ", ".join(sorted(allowed)) or "none"
                bad.add(errors.UNKNOWN_OPTION, opath,
                        f"unknown option {_q(option_name)} of method {_q(method_name)} "
                        f"(its options: {listed})")
            elif not math.isfinite(value):
                bad.add(errors.INVALID_NUMBER, opath, f"must be finite, got {_fmt(value)}")
            elif (problem := _option_domain(method.options, option_name, value)):
                bad.add(errors.INVALID_OPTION, opath, problem)
            elif "grid" in option_name and value > config.max_grid_points:
                bad.add(errors.REQUEST_TOO_LARGE, opath,
                        f"{_fmt(value)} grid points is over the cap of "
                        f"{config.max_grid_points}")
            else:
                values[option_name] = float(value)
        options[method_name] = values
    return names, options


def _option_domain(options, name: str, value: float) -> str:
    """What is wrong with ``value`` for option ``name``, read from the option's metadata
    (empty when nothing): a count (``*_points``, ``steps``) is a whole number >= 0; an
    option with a unit and a positive default (a tolerance, a step) is positive."""
    option = next(o for o in options if o.name == name)
    if name.endswith("points") or name.endswith("steps"):
        if value < 0 or value != math.floor(value):
            return f"a count: must be a whole number >= 0, got {_fmt(value)}"
    elif option.unit and option.default > 0 and value <= 0:
        return f"must be positive ({option.unit}), got {_fmt(value)}"
    return ""


# --------------------------------------------------------------------------- joints
def _joint_order(bad: _Collector, names: list[str], robot, path: str) -> None:
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if not name:
            bad.add(errors.UNKNOWN_JOINT, f"{path}[{i}]", "empty joint name")
        elif name in seen:
            bad.add(errors.DUPLICATE_JOINT, f"{path}[{i}]",
                    f"joint {_q(name)} is listed twice (also at index {seen[name]})")
        else:
            seen[name] = i
    if robot is not None:
        model = list(robot.joint_names)
        mimic = {m.name: m.leader for m in getattr(robot, "mimic_joints", ())}
        for i, name in enumerate(names):
            if name in mimic:
                bad.add(errors.MIMIC_JOINT, f"{path}[{i}]",
                        f"joint {_q(name)} is a mimic joint: it follows {_q(mimic[name])} and is "
                        "never planned on its own (plan its leader)")
            elif name and name not in model:
                bad.add(errors.UNKNOWN_JOINT, f"{path}[{i}]",
                        f"robot {_q(getattr(robot, 'name', ''))} has no joint "
                        f"{_q(name)} "
                        f"(its joints: {errors.clip(', '.join(model), 200)})")
        # the robot's joints not named here are held (RobotSpec.held_positions)


def _times(bad: _Collector, points, prefix: str) -> np.ndarray | None:
    has = [p.HasField("time_from_start") for p in points]
    if not any(has):
        return None
    if not all(has):
        i = has.index(False)
        bad.add(errors.INVALID_TIME, f"{prefix}[{i}].time_from_start",
                "either every point has a time_from_start or none has; this one has none")
        return None
    times = np.empty(len(points))
    for i, p in enumerate(points):
        path = f"{prefix}[{i}].time_from_start"
        if not _check_duration(bad, p.time_from_start, path):
            return None
        times[i] = duration_s(p.time_from_start)
    if times[0] != 0.0:
        bad.add(errors.INVALID_TIME, f"{prefix}[0].time_from_start",
                f"the first waypoint must be at 0 s, got {_fmt(times[0])} s")
    for i in np.flatnonzero(np.diff(times) <= 0.0):
        bad.add(errors.NON_INCREASING_TIMES, f"{prefix}[{i + 1}].time_from_start",
                f"times must be strictly increasing: {_fmt(times[i + 1])} s after "
                f"{_fmt(times[i])} s")
    return times


def _joint_points(bad: _Collector, points, dof: int, path: str):
    """The waypoints' positions (n, dof), velocities (NaN where a point gives none) and
    whether any point gives velocities. A request whose rows all have ``dof`` finite values
    is read in one pass; otherwise every row is read and each bad one reported with its
    path."""
    n = len(points)
    given = [i for i, p in enumerate(points) if len(p.velocities)]
    if all(len(p.positions) == dof for p in points) and all(
            len(points[i].velocities) == dof for i in given):
        positions = np.fromiter(chain.from_iterable(p.positions for p in points), float,
                                n * dof).reshape(n, dof)
        rows = np.fromiter(chain.from_iterable(points[i].velocities for i in given), float,
                           len(given) * dof).reshape(len(given), dof)
        if np.isfinite(positions).all() and np.isfinite(rows).all():
            velocities = np.full((n, dof), np.nan)
            velocities[given] = rows
            return positions, velocities, bool(given)
    positions = np.zeros((n, dof))
    velocities = np.full((n, dof), np.nan)
    any_velocity = False
    for i, p in enumerate(points):
        ppath = f"{path}.points[{i}]"
        if len(p.positions) != dof:
            bad.add(errors.JOINT_COUNT_MISMATCH, f"{ppath}.positions",
                    f"{len(p.positions)} positions for {dof} joints")
        else:
            positions[i] = _finite(bad, p.positions, f"{ppath}.positions")
        if len(p.velocities):
            any_velocity = True
            if len(p.velocities) != dof:
                bad.add(errors.JOINT_COUNT_MISMATCH, f"{ppath}.velocities",
                        f"{len(p.velocities)} velocities for {dof} joints")
            else:
                velocities[i] = _finite(bad, p.velocities, f"{ppath}.velocities")
    return positions, velocities, any_velocity


def _joint_motion(bad: _Collector, wp: pb.JointWaypoints, robot, config: ServerConfig,
                  prefix: str):
    path = f"{prefix}joint_waypoints"
    names = list(wp.joint_names)
    dof = len(names)
    if dof == 0:
        raise errors.invalid(errors.JOINT_COUNT_MISMATCH, f"{path}.joint_names",
                             "at least one joint name is needed")
    if dof > config.max_joints:
        raise errors.invalid(errors.REQUEST_TOO_LARGE, f"{path}.joint_names",
                             f"{dof} joints is over the cap of {config.max_joints}")
    n = len(wp.points)
    if n == 0:
        raise errors.invalid(errors.NO_WAYPOINTS, f"{path}.points",
                             "at least one waypoint is needed")
    if n > config.max_waypoints:
        raise errors.invalid(errors.REQUEST_TOO_LARGE, f"{path}.points",
                             f"{n} waypoints is over the cap of {config.max_waypoints}")
    _joint_order(bad, names, robot, f"{path}.joint_names")
    positions, velocities, any_velocity = _joint_points(bad, wp.points, dof, path)
    times = _times(bad, wp.points, f"{path}.points")
    # non-finite values are INVALID_NUMBER already: reported once
    magnitude = np.abs(positions)
    huge = [] if magnitude.max() <= config.max_abs_position else np.argwhere(
        np.isfinite(positions) & (magnitude > config.max_abs_position))
    for i, k in huge[:5]:
        bad.add(errors.POSITION_OUT_OF_RANGE, f"{path}.points[{i}].positions[{k}]",
                f"|{_fmt(positions[i, k])}| is over the cap of {_fmt(config.max_abs_position)} "
                "(rad or m)")
    if robot is not None and not bad:
        model = {j.name: j for j in robot.joints}
        for k, name in enumerate(names):
            j = model[name]
            lo, hi = float(j.lower), float(j.upper)
            col = positions[:, k]
            outside = np.flatnonzero((col < lo - 1e-12) | (col > hi + 1e-12))
            for i in outside[:5]:
                bad.add(errors.POSITION_OUT_OF_RANGE,
                        f"{path}.points[{i}].positions[{k}]",
                        f"{_fmt(col[i])} is outside joint {_q(name)}'s range "
                        f"[{_fmt(lo)}, {_fmt(hi)}]")
    vel = None
    pass_through = False
    if any_velocity:
        given = [len(p.velocities) > 0 for p in wp.points]
        interior = given[1:-1]
        pass_through = all(interior) if interior else any(given)
        if any(interior) and not all(interior):
            i = 1 + interior.index(False)
            bad.add(errors.INVALID_VALUE, f"{path}.points[{i}].velocities",
                    "pass-through velocities: give them on every interior point or on none "
                    "(the first and last may be given alone)")
        vel = np.where(np.isnan(velocities), 0.0, velocities)
        if not np.any(vel) and not pass_through:
            vel = None  # zero start/end velocities only: the same as none given
    return names, positions, times, vel, pass_through


# --------------------------------------------------------------------------- planning group
_GROUP_REASON = {"unknown": errors.UNKNOWN_JOINT, "mimic": errors.MIMIC_JOINT,
                 "duplicate": errors.DUPLICATE_JOINT, "planned": errors.INVALID_VALUE,
                 "range": errors.POSITION_OUT_OF_RANGE, "empty": errors.INVALID_VALUE}


def _planning_group(bad: _Collector, spec: pb.RobotSpec, robot, names: list[str] | None,
                    tool_frame, prefix: str):
    """The model of the request's planning group (``robot`` itself when nothing is held).

    ``names``: the joint waypoints' joint names (they are the planning joints), or None for
    Cartesian motion (``spec.planning_joints``, default the tool frame's chain)."""
    path = f"{prefix}robot"
    given = list(spec.planning_joints)
    if names is not None:
        if given and sorted(given) != sorted(names):
            bad.add(errors.INVALID_VALUE, f"{path}.planning_joints",
                    "with joint waypoints the planning joints are their joint_names: leave "
                    "planning_joints empty or give the same joints "
                    f"(got {errors.clip(', '.join(given), 200)})")
            return robot
        planning = list(names)
    else:
        chain = set(robot.chain_joints(tool_frame))
        # default: the tool frame's chain, less the joints the request holds
        planning = given or [n for n in robot.joint_names
                             if n in chain and n not in spec.held_positions]
        if not planning:
            bad.add(errors.INVALID_VALUE, f"{path}.tool_frame",
                    f"no movable joint moves tool frame {_q(tool_frame)} of robot "
                    f"{_q(robot.name)}")
            return robot
        if given and not chain & set(given) and all(n in robot.joint_names for n in given):
            bad.add(errors.INVALID_VALUE, f"{path}.planning_joints",
                    f"none of the planning joints {errors.clip(', '.join(given), 200)} "
                    "moves tool frame "
                    f"{_q(tool_frame)} (its chain: {', '.join(sorted(chain)) or 'none'})")
            return robot
    held = {}
    for name, value in sorted(spec.held_positions.items()):
        if not math.isfinite(value):
            bad.add(errors.INVALID_NUMBER, f'{path}.held_positions["{name}"]',
                    f"must be a finite number, got {_fmt(value)}")
        held[name] = float(value)
    if bad:
        return robot
    try:
        return robot.planning_group(planning, held, tool_frame)
    except PlanningGroupError as err:
        if err.field == "held_positions":
            where = f'{path}.held_positions["{err.joint}"]'
        elif names is not None:
            where = f"{prefix}joint_waypoints.joint_names"
        else:
            where = f"{path}.planning_joints"
            if err.joint in given:
                where += f"[{given.index(err.joint)}]"
        bad.add(_GROUP_REASON.get(err.kind, errors.INVALID_VALUE), where, str(err))
        return robot


# --------------------------------------------------------------------------- Cartesian
def _cartesian_motion(bad: _Collector, wp: pb.CartesianWaypoints, robot, tool_frame,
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
    times = _times(bad, wp.points, f"{path}.points")
    points = []
    for i, p in enumerate(wp.points):
        ppath = f"{path}.points[{i}]"
        pos = _finite(bad, [p.pose.position.x, p.pose.position.y, p.pose.position.z],
                      f"{ppath}.pose.position")
        o = p.pose.orientation
        quat = _finite(bad, [o.x, o.y, o.z, o.w], f"{ppath}.pose.orientation")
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
            via = _finite(bad, [p.arc_via.x, p.arc_via.y, p.arc_via.z], f"{ppath}.arc_via")
        if shape == "arc_center" and i > 0:
            if not p.HasField("arc_center"):
                bad.add(errors.INVALID_VALUE, f"{ppath}.arc_center",
                        "SEGMENT_SHAPE_ARC_CENTER needs arc_center")
            center = _finite(bad, [p.arc_center.x, p.arc_center.y, p.arc_center.z],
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
            seed = _finite(bad, wp.seed_positions, f"{path}.seed_positions")
    tol = req.cartesian_tolerance
    tolerances = []
    for name, value, default in (("position", tol.position, 1e-3),
                                 ("orientation", tol.orientation, 1e-2),
                                 ("timing_position", tol.timing_position, 0.0)):
        tpath = f"{prefix}cartesian_tolerance.{name}"
        if not math.isfinite(value):
            bad.add(errors.INVALID_NUMBER, tpath, f"must be finite, got {_fmt(value)}")
        elif value < 0:
            bad.add(errors.INVALID_VALUE, tpath, f"must be positive, got {_fmt(value)}")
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


# --------------------------------------------------------------------------- limits
_LIMIT_FIELDS = ("max_velocity", "max_acceleration", "max_jerk")


def _limits(bad: _Collector, req: pb.PlanRequest, names: list[str], robot,
            prefix: str) -> Limits:
    dof = len(names)
    index = {n: k for k, n in enumerate(names)}
    values = [[math.nan] * dof for _ in _LIMIT_FIELDS]  # velocity, acceleration, jerk rows
    listed_at: dict[str, int] = {}
    if robot is not None:
        model = {j.name: j for j in robot.joints}
        for k, name in enumerate(names):
            j = model.get(name)
            if j is not None:
                for row, attr in enumerate(_LIMIT_FIELDS):
                    v = float(getattr(j, attr))
                    if math.isfinite(v) and v > 0:
                        values[row][k] = v
    for i, lim in enumerate(req.limits):
        k = index.get(lim.joint_name)
        if k is None:
            bad.add(errors.UNKNOWN_JOINT, f"{prefix}limits[{i}].joint_name",
                    f"no joint {_q(lim.joint_name)} in this request "
                    f"(joints: {errors.clip(', '.join(names), 200)})")
            continue
        if lim.joint_name in listed_at:
            bad.add(errors.DUPLICATE_JOINT, f"{prefix}limits[{i}].joint_name",
                    f"limits for joint {_q(lim.joint_name)} given twice (also at "
                    f"limits[{listed_at[lim.joint_name]}])")
            continue
        listed_at[lim.joint_name] = i
        for row, attr in enumerate(_LIMIT_FIELDS):
            if not lim.HasField(attr):
                continue
            v = getattr(lim, attr)
            if not math.isfinite(v):
                bad.add(errors.INVALID_NUMBER, f"{prefix}limits[{i}].{attr}",
                        f"must be finite, got {_fmt(v)}")
            elif v <= 0:
                bad.add(errors.INVALID_LIMIT, f"{prefix}limits[{i}].{attr}",
                        f"must be positive, got {_fmt(v)}")
            else:
                values[row][k] = v
    if not bad:
        for k, name in enumerate(names):
            for row, attr in ((0, "max_velocity"), (1, "max_acceleration")):
                if math.isnan(values[row][k]):
                    i = listed_at.get(name)
                    path = f"{prefix}limits" if i is None else f"{prefix}limits[{i}].{attr}"
                    where = ("no robot model gives it" if robot is None
                             else f"robot {_q(getattr(robot, 'name', ''))} has none")
                    bad.add(errors.MISSING_LIMIT, path,
                            f"joint {_q(name)} needs {attr}: none given and {where}")
    jerk = [math.inf if math.isnan(v) else v for v in values[2]]  # jerk: unlimited if none
    return Limits(np.array(values[0]), np.array(values[1]), np.array(jerk))


# --------------------------------------------------------------------------- entry points
def validate_plan(req: pb.PlanRequest, config: ServerConfig, prefix: str = "") -> PlanInput:
    """Check ``req`` completely; raise :class:`ServiceError` (INVALID_ARGUMENT) if bad."""
    motion_kind = req.WhichOneof("motion")
    if motion_kind is None:
        raise errors.invalid(errors.MISSING_MOTION, f"{prefix}joint_waypoints",
                             "the request has no motion: set joint_waypoints or "
                             "cartesian_waypoints")
    robot, tool_frame = resolve_robot(req.robot, prefix)
    bad = _Collector()
    methods, options = _methods(bad, req, config, prefix)
    motion = _MOTION.get(req.motion_type)
    if motion is None:
        bad.add(errors.INVALID_VALUE, f"{prefix}motion_type",
                f"unknown motion type {req.motion_type}")
        motion = MotionType.COORDINATED
    sample_period = DEFAULT_SAMPLE_PERIOD_S
    if req.HasField("sample_period"):
        if _check_duration(bad, req.sample_period, f"{prefix}sample_period"):
            sample_period = duration_s(req.sample_period)
            if sample_period <= 0:
                bad.add(errors.INVALID_SAMPLE_PERIOD, f"{prefix}sample_period",
                        f"must be positive, got {_fmt(sample_period)} s")
    positions = times = velocities = cartesian = None
    pass_through = False
    if motion_kind == "joint_waypoints":
        names, positions, times, velocities, pass_through = _joint_motion(
            bad, req.joint_waypoints, robot, config, prefix)
        bad.raise_if_any()
        if robot is not None:
            robot = _planning_group(bad, req.robot, robot, names, tool_frame, prefix)
        elif len(req.robot.planning_joints) or len(req.robot.held_positions):
            bad.add(errors.MISSING_ROBOT, f"{prefix}robot",
                    "planning_joints / held_positions given without a robot")
    else:
        if robot is not None:
            robot = _planning_group(bad, req.robot, robot, None, tool_frame, prefix)
            bad.raise_if_any()
        names = list(robot.joint_names) if robot is not None else []
        cartesian = _cartesian_motion(bad, req.cartesian_waypoints, robot, tool_frame, req,
                                      prefix, config)
    bad.raise_if_any()
    limits = _limits(bad, req, names, robot, prefix)
    bad.raise_if_any()
    if robot is not None and positions is not None:
        # Solvers see the joints in the robot model's order (the response says so).
        order = [names.index(n) for n in robot.joint_names]
        if order != list(range(len(names))):
            positions = positions[:, order]
            velocities = None if velocities is None else velocities[:, order]
            limits = Limits(limits.max_velocity[order], limits.max_acceleration[order],
                            limits.max_jerk[order])
            names = list(robot.joint_names)
    return PlanInput(
        joint_names=tuple(names), limits=limits, positions=positions, times=times,
        velocities=velocities, pass_through_given=pass_through, motion=motion, robot=robot,
        tool_frame=tool_frame, methods=methods, options=options, cartesian=cartesian,
        sample_period=sample_period, omit_trajectories=req.omit_trajectories)


@dataclass
class SampleInput:
    plan: PlanInput
    method: str
    period: float  # s
    chunk_size: int


#: points per streamed chunk when the request gives none
DEFAULT_CHUNK_SIZE = 1000
#: a streamed chunk stays below this many bytes (the client's default limit is 4 MiB)
MAX_CHUNK_BYTES = 3 * 1024 * 1024


def max_chunk_points(dof: int, config: ServerConfig) -> int:
    """The largest chunk_size whose messages stay under :data:`MAX_CHUNK_BYTES`."""
    per_point = 3 * dof * 8 + 3 * 4 + 24  # doubles, repeated-field tags, time_from_start
    return int(max(1, min(config.max_chunk_size, MAX_CHUNK_BYTES // per_point)))


def validate_sample(req: pb.SampleRequest, config: ServerConfig) -> SampleInput:
    """Check a SampleRequest of the re-solving form; the plan's fields under ``plan.``."""
    if req.HasField("trajectory"):
        raise errors.invalid(errors.INVALID_VALUE, "trajectory",
                             "give either plan and method or trajectory, not both")
    if not req.HasField("plan"):
        raise errors.invalid(errors.MISSING_MOTION, "plan",
                             "the request has no plan (nor trajectory)")
    plan_input = validate_plan(req.plan, config, prefix="plan.")
    if not req.method:
        raise errors.invalid(errors.MISSING_METHOD, "method",
                             f"name the method to sample (one of: {', '.join(METHODS)})")
    if req.method not in METHODS:
        raise errors.invalid(errors.UNKNOWN_METHOD, "method",
                             f"unknown method {_q(req.method)} (known: {', '.join(METHODS)})")
    period, chunk = sample_period_and_chunk(req, plan_input.sample_period,
                                            len(plan_input.joint_names), config)
    return SampleInput(plan_input, req.method, period, chunk)


def sample_period_and_chunk(req: pb.SampleRequest, default_period: float, dof: int,
                            config: ServerConfig) -> tuple[float, int]:
    """The sample period (s) and points per chunk of a SampleRequest, checked."""
    bad = _Collector()
    if req.HasField("sample_period"):
        period = duration_s(req.sample_period) if _check_duration(
            bad, req.sample_period, "sample_period") else 0.0
        if not bad and period <= 0:
            bad.add(errors.INVALID_SAMPLE_PERIOD, "sample_period",
                    f"must be positive, got {_fmt(period)} s")
    else:
        period = default_period
    chunk = int(req.chunk_size) or DEFAULT_CHUNK_SIZE
    cap = max_chunk_points(dof, config)
    if chunk > cap:
        bad.add(errors.REQUEST_TOO_LARGE, "chunk_size",
                f"{chunk} points per chunk is over the cap of {cap} for {dof} joints")
    bad.raise_if_any()
    return period, chunk


def sample_count(duration: float, period: float) -> int:
    """Number of samples ``Trajectory.sample_times(period)`` yields for ``duration``."""
    n = math.floor(duration / period + 1e-9)
    regular_end = n * period
    return n + 1 + (1 if duration - regular_end > period * 1e-6 else 0)


# --------------------------------------------------------------------------- DescribeRobot
@dataclass
class DescribeInput:
    """A validated DescribeRobotRequest: the robot, its tool frame and planning group."""

    robot: object  # the whole robot's RobotModel
    tool_frame: str
    group: object  # the RobotModel of the planning group for Cartesian motion of tool_frame


def validate_describe(req: pb.DescribeRobotRequest) -> DescribeInput:
    """Check a DescribeRobotRequest (fields under ``robot.``) like a Cartesian Plan's robot."""
    robot, tool_frame = resolve_robot(req.robot)
    if robot is None:
        raise errors.invalid(errors.MISSING_ROBOT, "robot",
                             "name a robot: a built-in name or a URDF document")
    bad = _Collector()
    group = _planning_group(bad, req.robot, robot, None, tool_frame, "")
    bad.raise_if_any()
    return DescribeInput(robot, tool_frame, group)
