"""Planning groups: which joints move, where the others are held.

A planning group is a subset of a robot's independent joints; every other joint is held at
a given position (default: its neutral position, 0 moved inside its limits) and mimic joints
follow their leader, planned or held. :meth:`solvers.kinematics.robot.RobotModel.planning_group`
builds the group's model from what :func:`resolve_group` checks here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from solvers.kinematics.errors import PlanningGroupError


@dataclass(frozen=True)
class HeldJoint:
    """A joint that does not move in a planning group, at ``position`` (rad or m).

    ``leader``: for a mimic joint, the joint it follows ("" otherwise)."""

    name: str
    position: float
    leader: str = ""


def neutral_position(joint) -> float:
    """0 moved inside the joint's limits (rad or m)."""
    return float(min(max(0.0, joint.lower), joint.upper))


def resolve_group(robot_name: str, model_joints, mimic_joints, joints: Sequence[str],
                  held: Mapping[str, float] | None) -> tuple[list[int], np.ndarray]:
    """(columns of the planning joints, sorted; every independent joint's value with the held
    ones) of a planning group.

    Raises :class:`PlanningGroupError` naming the joint, the field and the kind of error.
    """
    index = {j.name: k for k, j in enumerate(model_joints)}
    mimic = {m.name: m for m in mimic_joints}
    cols = []
    for name in joints:
        if name in mimic:
            raise PlanningGroupError(
                f"joint {name!r} is a mimic joint: it follows {mimic[name].leader!r} and "
                "is never planned on its own; plan its leader", name, "planning_joints",
                "mimic")
        if name not in index:
            raise PlanningGroupError(
                f"robot {robot_name!r} has no joint {name!r} (its joints: "
                f"{', '.join(index)})", name, "planning_joints", "unknown")
        if index[name] in cols:
            raise PlanningGroupError(f"joint {name!r} is listed twice", name,
                                     "planning_joints", "duplicate")
        cols.append(index[name])
    if not cols:
        raise PlanningGroupError("a planning group needs at least one joint", "",
                                 "planning_joints", "empty")
    cols.sort()
    held = dict(held or {})
    base = np.array([neutral_position(j) for j in model_joints])
    for name, value in sorted(held.items()):
        if name in mimic:
            raise PlanningGroupError(
                f"joint {name!r} is a mimic joint: it follows {mimic[name].leader!r}; give "
                "the leader's position instead", name, "held_positions", "mimic")
        k = index.get(name)
        if k is None:
            raise PlanningGroupError(f"robot {robot_name!r} has no joint {name!r}", name,
                                     "held_positions", "unknown")
        if k in cols:
            raise PlanningGroupError(f"joint {name!r} is planned, so it cannot be held",
                                     name, "held_positions", "planned")
        j = model_joints[k]
        v = float(value)
        if not math.isfinite(v) or not j.lower - 1e-12 <= v <= j.upper + 1e-12:
            raise PlanningGroupError(
                f"held position {v!r} of joint {name!r} is outside its range "
                f"[{j.lower!r}, {j.upper!r}]", name, "held_positions", "range")
        base[k] = v
    return cols, base


def held_joints(model_joints, mimic_joints, cols: list[int],
                base: np.ndarray) -> tuple[HeldJoint, ...]:
    """The held joints of a group (model order), then the mimic joints of held leaders."""
    planned = set(cols)
    out = [HeldJoint(j.name, float(base[k]))
           for k, j in enumerate(model_joints) if k not in planned]
    index = {j.name: k for k, j in enumerate(model_joints)}
    for m in mimic_joints:
        k = index[m.leader]
        if k not in planned:
            out.append(HeldJoint(m.name, m.multiplier * float(base[k]) + m.offset, m.leader))
    return tuple(out)
