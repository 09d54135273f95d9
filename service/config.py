"""Server configuration: flags, environment variables (``ISOCHRON_*``) and defaults.

Precedence: command-line flag > environment variable > default. Every setting has both, e.g.
``--port`` / ``ISOCHRON_PORT``, ``--max-concurrent-rpcs`` / ``ISOCHRON_MAX_CONCURRENT_RPCS``.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace


@dataclass(frozen=True)
class ServerConfig:
    """Everything the server can be told.

    Attributes
    ----------
    host : bind address (``[::]`` = every interface, IPv4 and IPv6)
    port : gRPC port; 0 picks a free one (printed on stdout at start)
    workers : solver worker processes behind the front end (0 = one per core available:
        the process's CPU affinity, capped by a cgroup v2 CPU quota)
    plan_workers : most solver workers one joint-space Plan's methods run on side by side,
        when that many are idle and no other call waits for one (0 = every worker; 1 = one
        worker a Plan)
    max_concurrent_rpcs : solver calls (Plan, Sample) in flight per process, running in a
        worker or queued for one; more are answered RESOURCE_EXHAUSTED (reason OVERLOADED,
        with a retry hint). Health, reflection, ListRobots, ListMethods and bad input never
        count. 0 = unbounded
    max_request_s : the server's own cap on one solver call's time, s, applied when the
        client sets no deadline or a longer one (RESOURCE_EXHAUSTED, TIME_CAP_EXCEEDED)
    worker_memory_mb : resident memory a solver worker may reach during a call, MiB; past it
        the worker is killed and replaced (RESOURCE_EXHAUSTED, MEMORY_CAP_EXCEEDED). 0 = none
    max_waypoints, max_joints : request caps (INVALID_ARGUMENT, reason REQUEST_TOO_LARGE)
    max_samples : cap on the samples of one Sample stream (reason TOO_MANY_SAMPLES)
    max_grid_points : cap on any method option whose name contains ``grid``
    max_abs_position : cap on |joint position|, rad or m (POSITION_OUT_OF_RANGE beyond)
    max_chunk_size : cap on SampleRequest.chunk_size
    max_message_bytes : largest request accepted (gRPC receive limit), in bytes
    max_response_bytes : largest Plan response sent (RESOURCE_EXHAUSTED beyond, reason
        RESPONSE_TOO_LARGE); clients must raise their own receive limit (gRPC default
        4 MiB) for responses above 4 MiB, or stream with Sample
    metrics_port : Prometheus /metrics port (process i of N serves metrics_port + i);
        0 = no metrics endpoint
    log_level : DEBUG, INFO, WARNING, ERROR
    grace_s : on SIGTERM, how long in-flight RPCs may still run, in s
    drain_delay_s : on SIGTERM, how long health reports NOT_SERVING while RPCs are still
        accepted (time for a load balancer to take the replica out), in s, before the grace
    tls_cert, tls_key : PEM files of the server certificate (chain) and its key; both set =
        TLS for every service (health and reflection too); empty = plaintext
    tls_client_ca : PEM file of the CA that signs client certificates; set = mutual TLS
        (a client without a valid certificate is refused)
    """

    host: str = "[::]"
    port: int = 50051
    workers: int = 0
    plan_workers: int = 0
    max_concurrent_rpcs: int = 32
    max_request_s: float = 60.0
    worker_memory_mb: int = 2048
    max_waypoints: int = 10_000
    max_joints: int = 64
    max_samples: int = 2_000_000
    max_grid_points: int = 100_000
    max_abs_position: float = 1e4
    max_chunk_size: int = 10_000
    max_message_bytes: int = 16 * 1024 * 1024
    max_response_bytes: int = 64 * 1024 * 1024
    metrics_port: int = 9090
    log_level: str = "INFO"
    grace_s: float = 10.0
    drain_delay_s: float = 0.0
    tls_cert: str = ""
    tls_key: str = ""
    tls_client_ca: str = ""

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    @property
    def solver_workers(self) -> int:
        """Worker processes to start: ``workers``, or one per core available (the cores
        this process may run on, fewer when a cgroup CPU quota allows less)."""
        if self.workers > 0:
            return self.workers
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            cores = os.cpu_count() or 1
        quota = cgroup_cpu_quota()
        if quota is not None:
            cores = min(cores, math.ceil(quota))
        return max(1, cores)

    @property
    def tls(self) -> bool:
        return bool(self.tls_cert or self.tls_key)

    def with_(self, **changes) -> ServerConfig:
        return replace(self, **changes)


def cgroup_cpu_quota(path: str = "/sys/fs/cgroup/cpu.max") -> float | None:
    """CPUs a cgroup v2 quota grants this process (``cpu.max``: "quota period"), or None
    when there is no quota (or no cgroup v2)."""
    try:
        with open(path) as f:
            quota, period = f.read().split()[:2]
    except (OSError, ValueError):
        return None
    if quota == "max":
        return None
    try:
        return max(float(quota) / float(period), 0.0)
    except (ValueError, ZeroDivisionError):
        return None


_HELP = {
    "host": "bind address",
    "port": "gRPC port (0: pick a free one)",
    "workers": "solver worker processes (0: one per core)",
    "plan_workers": "most idle workers one joint-space Plan's methods are spread over (0: "
                    "every worker; 1: one a Plan)",
    "max_concurrent_rpcs": "solver calls in flight (running or queued) per process before "
                           "RESOURCE_EXHAUSTED (0: no cap)",
    "max_request_s": "cap on one solver call's time in s, whatever the client's deadline",
    "worker_memory_mb": "resident MiB a solver worker may reach before it is replaced "
                        "(0: no cap)",
    "max_waypoints": "cap on waypoints per request",
    "max_joints": "cap on joints per request",
    "max_samples": "cap on samples per Sample stream",
    "max_grid_points": "cap on grid-point options",
    "max_abs_position": "cap on |joint position| in rad or m (larger moves make some "
                        "solvers' automatic grids unboundedly large)",
    "max_chunk_size": "cap on points per streamed chunk",
    "max_message_bytes": "largest request in bytes",
    "max_response_bytes": "largest Plan response in bytes",
    "metrics_port": "Prometheus port (0: off; process i serves port + i)",
    "log_level": "DEBUG, INFO, WARNING or ERROR",
    "grace_s": "shutdown grace in s",
    "drain_delay_s": "NOT_SERVING time before the grace starts, in s",
    "tls_cert": "PEM server certificate chain (with --tls-key: TLS)",
    "tls_key": "PEM private key of the server certificate",
    "tls_client_ca": "PEM CA of client certificates (set: mutual TLS, certificates required)",
}


def env_name(name: str) -> str:
    return "ISOCHRON_" + name.upper().removesuffix("_S")


def from_args(argv: Sequence[str] | None = None,
              environ: Mapping[str, str] | None = None) -> ServerConfig:
    """Parse flags over environment variables over defaults."""
    environ = os.environ if environ is None else environ
    base = ServerConfig()
    values = {}
    for f in fields(ServerConfig):
        raw = environ.get(env_name(f.name))
        if raw is not None and raw != "":
            kind = type(getattr(base, f.name))
            try:
                values[f.name] = kind(raw)
            except ValueError as err:
                raise SystemExit(f"{env_name(f.name)}={raw!r}: not a valid {kind.__name__}") \
                    from err
    env_config = replace(base, **values)
    parser = argparse.ArgumentParser(
        prog="isochron-server",
        description="Isochron gRPC trajectory service. Every flag also reads ISOCHRON_<NAME>.")
    for f in fields(ServerConfig):
        default = getattr(env_config, f.name)
        flag = "--" + f.name.removesuffix("_s").replace("_", "-")
        parser.add_argument(flag, dest=f.name, type=type(default), default=default,
                            help=f"{_HELP[f.name]} (env {env_name(f.name)}, default {default})")
    ns = parser.parse_args(argv)
    config = replace(env_config, **vars(ns))
    if config.workers < 0:
        parser.error("--workers must be at least 0")
    if config.plan_workers < 0:
        parser.error("--plan-workers must be at least 0")
    if bool(config.tls_cert) != bool(config.tls_key):
        parser.error("--tls-cert and --tls-key go together")
    if config.tls_client_ca and not config.tls:
        parser.error("--tls-client-ca needs --tls-cert and --tls-key")
    if config.max_request_s <= 0:
        parser.error("--max-request must be positive")
    return config
