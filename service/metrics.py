"""Prometheus metrics: per RPC and status code, and per solver method and outcome.

- ``isochron_rpc_total{rpc, code}``: every RPC answered, by method (Plan, Sample, ...) and
  final gRPC status code name -- admission refusals, undecodable requests and unknown
  methods (``rpc="unknown"``, UNIMPLEMENTED) included, and the health service's ``Check`` and
  reflection's ``ServerReflectionInfo`` (:func:`counted`);
- ``isochron_rpc_latency_seconds{rpc, code}``: wall time of each RPC, in s;
- ``isochron_rpc_in_flight{rpc}``: RPCs being served now;
- ``isochron_method_results_total{method, status, reason}``: solver method outcomes;
- ``isochron_method_solve_seconds{method}``: wall time inside each solver method, in s;
- ``isochron_samples_streamed_total``: samples sent by Sample;
- ``isochron_workers_busy``, ``isochron_workers_queued``: solver worker processes running a
  job, calls waiting for one;
- ``isochron_worker_restarts_total{reason}``: workers killed or died and replaced
  (deadline, cancelled, memory, crashed).

Served on the metrics port by :func:`start` (plain HTTP ``/metrics``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from prometheus_client import Counter, Gauge, Histogram, start_http_server

_LATENCY_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0,
                    10.0, 30.0, 60.0)

RPCS = Counter("isochron_rpc", "RPCs answered, by RPC and status code", ["rpc", "code"])
RPC_LATENCY = Histogram("isochron_rpc_latency_seconds", "RPC wall time in s", ["rpc", "code"],
                        buckets=_LATENCY_BUCKETS)
IN_FLIGHT = Gauge("isochron_rpc_in_flight", "RPCs being served", ["rpc"])
METHOD_RESULTS = Counter("isochron_method_results", "Solver method outcomes",
                         ["method", "status", "reason"])
METHOD_SECONDS = Histogram("isochron_method_solve_seconds", "Wall time in a solver method, s",
                           ["method"], buckets=_LATENCY_BUCKETS)
SAMPLES = Counter("isochron_samples_streamed", "Samples sent by Sample streams")
WORKERS_BUSY = Gauge("isochron_workers_busy", "Solver worker processes running a job")
WORKERS_QUEUED = Gauge("isochron_workers_queued", "Calls waiting for a solver worker")
WORKER_RESTARTS = Counter("isochron_worker_restarts", "Solver workers replaced, by reason",
                          ["reason"])


#: the labelled children already looked up (``labels()`` takes a lock and builds its key
#: on every call; a Plan counts a dozen of them)
_CHILDREN: dict[tuple, object] = {}


def _child(metric, *labels: str):
    """``metric.labels(*labels)``, looked up once."""
    key = (metric, labels)
    found = _CHILDREN.get(key)
    return found if found is not None else _CHILDREN.setdefault(key, metric.labels(*labels))


def in_flight(rpc: str):
    """The ``isochron_rpc_in_flight`` gauge of ``rpc``."""
    return _child(IN_FLIGHT, rpc)


def observe_rpc(rpc: str, code: str, seconds: float) -> None:
    _child(RPCS, rpc, code).inc()
    _child(RPC_LATENCY, rpc, code).observe(seconds)


@contextmanager
def counted(rpc: str, context) -> Iterator[None]:
    """Count an RPC served by a stock servicer (health, reflection) with the code it ended
    with: the one its context was given, OK when none."""
    start = time.perf_counter()
    try:
        yield
    finally:
        code = context.code()
        observe_rpc(rpc, "OK" if code is None else code.name, time.perf_counter() - start)


def observe_method(method: str, status: str, reason: str, seconds: float) -> None:
    _child(METHOD_RESULTS, method, status, reason or "").inc()
    _child(METHOD_SECONDS, method).observe(seconds)


def start(port: int, host: str = "[::]"):
    """Serve /metrics on ``host``:``port`` (the gRPC bind address; 0: do nothing).
    Returns the HTTP server or None."""
    if not port:
        return None
    addr = host.strip("[]") or "::"
    server, _thread = start_http_server(port, addr=addr)
    return server
