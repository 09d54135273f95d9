"""Joint velocity, acceleration and jerk limits: the request's, else the robot model's."""

from __future__ import annotations

import math

import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.errors import shown as _q
from service.validate.fields import Collector, fmt
from solvers.problem import Limits

_LIMIT_FIELDS = ("max_velocity", "max_acceleration", "max_jerk")


def limits_of(bad: Collector, req: pb.PlanRequest, names: list[str], robot,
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
                        f"must be finite, got {fmt(v)}")
            elif v <= 0:
                bad.add(errors.INVALID_LIMIT, f"{prefix}limits[{i}].{attr}",
                        f"must be positive, got {fmt(v)}")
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
