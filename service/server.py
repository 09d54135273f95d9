"""The Isochron gRPC server: TrajectoryService, health, reflection, metrics, shutdown.

The service only translates and validates (:mod:`service.validate`, :mod:`service.convert`);
planning is :func:`solvers.plan.plan`, run in a pool of solver worker processes
(:mod:`service.workers`, the job itself in :mod:`service.jobs`; a joint-space Plan's
methods side by side in the idle ones, :mod:`service.plans`). This process, the front
end, answers health, reflection, ListRobots, ListMethods and bad input itself, within
milliseconds however busy the solvers are; solver calls (Plan, Sample) pass admission
control (:mod:`service.admission`) and then wait for a worker. Per-call plumbing (request
id, headers only with the answer, rich errors, metrics, log line) is :mod:`service.calls`.

A solver call's time is bounded by the client's deadline and by the server's own cap
(``--max-request``), whichever comes first: past it the worker is stopped (killed if it
does not stop by itself) and the call answered DEADLINE_EXCEEDED, or RESOURCE_EXHAUSTED
(TIME_CAP_EXCEEDED) when the cap was the bound. A cancelled call stops its worker too.

The server carries the standard health service (``""`` and ``isochron.v1.TrajectoryService``)
and server reflection. On SIGTERM / SIGINT health goes NOT_SERVING, health Watch streams
end, ``server.stop(grace)`` lets in-flight RPCs finish and refuses new ones, then the workers
stop. TLS / mutual TLS by ``--tls-cert``, ``--tls-key``, ``--tls-client-ca``.

Entry points: ``python -m service.server`` / ``isochron-server`` (:func:`main`),
:func:`serve`, and :func:`create_server` for tests and embedding.
"""

from __future__ import annotations

import logging
import math
import signal
import sys
import threading
import time
from concurrent import futures

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc

from service import config as config_mod
from service import (
    convert,
    errors,
    given,
    jobs,
    logs,
    metrics,
    outcomes,
    plans,
    reflection,
    robots,
    sampling,
    validate,
    workers,
)
from service.admission import Admission
from service.calls import Call, UnknownMethods, service_handler
from service.calls import stream as _stream
from service.calls import unary as _unary
from service.config import ServerConfig
from service.errors import ServiceError
from solvers.methods import METHODS
from solvers.trajectory import Trajectory

log = logging.getLogger("isochron.rpc")

#: full name of the service, as health and reflection know it
SERVICE_NAME = pb.DESCRIPTOR.services_by_name["TrajectoryService"].full_name
#: front-end threads beyond the solver-call cap, for the calls that never wait for a worker
FAST_THREADS = 16
__all__ = ["Call", "SERVICE_NAME", "TrajectoryService", "create_server", "graceful_stop",
           "main", "serve"]


# --------------------------------------------------------------------------- per-call
class _Budget:
    """A solver call's time: the client's deadline and the server's cap, and which binds."""

    def __init__(self, context: grpc.ServicerContext, cap_s: float) -> None:
        now = time.monotonic()
        remaining = context.time_remaining()
        self.client_until = (now + remaining if remaining is not None
                             and math.isfinite(remaining) and remaining < 1e7 else None)
        self.cap_s = cap_s
        cap_until = now + cap_s
        self.capped = self.client_until is None or cap_until < self.client_until
        self.until = cap_until if self.capped else self.client_until
        self.context = context

    def pool_budget(self) -> workers.Budget:
        return workers.Budget(self.until, self.context.is_active)

    def client_expired(self) -> bool:
        return self.client_until is not None and time.monotonic() >= self.client_until - 1e-3

    def stopped(self) -> ServiceError:
        """The answer for a call whose time ran out or that the client cancelled."""
        if self.client_expired():
            return ServiceError(grpc.StatusCode.DEADLINE_EXCEEDED, errors.DEADLINE_EXCEEDED,
                                "the deadline passed before the plan was complete")
        if not self.context.is_active():
            return ServiceError(grpc.StatusCode.CANCELLED, errors.CANCELLED,
                                "the call was cancelled")
        if self.capped and time.monotonic() >= self.until - 1e-3:
            return ServiceError(
                grpc.StatusCode.RESOURCE_EXHAUSTED, errors.TIME_CAP_EXCEEDED,
                f"the request took longer than the server's cap of {self.cap_s:g} s per "
                "call; ask for less (fewer waypoints or methods, coarser options)",
                metadata={"max_request_s": f"{self.cap_s:g}"})
        return ServiceError(grpc.StatusCode.DEADLINE_EXCEEDED, errors.DEADLINE_EXCEEDED,
                            "the deadline passed before the plan was complete")


# --------------------------------------------------------------------------- service
class TrajectoryService(pb_grpc.TrajectoryServiceServicer):
    """The v1 TrajectoryService: validate, hand solver work to the pool, encode, stream."""

    def __init__(self, config: ServerConfig, pool: workers.WorkerPool | None = None) -> None:
        self.config = config
        self.pool = pool
        self.admission = Admission(config.max_concurrent_rpcs,
                                   pool.size if pool else 1)
        self.costs = plans.MethodCosts()

    def _solve(self, jobs_for, most: int, context, call: Call) -> list:
        """Run the jobs ``jobs_for(k, slot)`` gives (``service.jobs.<name>``, args, and the
        items they share) in ``k`` of at most ``most`` workers
        (:meth:`service.workers.WorkerPool.run_spread`) within the call's time budget; their
        results."""
        if self.pool is None:
            raise ServiceError(grpc.StatusCode.UNAVAILABLE, errors.SHUTTING_DOWN,
                               "no solver workers in this server")
        budget = _Budget(context, self.config.max_request_s)
        start = time.perf_counter()
        try:
            out = self.pool.run_spread(jobs_for, budget.pool_budget(), most)
        except (outcomes.Expired, outcomes.Cancelled) as err:
            raise budget.stopped() from err
        except outcomes.MemoryCapExceeded as err:
            raise ServiceError(
                grpc.StatusCode.RESOURCE_EXHAUSTED, errors.MEMORY_CAP_EXCEEDED,
                f"the solve needed more memory than the server's cap of "
                f"{self.config.worker_memory_mb} MiB per worker ({err}); ask for less",
                metadata={"worker_memory_mb": str(self.config.worker_memory_mb)}) from err
        except outcomes.WorkerCrashed as err:
            raise ServiceError(
                grpc.StatusCode.UNAVAILABLE, errors.WORKER_CRASHED,
                f"{err}; the call may be retried", retry_after=0.1) from err
        except outcomes.Closed as err:
            raise ServiceError(grpc.StatusCode.UNAVAILABLE, errors.SHUTTING_DOWN,
                               "the server is shutting down; retry on another replica") \
                from err
        except outcomes.JobFailed as err:
            if err.kind == "error":
                raise errors.from_tuple(err.payload) from None
            if err.kind == "cancelled":
                raise budget.stopped() from None
            call.fields["worker_trace"] = err.payload
            raise RuntimeError(f"solver worker: {err.payload.splitlines()[0]}") from None
        self.admission.observe_solve(time.perf_counter() - start)
        return out

    @staticmethod
    def _count_methods(stats) -> None:
        for method, status, reason, seconds in stats:
            metrics.observe_method(method, status, reason, seconds)

    @_unary("Plan")
    def Plan(self, request, context, call):  # noqa: N802 - gRPC method name
        inp = validate.validate_plan(request, self.config)  # bad input: no slot, no worker
        call.fields["waypoints"] = len(inp.positions) if inp.positions is not None else 0
        spread = plans.Spread(inp, jobs.plan_payload(inp, request), self.costs)
        most = plans.most_workers(inp, self.config, self.pool.size if self.pool else 1)
        with self.admission.slot():
            parts = self._solve(spread.jobs, most, context, call)
        body, stats = spread.answer(parts, call.request_id, self.config.max_response_bytes)
        self._count_methods(stats)
        call.fields["methods"] = [s[0] for s in stats]
        call.fields["workers"] = len(parts)
        call.fields["response_bytes"] = len(body)
        return body

    @_stream("Sample")
    def Sample(self, request, context, call):  # noqa: N802 - gRPC method name
        if request.HasField("trajectory") and not request.HasField("plan") \
                and not request.method:
            yield from self._sample_given(request, context, call)
            return
        s = validate.validate_sample(request, self.config)
        call.fields["method"] = s.method
        with self.admission.slot():
            job = ("sample_solve", (request.SerializeToString(),))
            (encoded, arrays, stats), = self._solve(lambda _k, _slot: ([job], 0), 1, context,
                                                     call)
            self._count_methods(stats)
            result = pb.MethodResult.FromString(encoded)
            yield from sampling.stream(Trajectory(*arrays), result, list(s.plan.joint_names),
                                       s.period, s.chunk_size, self.config, context, call)

    def _sample_given(self, request, context, call):
        """Sample the trajectory the request carries: no solve, no worker."""
        names, traj = given.validate_given(request.trajectory, self.config)
        period, chunk = validate.sample_period_and_chunk(
            request, validate.DEFAULT_SAMPLE_PERIOD_S, len(names), self.config)
        call.fields["method"] = "(given)"
        with self.admission.slot():
            yield from sampling.stream(traj, None, names, period, chunk, self.config,
                                       context, call)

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


# --------------------------------------------------------------------------- server
class _Health(health.HealthServicer):
    """The standard health service, plus ending every open Watch stream at shutdown; every
    Check counted in the metrics."""

    def Check(self, request, context):  # noqa: N802 - the gRPC method name
        with metrics.counted("Check", context):
            return super().Check(request, context)

    def end_watches(self) -> None:
        with self._lock:  # the parent's registry of open Watch streams
            callbacks = [cb for cbs in self._send_response_callbacks.values() for cb in cbs]
        for callback in callbacks:
            callback(None)  # None ends the stream (non-blocking Watch)


class IsochronServer:
    """A started gRPC server and its solver workers; ``stop`` stops both.

    Everything else is the ``grpc.Server``'s (attribute access is passed on).
    """

    def __init__(self, server: grpc.Server, pool: workers.WorkerPool, health_: _Health,
                 config: ServerConfig) -> None:
        self.grpc_server = server
        self.pool = pool
        self.health = health_
        self.config = config

    def __getattr__(self, name):
        return getattr(self.grpc_server, name)

    def stop(self, grace: float | None) -> threading.Event:
        """Stop accepting; in-flight calls get ``grace`` s; then the workers end."""
        self.health.end_watches()
        stopped = self.grpc_server.stop(grace)
        done = threading.Event()

        def finish() -> None:
            stopped.wait()
            self.pool.kill_all()
            done.set()

        threading.Thread(target=finish, daemon=True, name="isochron-stop").start()
        return done


def _server_credentials(config: ServerConfig) -> grpc.ServerCredentials | None:
    """TLS (and mutual TLS) credentials from the configured PEM files, or None."""
    if not config.tls:
        return None

    def read(path: str) -> bytes:
        try:
            with open(path, "rb") as f:
                return f.read()
        except OSError as err:
            raise RuntimeError(f"cannot read {path}: {err}") from err

    client_ca = read(config.tls_client_ca) if config.tls_client_ca else None
    return grpc.ssl_server_credentials(
        [(read(config.tls_key), read(config.tls_cert))], root_certificates=client_ca,
        require_client_auth=client_ca is not None)


def create_server(address: str = "[::]:0",
                  config: ServerConfig | None = None) -> tuple[IsochronServer, int]:
    """Start the solver workers and a server on ``address``; returns it and the bound port.

    Stop it with :func:`graceful_stop` (health NOT_SERVING first) or ``server.stop(grace)``.
    No metrics endpoint is started here (see :func:`serve`). A port already in use is an
    error (RuntimeError) rather than silently shared (no SO_REUSEPORT: one front end per
    port, its workers give the parallelism). A worker that fails to start is a RuntimeError
    too.
    """
    config = config or ServerConfig()
    credentials = _server_credentials(config)
    pool = workers.WorkerPool(config.solver_workers, config.worker_memory_mb * 1024 * 1024,
                              shared=(config,))
    # every solver call in flight holds a thread; the fast calls keep FAST_THREADS of their
    # own, so health and listing never wait behind solves
    threads = (config.max_concurrent_rpcs or 64) + FAST_THREADS
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=threads, thread_name_prefix="isochron-rpc"),
        options=[
            ("grpc.max_receive_message_length", config.max_message_bytes),
            ("grpc.max_send_message_length", -1),
            ("grpc.so_reuseport", 0),
            # cell controllers keep idle connections alive with pings: allow one per 10 s
            ("grpc.keepalive_permit_without_calls", 1),
            ("grpc.http2.min_recv_ping_interval_without_data_ms", 10_000),
            # and find dead peers: ping an idle client every 2 min, drop it after 20 s
            ("grpc.keepalive_time_ms", 120_000),
            ("grpc.keepalive_timeout_ms", 20_000),
        ],
    )
    servicer = TrajectoryService(config, pool)
    server.add_generic_rpc_handlers((service_handler(
        pb.DESCRIPTOR.services_by_name["TrajectoryService"], servicer),))
    health_servicer = _Health(experimental_non_blocking=True)
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    reflection.enable(server, (SERVICE_NAME, health.SERVICE_NAME))
    server.add_generic_rpc_handlers((UnknownMethods(),))
    try:
        port = (server.add_secure_port(address, credentials) if credentials
                else server.add_insecure_port(address))
    except RuntimeError:
        port = 0
    if port == 0:
        pool.kill_all()
        raise RuntimeError(f"could not bind {address}")
    server.start()
    for name in ("", SERVICE_NAME):
        health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)
    return IsochronServer(server, pool, health_servicer, config), port


def graceful_stop(server: IsochronServer, grace: float,
                  drain_delay: float = 0.0) -> threading.Event:
    """Health NOT_SERVING, ``drain_delay`` s later stop accepting (health Watch streams
    end); in-flight RPCs then get ``grace`` s to finish. Returns the event set when the
    server and its workers have stopped."""
    server.health.enter_graceful_shutdown()
    if drain_delay > 0:
        time.sleep(drain_delay)
    return server.stop(grace)


def serve(config: ServerConfig | None = None, *, announce: bool = True) -> int:
    """Run one server until SIGTERM / SIGINT, then drain. Returns an exit status (1 when
    the metrics port, the gRPC port or a solver worker cannot be had)."""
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
    mport = config.metrics_port
    try:
        metrics.start(mport, config.host)
    except OSError as err:
        logger.error("metrics port %s unavailable: %s", mport, err)
        return 1
    try:
        server, port = create_server(config.address, config)
    except RuntimeError as err:
        logger.error("cannot serve on %s: %s", config.address, err)
        return 1
    logger.info("listening", extra={"fields": {
        "port": port, "metrics_port": mport, "workers": server.pool.size,
        "worker_pids": server.pool.pids, "max_concurrent_rpcs": config.max_concurrent_rpcs,
        "tls": config.tls, "mutual_tls": bool(config.tls_client_ca),
        "methods": list(METHODS)}})
    if announce:
        print(f"isochron listening on port {port}", flush=True)
    while not stop.wait(0.5):
        pass
    graceful_stop(server, config.grace_s, config.drain_delay_s).wait()
    logger.info("stopped")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``isochron-server`` / ``python -m service.server``: flags and ISOCHRON_* env vars."""
    return serve(config_mod.from_args(argv))


if __name__ == "__main__":
    sys.exit(main())
