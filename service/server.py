"""The Isochron gRPC server: TrajectoryService, health, reflection, metrics, shutdown, scaling.

The service only translates and validates (:mod:`service.validate`, :mod:`service.convert`);
planning is :func:`solvers.plan.plan`. Each RPC:

- gets a request id (the client's ``x-request-id`` metadata if it sent a sane one, else a
  fresh one), returned as initial metadata ``x-request-id``, in ``PlanResponse.request_id``,
  in the ``ErrorInfo`` metadata of errors, and in every log line;
- builds a :class:`solvers.problem.Deadline` from the client's deadline and
  ``context.is_active()``, which the solvers poll; an expired or cancelled call stops at the
  next poll and frees its worker (DEADLINE_EXCEEDED / CANCELLED);
- answers errors as ``google.rpc.Status`` (:mod:`service.errors`); an uncaught exception is
  INTERNAL with the request id, never UNKNOWN;
- is counted and timed in Prometheus (:mod:`service.metrics`) and logged as one JSON line.

The server carries the standard health service (``""`` and ``isochron.v1.TrajectoryService``)
and server reflection. ``maximum_concurrent_rpcs`` bounds the load (RESOURCE_EXHAUSTED
beyond). On SIGTERM / SIGINT health goes NOT_SERVING, ``server.stop(grace)`` lets in-flight
RPCs finish and refuses new ones. ``--processes N`` forks N servers sharing the port through
SO_REUSEPORT; the parent supervises them and forwards SIGTERM.

Entry points: ``python -m service.server`` / ``isochron-server`` (:func:`main`),
:func:`serve`, and :func:`create_server` for tests and embedding.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import re
import select
import signal
import socket
import sys
import threading
import time
from concurrent import futures

import grpc
import numpy as np
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc

from service import config as config_mod
from service import convert, errors, logs, metrics, robots, validate
from service.config import ServerConfig
from service.errors import ServiceError
from solvers import plan as solver_plan
from solvers.methods import METHODS
from solvers.problem import Cancelled, Deadline

log = logging.getLogger("isochron.rpc")

#: full name of the service, as health and reflection know it
SERVICE_NAME = pb.DESCRIPTOR.services_by_name["TrajectoryService"].full_name
REQUEST_ID_HEADER = "x-request-id"
_SANE_ID = re.compile(r"^[A-Za-z0-9._:-]{1,64}$")


# --------------------------------------------------------------------------- per-call
def _request_id(context: grpc.ServicerContext) -> str:
    for key, value in context.invocation_metadata() or ():
        if key == REQUEST_ID_HEADER and isinstance(value, str) and _SANE_ID.match(value):
            return value
    return logs.new_request_id()


def deadline_of(context: grpc.ServicerContext) -> Deadline:
    """The client's deadline and cancellation, as the solvers poll them."""
    remaining = context.time_remaining()
    expires = None
    if remaining is not None and math.isfinite(remaining) and remaining < 1e7:
        expires = time.monotonic() + remaining
    return Deadline(expires_at=expires, is_cancelled=lambda: not context.is_active())


def _cancelled_error(context: grpc.ServicerContext) -> ServiceError:
    remaining = context.time_remaining()
    if remaining is not None and remaining <= 0:
        return ServiceError(grpc.StatusCode.DEADLINE_EXCEEDED, errors.DEADLINE_EXCEEDED,
                            "the deadline passed before the plan was complete")
    return ServiceError(grpc.StatusCode.CANCELLED, errors.CANCELLED, "the call was cancelled")


class _Call:
    """Bookkeeping of one RPC: request id, timing, metrics, the log line, the error answer."""

    def __init__(self, rpc: str, context: grpc.ServicerContext) -> None:
        self.rpc = rpc
        self.context = context
        self.start = time.perf_counter()
        self.request_id = _request_id(context)
        self.fields: dict = {}
        self.done = False
        metrics.IN_FLIGHT.labels(rpc).inc()
        context.send_initial_metadata(((REQUEST_ID_HEADER, self.request_id),))

    def finish(self, code: str, message: str = "", level: int = logging.INFO,
               exc_info=None) -> None:
        if self.done:
            return
        self.done = True
        elapsed = time.perf_counter() - self.start
        metrics.IN_FLIGHT.labels(self.rpc).dec()
        metrics.observe_rpc(self.rpc, code, elapsed)
        if log.isEnabledFor(level):
            fields = {"request_id": self.request_id, "rpc": self.rpc, "code": code,
                      "duration_ms": round(elapsed * 1e3, 3), "peer": self.context.peer(),
                      **self.fields}
            log.log(level, message or f"{self.rpc} {code}", extra={"fields": fields},
                    exc_info=exc_info)

    def error(self, err: BaseException) -> ServiceError:
        """The ServiceError to answer for ``err`` (logged and counted here)."""
        if isinstance(err, ServiceError):
            self.fields["reason"] = err.reason
            self.finish(err.code.name, f"{self.rpc} {err.code.name}: {err.message}")
            return err
        if isinstance(err, Cancelled):
            mapped = _cancelled_error(self.context)
            self.fields["reason"] = mapped.reason
            self.finish(mapped.code.name, f"{self.rpc} {mapped.code.name}")
            return mapped
        self.fields["reason"] = errors.INTERNAL
        self.finish("INTERNAL", f"{self.rpc} internal error: {type(err).__name__}: {err}",
                    logging.ERROR, exc_info=(type(err), err, err.__traceback__))
        return ServiceError(grpc.StatusCode.INTERNAL, errors.INTERNAL,
                            f"internal error (request id {self.request_id}); see the server "
                            "log")

    def abort(self, err: ServiceError) -> None:
        self.context.abort_with_status(errors.to_grpc_status(err, self.request_id))


def _unary(rpc: str):
    def wrap(fn):
        @functools.wraps(fn)
        def handler(self, request, context):
            call = _Call(rpc, context)
            try:
                response = fn(self, request, context, call)
            except Exception as err:  # every failure becomes a rich status, never UNKNOWN
                call.abort(call.error(err))
            call.finish("OK")
            return response

        return handler

    return wrap


def _stream(rpc: str):
    def wrap(fn):
        @functools.wraps(fn)
        def handler(self, request, context):
            call = _Call(rpc, context)
            try:
                yield from fn(self, request, context, call)
            except GeneratorExit:  # the client went away mid-stream
                call.finish("CANCELLED")
                raise
            except Exception as err:
                call.abort(call.error(err))
            call.finish("OK")

        return handler

    return wrap


# --------------------------------------------------------------------------- service
class TrajectoryService(pb_grpc.TrajectoryServiceServicer):
    """The v1 TrajectoryService: validate, convert, plan, encode."""

    def __init__(self, config: ServerConfig) -> None:
        self.config = config

    def _plan(self, inp: validate.PlanInput, deadline: Deadline, methods=None):
        problem, shared = convert.build_problem(inp, deadline)
        names = methods if methods is not None else convert.select_methods(inp, problem)
        results = [convert.representable(r) for r in solver_plan.plan(problem, names,
                                                                       inp.options)]
        for r in results:
            metrics.observe_method(r.method, r.status, r.reason, r.solve_time)
        return results, shared

    @_unary("Plan")
    def Plan(self, request, context, call):  # noqa: N802 - gRPC method name
        inp = validate.validate_plan(request, self.config)
        deadline = deadline_of(context)
        results, shared = self._plan(inp, deadline)
        call.fields["methods"] = [r.method for r in results]
        response = pb.PlanResponse(joint_names=inp.joint_names, request_id=call.request_id)
        for r in results:
            response.results.append(convert.encode_result(
                r, inp.joint_names, include_trajectory=not request.omit_trajectories,
                sample_period=inp.sample_period))
        response.diagnostics.extend(convert.encode_diagnostic(d) for d in shared)
        deadline.check()
        size = response.ByteSize()
        call.fields["response_bytes"] = size
        if size > self.config.max_response_bytes:
            raise ServiceError(
                grpc.StatusCode.RESOURCE_EXHAUSTED, errors.RESPONSE_TOO_LARGE,
                f"the response would be {size} bytes, over the cap of "
                f"{self.config.max_response_bytes}: set omit_trajectories, ask for fewer "
                "methods or waypoints, or stream one method with Sample",
                metadata={"response_bytes": str(size)})
        return response

    @_stream("Sample")
    def Sample(self, request, context, call):  # noqa: N802 - gRPC method name
        s = validate.validate_sample(request, self.config)
        deadline = deadline_of(context)
        (result,), _shared = self._plan(s.plan, deadline, [s.method])
        call.fields["method"] = s.method
        if not result.ok:
            raise ServiceError(
                grpc.StatusCode.FAILED_PRECONDITION, result.reason or errors.METHOD_FAILED,
                f"method {s.method!r} produced no trajectory: {result.message}",
                metadata={"method": s.method})
        traj = result.trajectory
        estimate = traj.duration / s.period
        count = validate.sample_count(traj.duration, s.period) if estimate < 1e15 else None
        if count is None or count > self.config.max_samples:
            raise errors.invalid(
                errors.TOO_MANY_SAMPLES, "sample_period",
                f"{traj.duration!r} s at a period of {s.period!r} s gives "
                f"{count or f'about {estimate:.3g}'} samples, over the cap of "
                f"{self.config.max_samples}: use a longer period")
        times = traj.sample_times(s.period)
        total = len(times)
        call.fields["samples"] = total
        names = list(s.plan.joint_names)
        t0 = float(traj.breaks[0])
        for index, begin in enumerate(range(0, total, s.chunk_size)):
            deadline.check()
            t = times[begin:begin + s.chunk_size]
            chunk = pb.SampleResponse(joint_names=names, chunk_index=index, total_points=total)
            if index == 0:
                chunk.result.CopyFrom(convert.encode_result(result, names,
                                                            include_trajectory=False))
            _fill_points(chunk, t, t0, traj)
            metrics.SAMPLES.inc(len(t))
            yield chunk

    @_unary("ListRobots")
    def ListRobots(self, request, context, call):  # noqa: N802 - gRPC method name
        return pb.ListRobotsResponse(
            robots=[convert.encode_robot(name, r) for name, r in robots.builtin().items()])

    @_unary("DescribeRobot")
    def DescribeRobot(self, request, context, call):  # noqa: N802 - gRPC method name
        return convert.encode_description(validate.validate_describe(request))

    @_unary("ListMethods")
    def ListMethods(self, request, context, call):  # noqa: N802 - gRPC method name
        return pb.ListMethodsResponse(
            methods=[convert.encode_method(m) for m in METHODS.values()])


def _fill_points(chunk: pb.SampleResponse, t, t0: float, traj) -> None:
    """Append the samples at times ``t`` (s) to ``chunk``: positions, velocities, accels."""
    ns = np.rint((np.asarray(t, dtype=float) - t0) * 1e9).astype(np.int64)
    chunk.MergeFromString(convert.encode_sample_points(
        ns, traj.evaluate(t, 0), traj.evaluate(t, 1), traj.evaluate(t, 2)))


# --------------------------------------------------------------------------- server
def create_server(address: str = "[::]:0", config: ServerConfig | None = None, *,
                  reuse_port: bool = False) -> tuple[grpc.Server, int]:
    """Build AND START a server on ``address``; returns it and the bound port.

    Stop it with :func:`graceful_stop` (health NOT_SERVING first) or ``server.stop(grace)``.
    No metrics endpoint is started here (see :func:`serve`). ``reuse_port``: share the port
    with sibling processes (SO_REUSEPORT, the supervisor's children); off by default, so a
    port already in use is an error (RuntimeError) rather than silently shared.
    """
    config = config or ServerConfig()
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=config.workers,
                                   thread_name_prefix="isochron-rpc"),
        maximum_concurrent_rpcs=config.max_concurrent_rpcs or None,
        options=[
            ("grpc.max_receive_message_length", config.max_message_bytes),
            ("grpc.max_send_message_length", -1),
            ("grpc.so_reuseport", 1 if reuse_port else 0),
            # cell controllers keep idle connections alive with pings: allow one per 10 s
            ("grpc.keepalive_permit_without_calls", 1),
            ("grpc.http2.min_recv_ping_interval_without_data_ms", 10_000),
            # and find dead peers: ping an idle client every 2 min, drop it after 20 s
            ("grpc.keepalive_time_ms", 120_000),
            ("grpc.keepalive_timeout_ms", 20_000),
        ],
    )
    pb_grpc.add_TrajectoryServiceServicer_to_server(TrajectoryService(config), server)
    health_servicer = health.HealthServicer(experimental_non_blocking=True)
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    reflection.enable_server_reflection(
        (SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server)
    port = server.add_insecure_port(address)
    if port == 0:
        raise RuntimeError(f"could not bind {address}")
    server.start()
    for name in ("", SERVICE_NAME):
        health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)
    server.isochron_health = health_servicer  # for graceful_stop
    return server, port


def graceful_stop(server: grpc.Server, grace: float,
                  drain_delay: float = 0.0) -> threading.Event:
    """Health NOT_SERVING, ``drain_delay`` s later stop accepting; in-flight RPCs then get
    ``grace`` s to finish. Returns the event set when the server has stopped."""
    health_servicer = getattr(server, "isochron_health", None)
    if health_servicer is not None:
        health_servicer.enter_graceful_shutdown()
    if drain_delay > 0:
        time.sleep(drain_delay)
    return server.stop(grace)


def serve(config: ServerConfig | None = None, *, announce: bool = True,
          metrics_port: int | None = None, ready_fd: int | None = None) -> int:
    """Run one server until SIGTERM / SIGINT, then drain. Returns an exit status.

    ``ready_fd``: a pipe to write one byte to once the port is bound (the supervisor's
    children, which also share the port through SO_REUSEPORT).
    """
    config = config or ServerConfig()
    logs.configure(config.log_level)
    logger = logging.getLogger("isochron.server")
    stop = threading.Event()

    def on_signal(signum, _frame):
        logger.info("signal %s: draining", signal.Signals(signum).name,
                    extra={"fields": {"grace_s": config.grace_s}})
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    mport = config.metrics_port if metrics_port is None else metrics_port
    try:
        metrics.start(mport)
    except OSError as err:
        logger.error("metrics port %s unavailable: %s", mport, err)
        return 1
    try:
        server, port = create_server(config.address, config, reuse_port=ready_fd is not None)
    except RuntimeError as err:
        logger.error("cannot serve on %s: %s", config.address, err)
        return 1
    logger.info("listening", extra={"fields": {
        "port": port, "metrics_port": mport, "workers": config.workers,
        "max_concurrent_rpcs": config.max_concurrent_rpcs, "methods": list(METHODS)}})
    if announce:
        print(f"isochron listening on port {port}", flush=True)
    if ready_fd is not None:
        os.write(ready_fd, b"1")
    while not stop.wait(0.5):
        pass
    graceful_stop(server, config.grace_s, config.drain_delay_s).wait()
    logger.info("stopped")
    return 0


@contextlib.contextmanager
def _reserve_port(host: str, port: int):
    """Bind (not listen) a SO_REUSEPORT socket so every child binds the same port."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host.strip("[]"), port))
    try:
        yield sock.getsockname()[1]
    finally:
        sock.close()


def supervise(config: ServerConfig) -> int:
    """Fork ``config.processes`` servers on one port; restart crashed ones; forward SIGTERM.

    Forks before any gRPC object exists (gRPC's own multiprocessing pattern). Child ``i``
    serves metrics on ``metrics_port + i``.
    """
    logs.configure(config.log_level)
    logger = logging.getLogger("isochron.supervisor")
    stopping = threading.Event()
    children: dict[int, int] = {}  # pid -> index

    ready_r, ready_w = os.pipe()

    def spawn(index: int, port: int) -> None:
        pid = os.fork()
        if pid == 0:  # child
            status = 1
            try:
                os.close(ready_r)
                child = config.with_(port=port, processes=1)
                mport = config.metrics_port + index if config.metrics_port else 0
                status = serve(child, announce=False, metrics_port=mport, ready_fd=ready_w)
            finally:
                os._exit(status)
        children[pid] = index

    def forward(signum, _frame):
        stopping.set()
        for pid in list(children):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)

    signal.signal(signal.SIGTERM, forward)
    signal.signal(signal.SIGINT, forward)
    with _reserve_port(config.host, config.port) as port:
        for i in range(config.processes):
            spawn(i, port)
        # announce only once every child has bound the port
        ready = 0
        deadline = time.monotonic() + 120.0
        while ready < config.processes and children and time.monotonic() < deadline:
            readable, _, _ = select.select([ready_r], [], [], 0.5)
            if readable:
                ready += len(os.read(ready_r, config.processes - ready))
            pid, _status = os.waitpid(-1, os.WNOHANG)
            if pid:  # a server process died while starting: give up
                children.pop(pid, None)
                break
        if ready < config.processes:
            logger.error("only %s of %s server processes started", ready, config.processes)
            forward(signal.SIGTERM, None)
        logger.info("supervising", extra={"fields": {"port": port, "pids": list(children)}})
        if ready == config.processes:
            print(f"isochron listening on port {port} ({config.processes} processes)",
                  flush=True)
        while children:
            try:
                pid, status = os.wait()
            except ChildProcessError:
                break
            index = children.pop(pid, None)
            if index is None:
                continue
            code = os.waitstatus_to_exitcode(status)
            if not stopping.is_set():
                logger.error("server process %s exited with %s; restarting", pid, code)
                time.sleep(1.0)
                if not stopping.is_set():
                    spawn(index, port)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``isochron-server`` / ``python -m service.server``: flags and ISOCHRON_* env vars."""
    config = config_mod.from_args(argv)
    if config.processes > 1:
        return supervise(config)
    return serve(config)


if __name__ == "__main__":
    sys.exit(main())
