"""Translation between the v1 proto and the solvers' plain data.

- :func:`build_problem`: a validated :class:`service.validate.PlanInput` -> a
  :class:`solvers.problem.Problem` (Cartesian requests through ``solvers.cartesian.prepare``).
- :func:`encode_result` / :func:`encode_result_bytes`: a :class:`solvers.plan.MethodResult`
  -> ``MethodResult`` proto or its wire bytes: the trajectory exactly (piece breakpoints,
  polynomial coefficients lowest order first, harmonic term; its bytes from
  :mod:`service.wire`), its duration, the dense limit checks, continuity, pass-through,
  Cartesian deviation, the method's diagnostics (matrices row-major with their shape) and the
  solve time; :func:`encode_plan_response` a PlanResponse from those bytes and
  :func:`encode_plan_diagnostics`.
- :func:`encode_robot`, :func:`encode_method`: ListRobots / ListMethods entries.

No checks happen here beyond what validation already did; nothing is clipped or rounded
except times to the nanosecond of ``google.protobuf.Duration``.
"""

from __future__ import annotations

import dataclasses
import functools

import grpc
import numpy as np
from google.protobuf import duration_pb2
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.errors import ServiceError, Violation
from service.validate import PlanInput, sample_count
from service.wire import (
    diagnostic_bytes,
    duration_bytes,
    encode_trajectory_bytes,
    field,
    joint_check_bytes,
    number_field,
    string_field,
    varint,
)
from solvers import plan as solver_plan
from solvers.cartesian import reference as cartesian_reference
from solvers.methods import METHODS, Method
from solvers.problem import Deadline, Diagnostic, Problem, SolverError
from solvers.trajectory import Trajectory

_STATUS = {
    "OK": pb.METHOD_STATUS_OK,
    "FAILED": pb.METHOD_STATUS_FAILED,
    "NOT_APPLICABLE": pb.METHOD_STATUS_NOT_APPLICABLE,
}
_CONTINUITY = {
    "DISCONTINUOUS": pb.CONTINUITY_DISCONTINUOUS,
    "C0": pb.CONTINUITY_C0,
    "C1": pb.CONTINUITY_C1,
    "C2": pb.CONTINUITY_C2,
}


def duration(seconds: float) -> duration_pb2.Duration:
    """A Duration from s, rounded to the nanosecond."""
    d = duration_pb2.Duration()
    d.FromNanoseconds(round(float(seconds) * 1e9))
    return d


# --------------------------------------------------------------------------- Problem
def build_problem(inp: PlanInput, deadline: Deadline) -> tuple[Problem, list[Diagnostic]]:
    """The Problem of a validated request, and the request's shared diagnostics."""
    held = held_diagnostics(inp.robot)
    if inp.cartesian is None:
        problem = Problem(
            joint_names=inp.joint_names, positions=inp.positions, limits=inp.limits,
            times=inp.times, velocities=inp.velocities,
            pass_through_given=inp.pass_through_given, motion=inp.motion, robot=inp.robot,
            deadline=deadline)
        return problem, held
    try:
        problem, shared = cartesian_reference.prepare(inp.robot, inp.cartesian, inp.limits,
                                                    inp.motion, deadline)
    except SolverError as err:
        raise ServiceError(grpc.StatusCode.FAILED_PRECONDITION, err.reason, err.message,
                           [Violation(_cartesian_field(err), err.message,
                                      err.reason)]) from err
    except NotImplementedError as err:
        raise ServiceError(grpc.StatusCode.UNIMPLEMENTED, errors.UNAVAILABLE_FEATURE,
                           "Cartesian planning is not available in this build") from err
    return problem, list(shared) + held


def held_diagnostics(robot) -> list[Diagnostic]:
    """One ``held_joint`` diagnostic per joint outside the planning group: text = the joint's
    name, values = [its position] in rad (or m); mimic joints held with their leader too."""
    out = []
    for h in getattr(robot, "held_joints", lambda: ())():
        kind = next((j.kind for j in robot.model_joints if j.name == h.name), "")
        if not kind:
            kind = next((m.kind for m in robot.mimic_joints if m.name == h.name), "")
        out.append(Diagnostic("held_joint", [h.position], "m" if kind == "prismatic" else "rad",
                              h.name))
    return out


def _cartesian_field(err: SolverError) -> str:
    """Field path of a Cartesian SolverError: its ``field``, else the requested point its
    ``index`` names (the path builder, the path IK and the knot IK set it), else the whole
    point list. The message text is never parsed: inner messages number dense path samples,
    not requested points."""
    if err.field:
        return str(err.field)
    base = "cartesian_waypoints.points"
    if isinstance(err.index, int | np.integer) and err.index >= 0:
        return f"{base}[{int(err.index)}]"
    return base


def select_methods(inp: PlanInput, problem: Problem) -> list[str]:
    """The methods to run: those asked for, else every registered one that applies and is
    not run only on request."""
    if inp.methods:
        return list(inp.methods)
    return [name for name, m in METHODS.items()
            if not m.on_request and solver_plan.applicable(m, problem) is None]


# --------------------------------------------------------------------------- results
def encode_trajectory(traj: Trajectory) -> pb.PiecewiseTrajectory:
    """The exact parametric form: breakpoints, per piece one Polynomial per joint."""
    out = pb.PiecewiseTrajectory()
    out.MergeFromString(encode_trajectory_bytes(traj))
    return out


def _diagnostic_parts(d: Diagnostic) -> tuple[np.ndarray | None, str]:
    """A diagnostic's values as an array (None when they are not numbers) and its text
    (with the values spelled out when they are not numbers)."""
    try:
        return np.asarray(d.values, dtype=float), d.text or ""
    except (TypeError, ValueError):
        return None, (d.text + " " if d.text else "") + str(d.values)


def encode_diagnostic(d: Diagnostic) -> pb.Diagnostic:
    """Values flattened row-major; ``shape`` set for matrices (ndim >= 2)."""
    return pb.Diagnostic.FromString(encode_diagnostic_bytes(d))


def encode_diagnostic_bytes(d: Diagnostic) -> bytes:
    """Wire bytes of :func:`encode_diagnostic`'s Diagnostic."""
    values, text = _diagnostic_parts(d)
    return diagnostic_bytes(d.name, d.unit or "", values, text)


#: the largest google.protobuf.Duration (10 000 years), s
MAX_DURATION_S = 315_576_000_000.0


def representable(result: solver_plan.MethodResult) -> solver_plan.MethodResult:
    """``result``, or -- when its trajectory cannot travel (a duration beyond
    :data:`MAX_DURATION_S`) -- that method's FAILED result ``TRAJECTORY_OUT_OF_RANGE`` saying
    why. The other methods' results are unaffected. (A trajectory with non-finite
    breakpoints or coefficients never gets here: the plan fails it as NUMERICAL_ERROR.)"""
    traj = result.trajectory
    if not result.ok or traj is None or traj.duration <= MAX_DURATION_S:
        return result
    problem = (f"its duration {traj.duration:.6g} s exceeds the {MAX_DURATION_S:.6g} s a "
               "Duration can hold")
    return dataclasses.replace(
        result, status="FAILED", reason=errors.TRAJECTORY_OUT_OF_RANGE, solution=None,
        joint_checks=[], cartesian_deviation=None,
        message=f"{result.method}: {problem} (check the limits and positions for "
                "absurd magnitudes)")


def encode_result(result: solver_plan.MethodResult, joint_names, *,
                  include_trajectory: bool = True,
                  sample_period: float | None = None) -> pb.MethodResult:
    """One MethodResult proto; ``sample_period`` adds the ``sample_count`` diagnostic."""
    return pb.MethodResult.FromString(encode_result_bytes(
        result, joint_names, include_trajectory=include_trajectory,
        sample_period=sample_period))


def encode_result_bytes(result: solver_plan.MethodResult, joint_names, *,
                        include_trajectory: bool = True,
                        sample_period: float | None = None) -> bytes:
    """Wire bytes of :func:`encode_result`'s MethodResult, the bytes the protobuf library
    writes for it (tested), fields in order: 1-4 from a message, the trajectory (5) from
    :func:`encode_trajectory_bytes`, the durations (6, 13), joint checks (7) and
    diagnostics (12) from :mod:`service.wire`, 8-11 from a second message; no trajectory,
    check or diagnostic message is built."""
    head = b"".join((  # method, status, reason, message
        string_field(b"\x0a", result.method),
        number_field(b"\x10", _STATUS.get(result.status, pb.METHOD_STATUS_FAILED)),
        string_field(b"\x1a", result.reason or ""), string_field(b"\x22", result.message or "")))
    solve_time = field(b"\x6a", duration_bytes(_nanoseconds(result.solve_time)))
    traj = result.trajectory
    if not (result.ok and traj is not None):
        return head + solve_time
    parts = [head]
    if include_trajectory:
        parts.append(field(b"\x2a", encode_trajectory_bytes(traj)))  # trajectory
    parts.append(field(b"\x32", duration_bytes(_nanoseconds(traj.duration))))  # duration
    parts += [field(b"\x3a", joint_check_bytes(name, check))  # joint_checks
              for name, check in zip(joint_names, result.joint_checks, strict=True)]
    parts += (  # limits_ok, continuity, passes_through_waypoints
        number_field(b"\x40", bool(result.limits_ok)),
        number_field(b"\x48", _CONTINUITY.get(result.continuity, pb.CONTINUITY_UNSPECIFIED)),
        number_field(b"\x50", bool(result.passes_through_waypoints)))
    dev = result.cartesian_deviation
    if dev is not None:
        parts.append(field(b"\x5a", pb.CartesianDeviation(
            max_position_error=float(dev.max_position_error),
            max_orientation_error=float(dev.max_orientation_error),
            within_tolerance=bool(dev.within_tolerance), knot_count=int(dev.knot_count),
            path_parameter_of_max=float(dev.path_parameter_of_max),
            max_timing_position_error=float(dev.timing_position_error),
            max_timing_orientation_error=float(dev.timing_orientation_error),
            max_speed_deviation=float(dev.speed_deviation)).SerializeToString()))
    parts += [field(b"\x62", encode_diagnostic_bytes(d)) for d in result.diagnostics]
    if sample_period is not None:
        parts.append(field(b"\x62", diagnostic_bytes(
            "sample_count", "", np.array([float(_sample_count(traj, sample_period))]),
            _sample_count_text(sample_period))))
    parts.append(solve_time)
    return b"".join(parts)


@functools.lru_cache(maxsize=16)
def _sample_count_text(period: float) -> str:
    return (f"samples at the {period * 1e3:g} ms controller period, first at t = 0, last at "
            "the end")


def _nanoseconds(seconds: float) -> int:
    """A time in ns, rounded as :func:`duration` rounds it."""
    return round(float(seconds) * 1e9)


def _sample_count(traj: Trajectory, period: float) -> int:
    """``len(traj.sample_times(period))`` without building the times (the count
    :func:`service.validate.sample_count` gives, the same arithmetic for a trajectory
    starting at 0); beyond 1e8 samples, the estimate duration / period + 1."""
    if not traj.duration / period < 1e8:
        return int(traj.duration / period) + 1
    if traj.breaks[0] == 0.0:
        return sample_count(traj.duration, period)
    return len(traj.sample_times(period))


def encode_plan_response(joint_names, results: list[bytes], request_id: str,
                         diagnostics: bytes) -> bytes:
    """Wire bytes of a PlanResponse from its MethodResults' wire bytes and its diagnostics
    fields (:func:`encode_plan_diagnostics`): the bytes the protobuf library writes for the
    same message, fields in order."""
    head = pb.PlanResponse(joint_names=list(joint_names)).SerializeToString()
    body = b"".join(b"\x12" + varint(len(r)) + r for r in results)  # PlanResponse.results
    return head + body + pb.PlanResponse(request_id=request_id).SerializeToString() \
        + diagnostics


def encode_plan_diagnostics(diagnostics) -> bytes:
    """The ``diagnostics`` fields of a PlanResponse (the request's shared diagnostics)."""
    return b"".join(field(b"\x22", encode_diagnostic_bytes(d)) for d in diagnostics)


# --------------------------------------------------------------------------- listings
def encode_robot(name: str, robot) -> pb.Robot:
    def finite_or_zero(v: float) -> float:
        return float(v) if np.isfinite(v) else 0.0

    return pb.Robot(
        name=name, description=getattr(robot, "description", "") or "",
        tool_frame=getattr(robot, "tool_frame", "") or "",
        joints=[pb.Joint(name=j.name, lower=float(j.lower), upper=float(j.upper),
                         max_velocity=finite_or_zero(j.max_velocity),
                         max_acceleration=finite_or_zero(j.max_acceleration),
                         max_jerk=finite_or_zero(j.max_jerk)) for j in robot.joints])


def encode_method(method: Method) -> pb.MethodInfo:
    return pb.MethodInfo(
        name=method.name, description=method.description, source=method.source,
        options=[pb.MethodOption(name=o.name, unit=o.unit, default_value=float(o.default),
                                 description=o.description) for o in method.options],
        on_request=method.on_request)


def encode_description(inp) -> pb.DescribeRobotResponse:
    """DescribeRobotResponse of a validated :class:`service.validate.DescribeInput`."""
    robot, group = inp.robot, inp.group
    urdf_joints = getattr(robot, "urdf_joints", {}) or {}
    mimic = {m.name: m for m in robot.mimic_joints}
    out = pb.DescribeRobotResponse(
        name=robot.name, description=robot.description or "",
        root_link=getattr(robot, "root_link", "") or "", default_tool_frame=robot.tool_frame,
        tool_frame=inp.tool_frame, planning_joints=list(group.joint_names),
        task_axes=list(group.task_axes), frames=list(robot.frames))
    model = {j.name: j for j in robot.model_joints}
    for name in robot.joint_order:
        uj = urdf_joints.get(name)
        jd = out.joints.add(name=name, parent_link=getattr(uj, "parent", ""),
                            child_link=getattr(uj, "child", ""))
        j = model.get(name)
        if j is None:  # a mimic joint: its own kind, no limits of its own in the model
            m = mimic[name]
            jd.type = m.kind
            jd.mimic_leader, jd.mimic_multiplier, jd.mimic_offset = (m.leader, m.multiplier,
                                                                     m.offset)
            continue
        jd.type = j.kind
        jd.position_limited = bool(np.isfinite(j.lower) and np.isfinite(j.upper))
        if jd.position_limited:
            jd.lower, jd.upper = float(j.lower), float(j.upper)
        for attr in ("max_velocity", "max_acceleration", "max_jerk"):
            v = float(getattr(j, attr))
            if np.isfinite(v) and v > 0:
                setattr(jd, attr, v)
    for leaf in robot.leaf_links:
        chain = robot.chain_joints(leaf)
        on_chain = [m.name for m in robot.mimic_joints if m.name in robot.joints_above(leaf)]
        out.chains.add(tool_frame=leaf, joints=list(chain), mimic_joints=on_chain)
    for h in group.held_joints():
        out.held_joints.add(name=h.name, position=float(h.position), mimic_leader=h.leader)
    out.warnings.extend(robot.warnings)
    for j in group.joints:
        for attr, what in (("max_velocity", "the URDF has no velocity limit"),
                           ("max_acceleration", "a URDF cannot hold acceleration limits")):
            if not np.isfinite(getattr(j, attr)):
                out.warnings.append(f"joint {j.name!r} has no {attr} ({what}): give "
                                    f"limits[].{attr} in the PlanRequest")
    return out
