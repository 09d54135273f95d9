"""Helpers of the service tests: request builders, rich-status decoding, local evaluation.

The local evaluation here is written from the proto's own formula (numpy polynomials and
the harmonic term), independently of solvers.trajectory, so it can serve as an oracle.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import grpc
import numpy as np
from google.protobuf import duration_pb2
from google.rpc import error_details_pb2
from grpc_status import rpc_status
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc
from prometheus_client import REGISTRY

JOINTS6 = tuple(f"j{i}" for i in range(6))


def dur(seconds: float) -> duration_pb2.Duration:
    d = duration_pb2.Duration()
    d.FromNanoseconds(round(seconds * 1e9))
    return d


def joint_request(positions, *, names=None, times=None, velocity=1.0, acceleration=2.0,
                  jerk=None, methods=(), robot=None) -> pb.PlanRequest:
    """A joint-space PlanRequest with uniform limits on every joint (None: no limits)."""
    positions = np.asarray(positions, dtype=float)
    names = list(names or [f"j{i}" for i in range(positions.shape[1])])
    points = []
    for i, row in enumerate(positions):
        p = pb.JointPoint(positions=row.tolist())
        if times is not None:
            p.time_from_start.CopyFrom(dur(times[i]))
        points.append(p)
    req = pb.PlanRequest(joint_waypoints=pb.JointWaypoints(joint_names=names, points=points),
                         methods=list(methods))
    if velocity is not None:
        for n in names:
            lim = pb.JointLimits(joint_name=n, max_velocity=velocity,
                                 max_acceleration=acceleration)
            if jerk is not None:
                lim.max_jerk = jerk
            req.limits.append(lim)
    if robot is not None:
        req.robot.name = robot
    return req


def random_walk(n: int, dof: int = 6, seed: int = 0, step: float = 0.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-step, step, (n, dof)), axis=0)


@dataclass
class RichError:
    code: grpc.StatusCode
    message: str
    reason: str
    domain: str
    metadata: dict
    violations: list[tuple[str, str]]


def rich_error(err: grpc.RpcError) -> RichError:
    """Decode the google.rpc.Status of a failed call (ErrorInfo + BadRequest)."""
    status = rpc_status.from_call(err)
    assert status is not None, f"no rich status on {err.code()}: {err.details()}"
    reason = domain = ""
    metadata: dict = {}
    violations: list[tuple[str, str]] = []
    infos = 0
    for detail in status.details:
        if detail.Is(error_details_pb2.ErrorInfo.DESCRIPTOR):
            info = error_details_pb2.ErrorInfo()
            detail.Unpack(info)
            reason, domain, metadata = info.reason, info.domain, dict(info.metadata)
            infos += 1
        elif detail.Is(error_details_pb2.BadRequest.DESCRIPTOR):
            bad = error_details_pb2.BadRequest()
            detail.Unpack(bad)
            violations += [(v.field, v.description) for v in bad.field_violations]
    assert infos == 1, "exactly one ErrorInfo expected"
    return RichError(err.code(), status.message, reason, domain, metadata, violations)


def call_error(fn, request, **kwargs) -> RichError:
    """Call a unary (or drain a streaming) RPC that must fail; its decoded error."""
    try:
        out = fn(request, **kwargs)
        if not isinstance(out, pb.PlanResponse | pb.ListMethodsResponse | pb.ListRobotsResponse):
            list(out)
    except grpc.RpcError as err:
        return rich_error(err)
    raise AssertionError("the call succeeded")


# --------------------------------------------------------------------------- oracle
def evaluate_pieces(traj: pb.PiecewiseTrajectory, t: np.ndarray, derivative: int = 0):
    """Evaluate a PiecewiseTrajectory from the proto's formula (independent of solvers).

    Returns shape (len(t), dof). Outside [0, duration] the end points hold.
    """
    breaks = np.asarray(traj.breakpoints)
    dof = len(traj.pieces[0].joints)
    t = np.asarray(t, dtype=float)
    out = np.zeros((len(t), dof))
    tc = np.clip(t, breaks[0], breaks[-1])
    idx = np.clip(np.searchsorted(breaks, tc, side="right") - 1, 0, len(traj.pieces) - 1)
    for i in np.unique(idx):
        sel = idx == i
        tau = tc[sel] - breaks[i]
        for j, poly in enumerate(traj.pieces[i].joints):
            c = np.polynomial.polynomial.polyder(np.asarray(poly.coefficients), derivative) \
                if derivative else np.asarray(poly.coefficients)
            val = np.polynomial.polynomial.polyval(tau, c) if len(c) else np.zeros_like(tau)
            w = poly.angular_frequency
            if poly.sine or poly.cosine:
                ph = w * tau + derivative * np.pi / 2
                val = val + w**derivative * (poly.sine * np.sin(ph) + poly.cosine * np.cos(ph))
            out[sel, j] = val
    if derivative:
        out[(t < breaks[0]) | (t > breaks[-1])] = 0.0
    return out


def wait_until(predicate, timeout: float = 10.0, interval: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval)
    return False


#: large requests (1000+ waypoints, every method) answer more than gRPC's default 4 MiB
BIG = [("grpc.max_receive_message_length", 64 * 1024 * 1024)]


def counter(name: str, **labels) -> float:
    """A metric of the in-process test server (0 when never set)."""
    return REGISTRY.get_sample_value(name, labels) or 0.0


#: the most waypoints :func:`slow_plan_request` grows to (the server takes at most 10 000)
SLOW_MAX_WAYPOINTS = 8192


def slow_plan_request(address: str, seconds: float) -> tuple[pb.PlanRequest, float]:
    """A real all-methods 6-joint request whose plan takes at least ``seconds`` on the server
    at ``address``, and that time: waypoints grow from 64 (at most
    :data:`SLOW_MAX_WAYPOINTS`) until it does. Jerk limited, so that Ruckig runs too; the
    trajectories are left out of the answer (the time is the solve's, the answer stays a
    few MB)."""
    channel = grpc.insecure_channel(address, options=BIG)
    stub = pb_grpc.TrajectoryServiceStub(channel)
    n = 64
    try:
        while True:
            req = joint_request(random_walk(n, 6, seed=11), jerk=10.0)
            req.omit_trajectories = True
            start = time.perf_counter()
            stub.Plan(req, timeout=300)
            elapsed = time.perf_counter() - start
            if elapsed >= seconds or n >= SLOW_MAX_WAYPOINTS:
                return req, elapsed
            n = min(SLOW_MAX_WAYPOINTS,
                    int(n * max(2.0, min(8.0, (seconds + 0.2) / max(elapsed, 1e-3)))))
    finally:
        channel.close()
