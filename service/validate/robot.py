"""The robot of a request: its model (a built-in name or a URDF document), tool frame and
planning group (the joints a request does not plan are held)."""

from __future__ import annotations

import math

import grpc
from isochron.v1 import isochron_pb2 as pb

from service import errors, robots
from service.errors import ServiceError
from service.errors import shown as _q
from service.validate.fields import Collector, fmt
from solvers.kinematics.errors import PlanningGroupError, UrdfError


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


_GROUP_REASON = {"unknown": errors.UNKNOWN_JOINT, "mimic": errors.MIMIC_JOINT,
                 "duplicate": errors.DUPLICATE_JOINT, "planned": errors.INVALID_VALUE,
                 "range": errors.POSITION_OUT_OF_RANGE, "empty": errors.INVALID_VALUE}


def planning_group(bad: Collector, spec: pb.RobotSpec, robot, names: list[str] | None,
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
                    f"must be a finite number, got {fmt(value)}")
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
