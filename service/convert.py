"""Translation between the v1 proto and the solvers' plain data.

- :func:`build_problem`: a validated :class:`service.validate.PlanInput` -> a
  :class:`solvers.problem.Problem` (Cartesian requests through ``solvers.cartesian.prepare``).
- :func:`encode_result`: a :class:`solvers.plan.MethodResult` -> ``MethodResult`` proto: the
  trajectory exactly (piece breakpoints, polynomial coefficients lowest order first, harmonic
  term), its duration, the dense limit checks, continuity, pass-through, Cartesian deviation,
  the method's diagnostics (matrices row-major with their shape) and the solve time.
- :func:`encode_robot`, :func:`encode_method`: ListRobots / ListMethods entries.

No checks happen here beyond what validation already did; nothing is clipped or rounded
except times to the nanosecond of ``google.protobuf.Duration``.
"""

from __future__ import annotations

import dataclasses

import grpc
import numpy as np
from google.protobuf import duration_pb2
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.errors import ServiceError, Violation
from service.validate import PlanInput, sample_count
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


def encode_trajectory_bytes(traj: Trajectory) -> bytes:
    """Wire bytes of the PiecewiseTrajectory of ``traj``, built with numpy.

    The same bytes the protobuf library writes for ``breakpoints`` (from 0) and one
    ``Piece`` per piece with one ``Polynomial`` per joint (coefficients lowest order first;
    sine, cosine, angular_frequency when non-zero) -- tested -- without building thousands
    of messages one by one.
    """
    breaks = np.ascontiguousarray(traj.breaks - traj.breaks[0], dtype="<f8")
    n, k, dof = traj.poly.shape
    head = b"\x0a" + _varint(8 * (n + 1)) + breaks.tobytes()
    coeffs = np.ascontiguousarray(np.transpose(traj.poly, (0, 2, 1)), dtype="<f8")  # (n,dof,k)
    clen = _varint(8 * k)
    if traj.harmonic is None:
        body = 1 + len(clen) + 8 * k  # one Polynomial: coefficients only
        plen = _varint(body)
        width = 1 + len(plen) + body
        arr = np.empty((n, dof, width), dtype=np.uint8)
        arr[..., 0] = 0x0A  # Piece.joints
        arr[..., 1:1 + len(plen)] = np.frombuffer(plen, dtype=np.uint8)
        at = 1 + len(plen)
        arr[..., at] = 0x0A  # Polynomial.coefficients (packed)
        arr[..., at + 1:at + 1 + len(clen)] = np.frombuffer(clen, dtype=np.uint8)
        arr[..., at + 1 + len(clen):] = coeffs.view(np.uint8).reshape(n, dof, 8 * k)
        piece = b"\x12" + _varint(dof * width)
        rows = np.concatenate([np.tile(np.frombuffer(piece, dtype=np.uint8), (n, 1)),
                               arr.reshape(n, dof * width)], axis=1)
        return head + rows.tobytes()
    return head + _harmonic_pieces(coeffs, np.transpose(traj.harmonic, (0, 2, 1)), clen)


def _harmonic_pieces(coeffs: np.ndarray, harm: np.ndarray, clen: bytes) -> bytes:
    """The ``Piece`` fields of a trajectory with harmonic terms, built with numpy: every
    Polynomial is its coefficients plus the sine, cosine and angular_frequency fields that
    are non-zero (or -0.0), so lengths vary; each part is written in a fixed slot of a
    byte table with a mask of the bytes that are there, and the table read row by row
    through the mask. coeffs (n, dof, k), harm (n, dof, 3)."""
    n, dof, k = coeffs.shape
    harm = np.ascontiguousarray(harm, dtype="<f8")
    present = (harm != 0.0) | np.signbit(harm)  # (n, dof, 3)
    fixed = 1 + len(clen) + 8 * k  # Polynomial.coefficients, packed
    body = fixed + 9 * present.sum(axis=2).ravel()  # (n * dof,)
    blen_b, blen_l = _varints(body)
    # one joint: tag, its length (varint slots), coefficients, then three optional doubles
    width = 1 + 10 + fixed + 27
    cells = np.zeros((n * dof, width), dtype=np.uint8)
    mask = np.zeros((n * dof, width), dtype=bool)
    cells[:, 0] = 0x0A  # Piece.joints
    cells[:, 1:11] = blen_b
    mask[:, 0] = True
    mask[:, 1:11] = np.arange(10) < blen_l[:, None]
    at = 11
    cells[:, at] = 0x0A  # Polynomial.coefficients
    cells[:, at + 1:at + 1 + len(clen)] = np.frombuffer(clen, dtype=np.uint8)
    cells[:, at + 1 + len(clen):at + fixed] = coeffs.view(np.uint8).reshape(n * dof, 8 * k)
    mask[:, at:at + fixed] = True
    at += fixed
    raw = harm.view(np.uint8).reshape(n * dof, 3, 8)
    for f, tag in enumerate((0x11, 0x19, 0x21)):  # sine, cosine, angular_frequency
        cells[:, at] = tag
        cells[:, at + 1:at + 9] = raw[:, f]
        mask[:, at:at + 9] = present.reshape(n * dof, 3)[:, f:f + 1]
        at += 9
    joint_len = (1 + blen_l + body).reshape(n, dof).sum(axis=1)  # one piece's body
    plen_b, plen_l = _varints(joint_len)
    head = np.zeros((n, 11), dtype=np.uint8)
    head[:, 0] = 0x12  # PiecewiseTrajectory.pieces
    head[:, 1:] = plen_b
    head_mask = np.concatenate([np.ones((n, 1), bool), np.arange(10) < plen_l[:, None]],
                               axis=1)
    table = np.concatenate([head, cells.reshape(n, dof * width)], axis=1)
    keep = np.concatenate([head_mask, mask.reshape(n, dof * width)], axis=1)
    return table[keep].tobytes()


def encode_diagnostic(d: Diagnostic) -> pb.Diagnostic:
    """Values flattened row-major; ``shape`` set for matrices (ndim >= 2)."""
    out = pb.Diagnostic(name=d.name, unit=d.unit or "", text=d.text or "")
    try:
        arr = np.asarray(d.values, dtype=float)
    except (TypeError, ValueError):
        out.text = (out.text + " " if out.text else "") + str(d.values)
        return out
    if arr.ndim >= 2:
        out.shape.extend(int(s) for s in arr.shape)
    out.values.extend(arr.ravel().tolist())
    return out


#: the largest google.protobuf.Duration (10 000 years), s
MAX_DURATION_S = 315_576_000_000.0


def representable(result: solver_plan.MethodResult) -> solver_plan.MethodResult:
    """``result``, or -- when its trajectory cannot travel (non-finite breakpoints or
    coefficients, or a duration beyond :data:`MAX_DURATION_S`) -- that method's FAILED result
    ``TRAJECTORY_OUT_OF_RANGE`` saying why. The other methods' results are unaffected."""
    traj = result.trajectory
    if not result.ok or traj is None:
        return result
    parts = [traj.breaks, traj.poly] + ([traj.harmonic] if traj.harmonic is not None else [])
    problem = ""
    if not all(np.all(np.isfinite(np.asarray(p, dtype=float))) for p in parts):
        problem = "its trajectory has non-finite breakpoints or coefficients"
    elif not traj.duration <= MAX_DURATION_S:
        problem = (f"its duration {traj.duration:.6g} s exceeds the {MAX_DURATION_S:.6g} s a "
                   "Duration can hold")
    if not problem:
        return result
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
    writes for it (tested): fields 1-4 and 6-13 from two messages, the trajectory (field 5)
    from :func:`encode_trajectory_bytes` between them, so no trajectory message is built."""
    head = pb.MethodResult(
        method=result.method, status=_STATUS.get(result.status, pb.METHOD_STATUS_FAILED),
        reason=result.reason or "", message=result.message or "")
    out = pb.MethodResult(solve_time=duration(result.solve_time))
    traj = result.trajectory
    middle = b""
    if result.ok and traj is not None:
        if include_trajectory:
            raw = encode_trajectory_bytes(traj)
            middle = b"\x2a" + _varint(len(raw)) + raw  # MethodResult.trajectory
        out.duration.CopyFrom(duration(traj.duration))
        out.limits_ok = bool(result.limits_ok)
        out.continuity = _CONTINUITY.get(result.continuity, pb.CONTINUITY_UNSPECIFIED)
        out.passes_through_waypoints = bool(result.passes_through_waypoints)
        for name, check in zip(joint_names, result.joint_checks, strict=True):
            joint = out.joint_checks.add(joint_name=name)
            for field, limit in ((joint.velocity, check.velocity),
                                 (joint.acceleration, check.acceleration),
                                 (joint.jerk, check.jerk)):
                _fill_limit_check(field, limit)
        dev = result.cartesian_deviation
        if dev is not None:
            out.cartesian_deviation.CopyFrom(pb.CartesianDeviation(
                max_position_error=float(dev.max_position_error),
                max_orientation_error=float(dev.max_orientation_error),
                within_tolerance=bool(dev.within_tolerance), knot_count=int(dev.knot_count),
                path_parameter_of_max=float(dev.path_parameter_of_max),
                max_timing_position_error=float(dev.timing_position_error),
                max_timing_orientation_error=float(dev.timing_orientation_error),
                max_speed_deviation=float(dev.speed_deviation)))
        out.diagnostics.extend(encode_diagnostic(d) for d in result.diagnostics)
        if sample_period is not None:
            out.diagnostics.add(
                name="sample_count", unit="",
                values=[float(_sample_count(traj, sample_period))],
                text=f"samples at the {sample_period * 1e3:g} ms controller period, "
                     "first at t = 0, last at the end")
    return head.SerializeToString() + middle + out.SerializeToString()


def _fill_limit_check(out: pb.LimitCheck, check) -> None:
    """A LimitCheck's fields set in place in its parent (no message built and copied); an
    unlimited quantity (limit inf) travels as limit 0."""
    limit = float(check.limit)
    out.limit = limit if np.isfinite(limit) else 0.0
    out.peak = float(check.peak)
    out.ok = bool(check.ok)
    out.worst_excess = float(check.worst_excess)
    out.time_of_peak = float(check.time_of_peak)
    out.unbounded = bool(check.unbounded)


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
                         diagnostics) -> bytes:
    """Wire bytes of a PlanResponse from its MethodResults' wire bytes (the bytes the
    protobuf library writes for the same message, fields in order)."""
    head = pb.PlanResponse(joint_names=list(joint_names)).SerializeToString()
    tail = pb.PlanResponse(request_id=request_id)
    tail.diagnostics.extend(encode_diagnostic(d) for d in diagnostics)
    body = b"".join(b"\x12" + _varint(len(r)) + r for r in results)  # PlanResponse.results
    return head + body + tail.SerializeToString()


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


# --------------------------------------------------------------------------- samples
def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        low = n & 0x7F
        n >>= 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _varints(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Protobuf varints of non-negative ints: bytes (m, 10) uint8 and their lengths (m,)."""
    v = np.asarray(values, dtype=np.uint64)
    lengths = np.ones(v.shape[0], dtype=np.int64)
    rest = v >> np.uint64(7)
    while np.any(rest):
        lengths += rest > 0
        rest = rest >> np.uint64(7)
    out = np.zeros((v.shape[0], 10), dtype=np.uint8)
    rest = v.copy()
    for k in range(int(lengths.max(initial=1))):
        low = (rest & np.uint64(0x7F)).astype(np.uint8)
        rest = rest >> np.uint64(7)
        out[:, k] = low | np.where(k < lengths - 1, 0x80, 0).astype(np.uint8)
    return out, lengths


def _put(out: np.ndarray, at: np.ndarray, data: np.ndarray, lengths: np.ndarray) -> None:
    """Write ``data[i, :lengths[i]]`` at ``out[at[i]:]`` for every row i."""
    for k in range(int(lengths.max(initial=0))):
        sel = lengths > k
        out[at[sel] + k] = data[sel, k]


def encode_sample_points(times_ns, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> bytes:
    """Wire bytes of ``SampleResponse.points`` (field 2) for m samples, built with numpy.

    The same bytes the protobuf library writes for ``TrajectoryPoint(positions=q[i],
    velocities=v[i], accelerations=a[i], time_from_start=times_ns[i])`` (tested), without a
    Python loop over the samples; merge them into a chunk with ``MergeFromString``.
    Shapes: q, v, a (m, dof); times_ns: m non-negative ints (ns from the start).
    """
    m, dof = q.shape
    if m == 0:
        return b""
    length = _varint(8 * dof)
    h = 1 + len(length)
    width = h + 8 * dof
    fixed = np.empty((m, 3 * width), dtype=np.uint8)
    for k, (tag, values) in enumerate(((0x0A, q), (0x12, v), (0x1A, a))):
        base = k * width
        fixed[:, base] = tag
        fixed[:, base + 1:base + h] = np.frombuffer(length, dtype=np.uint8)
        fixed[:, base + h:base + width] = np.ascontiguousarray(
            values, dtype="<f8").view(np.uint8).reshape(m, 8 * dof)
    ns = np.asarray(times_ns, dtype=np.int64)
    seconds, nanos = np.divmod(ns, 1_000_000_000)
    sec_b, sec_l = _varints(seconds)
    ns_b, ns_l = _varints(nanos)
    has_s, has_n = seconds > 0, nanos > 0
    dlen = has_s * (1 + sec_l) + has_n * (1 + ns_l)  # <= 17: a one-byte varint
    plen = 3 * width + 2 + dlen
    pl_b, pl_l = _varints(plen)
    total = 1 + pl_l + plen
    start = np.concatenate([[0], np.cumsum(total)[:-1]])
    out = np.empty(int(total.sum()), dtype=np.uint8)
    out[start] = 0x12  # SampleResponse.points
    _put(out, start + 1, pl_b, pl_l)
    body = start + 1 + pl_l
    out[body[:, None] + np.arange(3 * width)] = fixed
    at = body + 3 * width
    out[at] = 0x22  # TrajectoryPoint.time_from_start
    out[at + 1] = dlen
    at = at + 2
    out[at[has_s]] = 0x08  # Duration.seconds
    _put(out, at[has_s] + 1, sec_b[has_s], sec_l[has_s])
    at = at + has_s * (1 + sec_l)
    out[at[has_n]] = 0x10  # Duration.nanos
    _put(out, at[has_n] + 1, ns_b[has_n], ns_l[has_n])
    return out.tobytes()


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
