"""Joint waypoints: joint names, positions, velocities and times."""

from __future__ import annotations

from itertools import chain

import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.config import ServerConfig
from service.errors import shown as _q
from service.validate.fields import Collector, finite, fmt, waypoint_times


def _joint_order(bad: Collector, names: list[str], robot, path: str) -> None:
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


def _joint_points(bad: Collector, points, dof: int, path: str):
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
            positions[i] = finite(bad, p.positions, f"{ppath}.positions")
        if len(p.velocities):
            any_velocity = True
            if len(p.velocities) != dof:
                bad.add(errors.JOINT_COUNT_MISMATCH, f"{ppath}.velocities",
                        f"{len(p.velocities)} velocities for {dof} joints")
            else:
                velocities[i] = finite(bad, p.velocities, f"{ppath}.velocities")
    return positions, velocities, any_velocity


def _count(n: int, cap: int, path: str, what: str, none_reason: str, none_text: str) -> int:
    """``n`` items at ``path``: none is ``none_reason``, over ``cap`` REQUEST_TOO_LARGE."""
    if n == 0:
        raise errors.invalid(none_reason, path, none_text)
    if n > cap:
        raise errors.invalid(errors.REQUEST_TOO_LARGE, path,
                             f"{n} {what} is over the cap of {cap}")
    return n


def joint_motion(bad: Collector, wp: pb.JointWaypoints, robot, config: ServerConfig,
                 prefix: str):
    path = f"{prefix}joint_waypoints"
    names = list(wp.joint_names)
    dof = _count(len(names), config.max_joints, f"{path}.joint_names", "joints",
                 errors.JOINT_COUNT_MISMATCH, "at least one joint name is needed")
    _count(len(wp.points), config.max_waypoints, f"{path}.points", "waypoints",
           errors.NO_WAYPOINTS, "at least one waypoint is needed")
    _joint_order(bad, names, robot, f"{path}.joint_names")
    positions, velocities, any_velocity = _joint_points(bad, wp.points, dof, path)
    times = waypoint_times(bad, wp.points, f"{path}.points")
    # non-finite values are INVALID_NUMBER already: reported once
    magnitude = np.abs(positions)
    huge = [] if magnitude.max() <= config.max_abs_position else np.argwhere(
        np.isfinite(positions) & (magnitude > config.max_abs_position))
    for i, k in huge[:5]:
        bad.add(errors.POSITION_OUT_OF_RANGE, f"{path}.points[{i}].positions[{k}]",
                f"|{fmt(positions[i, k])}| is over the cap of {fmt(config.max_abs_position)} "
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
                        f"{fmt(col[i])} is outside joint {_q(name)}'s range "
                        f"[{fmt(lo)}, {fmt(hi)}]")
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
