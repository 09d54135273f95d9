"""A typed Python client of the Isochron gRPC service (``isochron.v1.TrajectoryService``).

Plain Python / numpy in, numpy out::

    from isochron_client import IsochronClient

    with IsochronClient("localhost:50051", timeout=30.0) as client:
        plan = client.plan(robot="ur5", joint_names=names, positions=q,   # q: (n, 6) rad
                           methods=["cubic_spline", "toppra"])
        for result in plan:
            print(result.method, result.status, result.duration, result.limits_ok)
        spline = plan["cubic_spline"].trajectory       # local, exact evaluation
        q_t = spline.positions([0.0, 0.5, 1.0])         # (3, 6) rad
        samples = client.sample(plan_request, method="toppra", period=0.004)  # numpy arrays

Every call raises :class:`~isochron_client.errors.IsochronError` on failure, with the
``google.rpc.Status`` details (reason, field violations) decoded.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import grpc
import numpy as np
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc

from isochron_client.errors import IsochronError
from isochron_client.request import (
    build_plan_request,
    duration_seconds,
    load_request,
    set_duration,
)
from isochron_client.trajectory import Samples, Trajectory

DEFAULT_ADDRESS = "localhost:50051"
#: what plan() and sample() accept as a request: a spec mapping, a PlanRequest, a YAML path
RequestLike = Mapping[str, Any] | pb.PlanRequest | str | os.PathLike | None
_MAX_MESSAGE = 64 * 1024 * 1024  # bytes a client accepts in one message
_CONTINUITY = {pb.CONTINUITY_DISCONTINUOUS: "discontinuous", pb.CONTINUITY_C0: "C0",
               pb.CONTINUITY_C1: "C1", pb.CONTINUITY_C2: "C2"}
_STATUS = {pb.METHOD_STATUS_OK: "OK", pb.METHOD_STATUS_FAILED: "FAILED",
           pb.METHOD_STATUS_NOT_APPLICABLE: "NOT_APPLICABLE"}


def tls_credentials(ca: str | os.PathLike | None = None, cert: str | os.PathLike | None = None,
                    key: str | os.PathLike | None = None) -> grpc.ChannelCredentials:
    """Channel credentials from PEM files: ``ca`` the CA that signed the server's certificate
    (None: the system's roots), ``cert`` and ``key`` this client's certificate for a server
    that requires one (mutual TLS)."""
    if (cert is None) != (key is None):
        raise ValueError("a client certificate needs its key (and a key its certificate)")

    def read(path):
        if path is None:
            return None
        with open(path, "rb") as f:
            return f.read()

    return grpc.ssl_channel_credentials(root_certificates=read(ca), private_key=read(key),
                                        certificate_chain=read(cert))


# ---------------------------------------------------------------------- results
@dataclass(frozen=True)
class LimitCheck:
    """One limit of one joint checked on a dense sample (units of the quantity)."""

    limit: float  # 0 when the quantity is not limited
    peak: float
    ok: bool
    worst_excess: float
    time_of_peak: float  # s
    unbounded: bool  # an impulse at a discontinuity of the lower derivative

    @property
    def limited(self) -> bool:
        return self.limit > 0.0

    @property
    def use(self) -> float:
        """``peak / limit`` (1.0 = at the limit); inf when unbounded, nan when not limited."""
        if self.unbounded:
            return float("inf")
        if not self.limited:
            return float("nan")
        return self.peak / self.limit

    @classmethod
    def from_proto(cls, m: pb.LimitCheck) -> LimitCheck:
        return cls(m.limit, m.peak, m.ok, m.worst_excess, m.time_of_peak, m.unbounded)


@dataclass(frozen=True)
class JointCheck:
    """The velocity, acceleration and jerk checks of one joint."""

    joint_name: str
    velocity: LimitCheck
    acceleration: LimitCheck
    jerk: LimitCheck


@dataclass(frozen=True)
class CartesianDeviation:
    """Realised tool path against the requested one (dense forward kinematics, refined
    maxima). Path deviation: to the nearest point of the requested path (what the tolerance
    bounds); timing deviation: at the same path parameter of the requested time law."""

    max_position_error: float  # m, path deviation
    max_orientation_error: float  # rad, at the nearest path point
    within_tolerance: bool
    knot_count: int
    path_parameter_of_max: float  # 0..1 along the path
    max_timing_position_error: float = 0.0  # m, same path parameter
    max_timing_orientation_error: float = 0.0  # rad, same path parameter
    max_speed_deviation: float = 0.0  # relative to the requested peak tool speed


@dataclass(frozen=True)
class Diagnostic:
    """A method's named figure: ``values`` reshaped to ``shape`` when it is a matrix."""

    name: str
    unit: str
    values: np.ndarray
    text: str = ""


@dataclass
class MethodResult:
    """One method's answer in a plan."""

    method: str
    status: str  # "OK", "FAILED", "NOT_APPLICABLE"
    reason: str
    message: str
    trajectory: Trajectory | None
    duration: float  # s
    joint_checks: list[JointCheck]
    limits_ok: bool
    continuity: str  # "C0", "C1", "C2", "discontinuous", "" (not measured)
    passes_through_waypoints: bool
    cartesian_deviation: CartesianDeviation | None
    diagnostics: dict[str, Diagnostic]
    solve_time: float  # s
    proto: pb.MethodResult = field(repr=False)

    @property
    def ok(self) -> bool:
        """True when a trajectory was produced (it may still break limits: see limits_ok)."""
        return self.status == "OK"

    def checks(self, quantity: str) -> list[LimitCheck]:
        """The per-joint checks of ``quantity`` ("velocity", "acceleration" or "jerk")."""
        return [getattr(c, quantity) for c in self.joint_checks]

    def peaks(self, quantity: str) -> np.ndarray:
        """Peak |quantity| per joint, shape (dof,)."""
        return np.array([c.peak for c in self.checks(quantity)])

    def peak_use(self, quantity: str) -> float:
        """Max over joints of peak / limit; inf when unbounded; nan when no joint is limited."""
        uses = [c.use for c in self.checks(quantity)]
        if any(np.isinf(u) for u in uses):
            return float("inf")
        finite = [u for u in uses if not np.isnan(u)]
        return max(finite) if finite else float("nan")

    @property
    def broken_limits(self) -> list[str]:
        """The quantities ("velocity", "acceleration", "jerk") whose check fails on some joint."""
        return [q for q in ("velocity", "acceleration", "jerk")
                if any(not c.ok for c in self.checks(q))]

    @classmethod
    def from_proto(cls, m: pb.MethodResult, joint_names: Sequence[str]) -> MethodResult:
        trajectory = None
        if m.HasField("trajectory") and len(m.trajectory.pieces) > 0:
            trajectory = Trajectory.from_proto(m.trajectory, joint_names)
        deviation = None
        if m.HasField("cartesian_deviation"):
            d = m.cartesian_deviation
            deviation = CartesianDeviation(d.max_position_error, d.max_orientation_error,
                                           d.within_tolerance, d.knot_count,
                                           d.path_parameter_of_max,
                                           d.max_timing_position_error,
                                           d.max_timing_orientation_error,
                                           d.max_speed_deviation)
        diagnostics = {}
        for d in m.diagnostics:
            values = np.array(d.values, dtype=float)
            if len(d.shape) and int(np.prod(d.shape)) == values.size:
                values = values.reshape(tuple(d.shape))
            diagnostics[d.name] = Diagnostic(d.name, d.unit, values, d.text)
        return cls(
            method=m.method,
            status=_STATUS.get(m.status, "UNSPECIFIED"),
            reason=m.reason,
            message=m.message,
            trajectory=trajectory,
            duration=duration_seconds(m.duration),
            joint_checks=[
                JointCheck(c.joint_name, LimitCheck.from_proto(c.velocity),
                           LimitCheck.from_proto(c.acceleration), LimitCheck.from_proto(c.jerk))
                for c in m.joint_checks
            ],
            limits_ok=m.limits_ok,
            continuity=_CONTINUITY.get(m.continuity, ""),
            passes_through_waypoints=m.passes_through_waypoints,
            cartesian_deviation=deviation,
            diagnostics=diagnostics,
            solve_time=duration_seconds(m.solve_time),
            proto=m,
        )


@dataclass
class PlanResult:
    """The answer of a Plan: one :class:`MethodResult` per method, side by side."""

    joint_names: tuple[str, ...]
    results: list[MethodResult]
    request_id: str
    diagnostics: dict[str, Diagnostic]
    proto: pb.PlanResponse = field(repr=False)

    def __iter__(self) -> Iterator[MethodResult]:
        return iter(self.results)

    def __len__(self) -> int:
        return len(self.results)

    def __getitem__(self, method: str | int) -> MethodResult:
        if isinstance(method, int):
            return self.results[method]
        for r in self.results:
            if r.method == method:
                return r
        raise KeyError(f"no result for method {method!r} (have: {self.methods})")

    @property
    def methods(self) -> list[str]:
        return [r.method for r in self.results]

    @classmethod
    def from_proto(cls, m: pb.PlanResponse) -> PlanResult:
        names = tuple(m.joint_names)
        diagnostics = {}
        for d in m.diagnostics:
            values = np.array(d.values, dtype=float)
            if len(d.shape) and int(np.prod(d.shape)) == values.size:
                values = values.reshape(tuple(d.shape))
            diagnostics[d.name] = Diagnostic(d.name, d.unit, values, d.text)
        return cls(names, [MethodResult.from_proto(r, names) for r in m.results], m.request_id,
                   diagnostics, m)


@dataclass(frozen=True)
class SampleChunk:
    """One streamed chunk of samples (arrays of shape (m,) and (m, dof), SI units)."""

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    chunk_index: int
    total_points: int
    result: MethodResult | None  # on the first chunk only (trajectory omitted)

    @classmethod
    def from_proto(cls, m: pb.SampleResponse) -> SampleChunk:
        names = tuple(m.joint_names)
        dof = len(names)
        n = len(m.points)

        def matrix(attr: str) -> np.ndarray:
            flat = [x for p in m.points for x in getattr(p, attr)]
            return np.array(flat, dtype=float).reshape(n, dof) if n else np.zeros((0, dof))

        times = np.array([duration_seconds(p.time_from_start) for p in m.points], dtype=float)
        result = MethodResult.from_proto(m.result, names) if m.HasField("result") else None
        return cls(names, times, matrix("positions"), matrix("velocities"),
                   matrix("accelerations"), m.chunk_index, m.total_points, result)


@dataclass(frozen=True)
class MethodOption:
    name: str
    unit: str
    default_value: float
    description: str


@dataclass(frozen=True)
class MethodInfo:
    """A planning method as ListMethods describes it."""

    name: str
    description: str
    source: str
    options: tuple[MethodOption, ...]
    on_request: bool = False  # Plan runs it only when the request names it


@dataclass(frozen=True)
class Joint:
    """A robot joint: position limits (rad or m) and default velocity/acceleration/jerk
    limits (rad/s, rad/s^2, rad/s^3; 0 = none)."""

    name: str
    lower: float
    upper: float
    max_velocity: float
    max_acceleration: float
    max_jerk: float


@dataclass(frozen=True)
class Robot:
    """A built-in robot as ListRobots describes it."""

    name: str
    description: str
    joints: tuple[Joint, ...]
    tool_frame: str

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def max_velocity(self) -> np.ndarray:
        """Default velocity limits, shape (dof,), rad/s."""
        return np.array([j.max_velocity for j in self.joints])

    @property
    def max_acceleration(self) -> np.ndarray:
        """Default acceleration limits, shape (dof,), rad/s^2."""
        return np.array([j.max_acceleration for j in self.joints])


# ---------------------------------------------------------------------- the client
class IsochronClient:
    """Client of ``isochron.v1.TrajectoryService``.

    Parameters
    ----------
    address : str
        ``host:port`` or any gRPC target (``dns:///isochron.cell.svc:50051``).
    timeout : float
        Default deadline of each call, in s.
    load_balancing : str, optional
        Client-side load-balancing policy across the addresses the target resolves to,
        e.g. ``"round_robin"`` for stateless replicas behind a headless Service.
    options : sequence of (str, value), optional
        Extra gRPC channel options.
    channel : grpc.Channel, optional
        Use this channel instead of opening one (it is not closed by :meth:`close`).
    credentials : grpc.ChannelCredentials, optional
        TLS (or mutual TLS) for a server started with ``--tls-cert`` (``--tls-client-ca``):
        see :func:`tls_credentials`. Default: plaintext.
    """

    def __init__(self, address: str = DEFAULT_ADDRESS, timeout: float = 60.0, *,
                 load_balancing: str | None = None,
                 options: Sequence[tuple[str, Any]] = (),
                 channel: grpc.Channel | None = None,
                 credentials: grpc.ChannelCredentials | None = None) -> None:
        self.address = address
        self.timeout = timeout
        self._own_channel = channel is None
        if channel is None:
            opts = [("grpc.max_receive_message_length", _MAX_MESSAGE),
                    ("grpc.max_send_message_length", _MAX_MESSAGE)]
            if load_balancing:
                opts.append(("grpc.service_config", json.dumps(
                    {"loadBalancingConfig": [{load_balancing: {}}]})))
            opts.extend(options)
            channel = (grpc.secure_channel(address, credentials, options=opts) if credentials
                       else grpc.insecure_channel(address, options=opts))
        self.channel = channel
        self._stub = pb_grpc.TrajectoryServiceStub(channel)

    # -- lifecycle
    def close(self) -> None:
        if self._own_channel:
            self.channel.close()

    def __enter__(self) -> IsochronClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_ready(self, timeout: float | None = None) -> None:
        """Block until the channel is connected (raises IsochronError UNAVAILABLE after
        ``timeout`` s)."""
        try:
            grpc.channel_ready_future(self.channel).result(
                timeout=self.timeout if timeout is None else timeout)
        except grpc.FutureTimeoutError:
            raise IsochronError(grpc.StatusCode.UNAVAILABLE,
                                f"no server reachable at {self.address}") from None

    def health(self, service: str = "", timeout: float | None = None) -> str:
        """The ``grpc.health.v1`` status of ``service`` ("" = the whole server): "SERVING",
        "NOT_SERVING", ..."""
        from grpc_health.v1 import health_pb2, health_pb2_grpc

        stub = health_pb2_grpc.HealthStub(self.channel)
        try:
            reply = stub.Check(health_pb2.HealthCheckRequest(service=service),
                               timeout=self._timeout(timeout))
        except grpc.RpcError as exc:
            raise IsochronError.from_rpc_error(exc) from None
        return health_pb2.HealthCheckResponse.ServingStatus.Name(reply.status)

    # -- RPCs
    def plan(self, request: RequestLike = None, *,
             timeout: float | None = None, request_id: str | None = None,
             **fields: Any) -> PlanResult:
        """Plan every requested method side by side.

        Parameters
        ----------
        request : mapping (a spec, see :mod:`isochron_client.request`), PlanRequest, or the
            path of a YAML request file
        timeout : float, optional
            Deadline in s (default: the client's).
        request_id : str, optional
            Sent as ``x-request-id`` (1-64 of ``A-Za-z0-9._:-``); the server logs and returns
            it. Default: the server makes one (``PlanResult.request_id``).
        **fields
            Spec keys (``robot``, ``joint_names``, ``positions`` (n, dof), ``times`` (n,),
            ``limits``, ``methods``...), merged over ``request``.
        """
        message = _request(request, fields)
        return PlanResult.from_proto(self._call(self._stub.Plan, message, timeout, request_id))

    def plan_raw(self, request: pb.PlanRequest, timeout: float | None = None) -> pb.PlanResponse:
        """Send a ``PlanRequest`` as is; the ``PlanResponse`` message back."""
        return self._call(self._stub.Plan, request, timeout)

    def sample_chunks(self, request: RequestLike = None, *,
                      method: str, period: float, chunk_size: int | None = None,
                      timeout: float | None = None, request_id: str | None = None,
                      **fields: Any) -> Iterator[SampleChunk]:
        """Stream one method's trajectory sampled every ``period`` s, chunk by chunk.

        The first sample is at t = 0, the last exactly at the end. The deadline
        (``timeout``, s) covers the whole stream.
        """
        message = pb.SampleRequest(plan=_request(request, fields), method=method)
        yield from self._sample_stream(message, period, chunk_size, timeout, request_id)

    def _sample_stream(self, message: pb.SampleRequest, period: float,
                       chunk_size: int | None, timeout: float | None,
                       request_id: str | None) -> Iterator[SampleChunk]:
        set_duration(message.sample_period, float(period), "period")
        if chunk_size:
            message.chunk_size = int(chunk_size)
        stream = self._stub.Sample(message, timeout=self._timeout(timeout),
                                   metadata=_metadata(request_id))
        try:
            for chunk in stream:
                yield SampleChunk.from_proto(chunk)
        except grpc.RpcError as exc:
            raise IsochronError.from_rpc_error(exc) from None
        finally:
            stream.cancel()  # no-op once complete; frees the server if the caller stops early

    def sample(self, request: RequestLike = None, *,
               method: str, period: float, chunk_size: int | None = None,
               timeout: float | None = None, request_id: str | None = None,
               progress: Callable[[int, int], None] | None = None,
               **fields: Any) -> SampledTrajectory:
        """The whole ``Sample`` stream collected into numpy arrays.

        ``progress(done, total)`` is called after each chunk.
        """
        return _collect(self.sample_chunks(request, method=method, period=period,
                                           chunk_size=chunk_size, timeout=timeout,
                                           request_id=request_id, **fields), progress)

    def sample_trajectory(self, trajectory: MethodResult | pb.PiecewiseTrajectory,
                          joint_names: Sequence[str], *, period: float,
                          chunk_size: int | None = None, timeout: float | None = None,
                          request_id: str | None = None,
                          progress: Callable[[int, int], None] | None = None
                          ) -> SampledTrajectory:
        """Sample a trajectory this client already has -- a plan's ``MethodResult`` (or its
        ``PiecewiseTrajectory``) with the plan's ``joint_names`` -- without solving again:
        the same samples as :meth:`sample` of that plan and method, from the first chunk on.
        The collected result carries no MethodResult (``result`` is None)."""
        proto = trajectory.proto.trajectory if isinstance(trajectory, MethodResult) \
            else trajectory
        message = pb.SampleRequest(trajectory=pb.GivenTrajectory(
            joint_names=list(joint_names), trajectory=proto))
        return _collect(self._sample_stream(message, period, chunk_size, timeout,
                                            request_id), progress)

    def robots(self, timeout: float | None = None) -> list[Robot]:
        """The built-in robots with their joints and default limits."""
        reply = self._call(self._stub.ListRobots, pb.ListRobotsRequest(), timeout)
        return [
            Robot(r.name, r.description,
                  tuple(Joint(j.name, j.lower, j.upper, j.max_velocity, j.max_acceleration,
                              j.max_jerk) for j in r.joints),
                  r.tool_frame)
            for r in reply.robots
        ]

    def describe(self, urdf: str | None = None, *, robot: str | None = None,
                 tool_frame: str = "", planning_joints: Sequence[str] = (),
                 held_positions: Mapping[str, float] | None = None,
                 timeout: float | None = None) -> pb.DescribeRobotResponse:
        """What the server builds from a robot: ``urdf`` (the document's text) or the
        built-in ``robot``; with ``tool_frame`` / ``planning_joints`` / ``held_positions``
        as a PlanRequest would give them. Returns the DescribeRobotResponse (joints with
        type, limits and mimic relations, chains, planning group, held joints, frames,
        warnings)."""
        if (urdf is None) == (robot is None):
            raise ValueError("give exactly one of urdf (text) and robot (a built-in name)")
        spec = pb.RobotSpec(tool_frame=tool_frame, planning_joints=list(planning_joints),
                            held_positions=dict(held_positions or {}))
        if urdf is not None:
            spec.urdf = urdf
        else:
            spec.name = robot
        return self._call(self._stub.DescribeRobot, pb.DescribeRobotRequest(robot=spec),
                          timeout)

    def methods(self, timeout: float | None = None) -> list[MethodInfo]:
        """The planning methods, in the order Plan runs them."""
        reply = self._call(self._stub.ListMethods, pb.ListMethodsRequest(), timeout)
        return [
            MethodInfo(m.name, m.description, m.source,
                       tuple(MethodOption(o.name, o.unit, o.default_value, o.description)
                             for o in m.options), m.on_request)
            for m in reply.methods
        ]

    # -- internals
    def _timeout(self, timeout: float | None) -> float | None:
        return self.timeout if timeout is None else timeout

    def _call(self, rpc, message, timeout: float | None, request_id: str | None = None):
        try:
            return rpc(message, timeout=self._timeout(timeout), metadata=_metadata(request_id))
        except grpc.RpcError as exc:
            raise IsochronError.from_rpc_error(exc) from None


def _request(request, fields: Mapping[str, Any]) -> pb.PlanRequest:
    if isinstance(request, str | os.PathLike):
        request = load_request(request)
    return build_plan_request(request, **fields)



def _collect(chunks_iter: Iterator[SampleChunk],
             progress: Callable[[int, int], None] | None) -> SampledTrajectory:
    """A whole Sample stream in numpy arrays; ``progress(done, total)`` after each chunk."""
    chunks: list[SampleChunk] = []
    done = 0
    for chunk in chunks_iter:
        chunks.append(chunk)
        done += len(chunk.times)
        if progress is not None:
            progress(done, chunks[0].total_points)
    if not chunks:
        raise IsochronError(grpc.StatusCode.INTERNAL, "the Sample stream was empty")
    first = chunks[0]
    dof = len(first.joint_names)
    samples = SampledTrajectory(
        joint_names=first.joint_names,
        times=np.concatenate([c.times for c in chunks]),
        positions=np.concatenate([c.positions for c in chunks]).reshape(-1, dof),
        velocities=np.concatenate([c.velocities for c in chunks]).reshape(-1, dof),
        accelerations=np.concatenate([c.accelerations for c in chunks]).reshape(-1, dof),
        result=first.result,
        total_points=first.total_points,
    )
    if len(samples) != first.total_points:
        raise IsochronError(grpc.StatusCode.DATA_LOSS,
                            f"stream announced {first.total_points} samples, "
                            f"{len(samples)} arrived")
    return samples


def _metadata(request_id: str | None) -> tuple[tuple[str, str], ...] | None:
    return (("x-request-id", request_id),) if request_id else None


@dataclass(frozen=True)
class SampledTrajectory(Samples):
    """A collected ``Sample`` stream: the samples plus the method's result (no trajectory)."""

    result: MethodResult | None = None
    total_points: int = 0
