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

Here are the entry points (Plan, Sample, DescribeRobot) and what they give; each part of a
request has its module: :mod:`~service.validate.robot` (model, tool frame, planning group),
:mod:`~service.validate.methods` (methods and options), :mod:`~service.validate.joint` and
:mod:`~service.validate.cartesian` (the two kinds of waypoints), :mod:`~service.validate.limits`,
and :mod:`~service.validate.fields` what they share (the violation collector, Durations,
finite numbers, waypoint times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.config import ServerConfig
from service.errors import shown as _q
from service.validate.cartesian import cartesian_motion
from service.validate.fields import Collector, check_duration, duration_s, fmt
from service.validate.joint import joint_motion
from service.validate.limits import limits_of
from service.validate.methods import methods_and_options
from service.validate.robot import planning_group, resolve_robot
from solvers.cartesian.request import CartesianRequest
from solvers.methods import METHODS
from solvers.problem import Limits, MotionType

#: default controller period (PlanRequest.sample_period unset), in s
DEFAULT_SAMPLE_PERIOD_S = 0.004

_MOTION = {
    pb.MOTION_TYPE_UNSPECIFIED: MotionType.COORDINATED,
    pb.MOTION_TYPE_AXIS_BY_AXIS: MotionType.AXIS_BY_AXIS,
    pb.MOTION_TYPE_SIMULTANEOUS: MotionType.SIMULTANEOUS,
    pb.MOTION_TYPE_COORDINATED: MotionType.COORDINATED,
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


def validate_plan(req: pb.PlanRequest, config: ServerConfig, prefix: str = "") -> PlanInput:
    """Check ``req`` completely; raise :class:`ServiceError` (INVALID_ARGUMENT) if bad."""
    motion_kind = req.WhichOneof("motion")
    if motion_kind is None:
        raise errors.invalid(errors.MISSING_MOTION, f"{prefix}joint_waypoints",
                             "the request has no motion: set joint_waypoints or "
                             "cartesian_waypoints")
    robot, tool_frame = resolve_robot(req.robot, prefix)
    bad = Collector()
    methods, options = methods_and_options(bad, req, config, prefix)
    motion = _MOTION.get(req.motion_type)
    if motion is None:
        bad.add(errors.INVALID_VALUE, f"{prefix}motion_type",
                f"unknown motion type {req.motion_type}")
        motion = MotionType.COORDINATED
    sample_period = DEFAULT_SAMPLE_PERIOD_S
    if req.HasField("sample_period"):
        if check_duration(bad, req.sample_period, f"{prefix}sample_period"):
            sample_period = duration_s(req.sample_period)
            if sample_period <= 0:
                bad.add(errors.INVALID_SAMPLE_PERIOD, f"{prefix}sample_period",
                        f"must be positive, got {fmt(sample_period)} s")
    positions = times = velocities = cartesian = None
    pass_through = False
    if motion_kind == "joint_waypoints":
        names, positions, times, velocities, pass_through = joint_motion(
            bad, req.joint_waypoints, robot, config, prefix)
        bad.raise_if_any()
        if robot is not None:
            robot = planning_group(bad, req.robot, robot, names, tool_frame, prefix)
        elif len(req.robot.planning_joints) or len(req.robot.held_positions):
            bad.add(errors.MISSING_ROBOT, f"{prefix}robot",
                    "planning_joints / held_positions given without a robot")
    else:
        if robot is not None:
            robot = planning_group(bad, req.robot, robot, None, tool_frame, prefix)
            bad.raise_if_any()
        names = list(robot.joint_names) if robot is not None else []
        cartesian = cartesian_motion(bad, req.cartesian_waypoints, robot, tool_frame, req,
                                     prefix, config)
    bad.raise_if_any()
    limits = limits_of(bad, req, names, robot, prefix)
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
    bad = Collector()
    if req.HasField("sample_period"):
        period = duration_s(req.sample_period) if check_duration(
            bad, req.sample_period, "sample_period") else 0.0
        if not bad and period <= 0:
            bad.add(errors.INVALID_SAMPLE_PERIOD, "sample_period",
                    f"must be positive, got {fmt(period)} s")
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
    bad = Collector()
    group = planning_group(bad, req.robot, robot, None, tool_frame, "")
    bad.raise_if_any()
    return DescribeInput(robot, tool_frame, group)
