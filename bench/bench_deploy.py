"""Multi-replica deployment: three replicas behind nginx (L7, per call) against client-side
round_robin, with one replica killed (SIGKILL) and one drained (SIGTERM) under load.

Run: ``python -m bench.bench_deploy`` (``--runs``, ``--load-s``, ``--concurrency``). Results go
to ``bench/results/deploy.json``; ``tests/deploy/test_multi_replica.py`` runs ``nginx`` and
``client`` and checks the goals. Loopback only. The replicas are processes
(``python -m service.server``), not containers: the Helm chart runs the same command and
flags in its pods.

Runs, each on three fresh replicas:

- **nginx**: Debian's nginx with ``deploy/nginx/isochron.conf`` (its upstream pointed at the
  replicas), load from ghz through it (one client connection; nginx spreads the calls). The
  drained replica first leaves the upstream (a reload) and gets ``--pre-stop`` s, then
  SIGTERM: what Kubernetes does (the endpoint goes, the chart's preStop sleep waits).
- **nginx_no_prestop**: the same, SIGTERM while nginx still sends the replica calls (nginx
  has no health checks of its own); the bench only reports what that loses.
- **client**: the Python client (:class:`isochron_client.IsochronClient`) with a
  ``round_robin`` service config over ``ipv4:127.0.0.1:p1,127.0.0.1:p2,127.0.0.1:p3``, a
  retry policy for UNAVAILABLE and client-side health checking, load from threads; SIGTERM
  straight away (the replica's NOT_SERVING takes it out of the rotation).

At ``--kill-at`` s replica 0 gets SIGKILL; at ``--drain-at`` s replica 1 is drained (NOT_SERVING
for ``--drain-delay``, then ``--grace`` for calls in flight). Counted: calls per replica from
each replica's Prometheus ``/metrics`` (the killed one's scraped just before the kill, the
drained one's until it exits) and from its JSON log (one line per answered call, with the
request id), failed calls with their codes and messages, and which of them had started before
the killed replica was gone (nginx's access log gives each call's upstreams and times; the
client records its own). Goals: no call fails that had not started on the killed replica;
the drained replica, under load until its drain began, loses none and exits 0.
"""

from __future__ import annotations

import argparse
import calendar
import contextlib
import functools
import http.client
import json
import os
import platform
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections import Counter
from concurrent import futures
from pathlib import Path

import grpc
from google.protobuf import json_format
from grpc_health.v1 import health_pb2, health_pb2_grpc
from isochron.v1 import isochron_pb2 as pb

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "deploy.json"
NGINX_CONF = ROOT / "deploy" / "nginx" / "isochron.conf"
PROTO = ROOT / "proto"
SERVICE = "isochron.v1.TrajectoryService"

#: the client-side alternative's service config: round_robin over every address, calls that
#: got UNAVAILABLE retried (on another replica: the failed one is out of the rotation), and
#: replicas whose health says NOT_SERVING (draining) taken out of the rotation at once
CLIENT_SERVICE_CONFIG = {
    "loadBalancingConfig": [{"round_robin": {}}],
    "healthCheckConfig": {"serviceName": ""},
    "methodConfig": [{
        "name": [{"service": SERVICE}],
        "retryPolicy": {"maxAttempts": 3, "initialBackoff": "0.05s", "maxBackoff": "0.5s",
                        "backoffMultiplier": 2, "retryableStatusCodes": ["UNAVAILABLE"]},
    }],
}


def tool(name: str) -> str | None:
    local = ROOT / ".tools" / "bin" / name
    if local.exists():
        return str(local)
    return shutil.which(name) or (f"/usr/sbin/{name}" if Path(f"/usr/sbin/{name}").exists()
                                  else None)


def plan_request() -> pb.PlanRequest:
    """A light but real Plan (3 joints, 4 waypoints, two methods): a few tens of ms per call,
    so each replica has calls in flight whenever it is killed or drained."""
    rows = [[0.0, 0.0, 0.0], [0.4, -0.3, 0.5], [0.9, 0.1, 0.2], [0.5, 0.6, -0.4]]
    names = ["j0", "j1", "j2"]
    req = pb.PlanRequest(
        joint_waypoints=pb.JointWaypoints(
            joint_names=names, points=[pb.JointPoint(positions=r) for r in rows]),
        methods=["trapezoid", "sinusoidal"], omit_trajectories=True)
    for n in names:
        req.limits.append(pb.JointLimits(joint_name=n, max_velocity=1.0, max_acceleration=2.0,
                                         max_jerk=10.0))
    return req


def free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


# --------------------------------------------------------------------------- replicas
class PortTaken(RuntimeError):
    """A server exited because one of its ports was taken between choosing and binding."""


def port_taken(log: str) -> bool:
    """``python -m service.server``'s log says it exited for a port it could not bind (the
    metrics port: the OS error; the gRPC port: the server's own message)."""
    return "Address already in use" in log or "could not bind" in log


class Replica:
    """One ``python -m service.server`` process on 127.0.0.1 with its own metrics port."""

    def __init__(self, index: int, workdir: Path, ports: tuple[int, int], *, grace: float,
                 drain_delay: float, workers: int) -> None:
        self.index = index
        self.port, self.metrics_port = ports
        self.address = f"127.0.0.1:{self.port}"
        self.log_path = workdir / f"replica{index}.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.server", "--host", "127.0.0.1",
             "--port", str(self.port), "--metrics-port", str(self.metrics_port),
             "--workers", str(workers), "--grace", str(grace),
             "--drain-delay", str(drain_delay), "--log-level", "INFO"],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=self._log)
        self.last_scrape: dict | None = None
        self.signalled_at: float | None = None

    def wait_serving(self, timeout: float) -> None:
        end = time.monotonic() + timeout
        with grpc.insecure_channel(self.address) as channel:
            stub = health_pb2_grpc.HealthStub(channel)
            while True:
                if self.proc.poll() is not None:
                    log = self.log_path.read_text()
                    error = PortTaken if port_taken(log) else RuntimeError
                    raise error(f"replica {self.index} exited with {self.proc.returncode}"
                                f": {log[-2000:]}")
                try:
                    reply = stub.Check(health_pb2.HealthCheckRequest(), timeout=1.0)
                    if reply.status == health_pb2.HealthCheckResponse.SERVING:
                        return
                except grpc.RpcError:
                    pass
                if time.monotonic() > end:
                    raise RuntimeError(f"replica {self.index} not serving after {timeout} s")
                time.sleep(0.2)

    def scrape(self) -> dict | None:
        """Plan calls answered (by code) and in flight, from the replica's /metrics."""
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.metrics_port}/metrics",
                                        timeout=1.0) as r:
                text = r.read().decode()
        except (OSError, http.client.HTTPException):  # (a replica closing mid-answer too)
            return None
        answered: dict[str, float] = {}
        in_flight = 0.0
        for line in text.splitlines():
            m = re.match(r'isochron_rpc_total\{code="(\w+)",rpc="Plan"\} ([0-9.e+]+)', line)
            if m:
                answered[m.group(1)] = float(m.group(2))
            m = re.match(r'isochron_rpc_in_flight\{rpc="Plan"\} ([0-9.e+]+)', line)
            if m:
                in_flight = float(m.group(1))
        self.last_scrape = {"answered": {k: int(v) for k, v in answered.items()},
                            "in_flight": int(in_flight), "at": time.time()}
        return self.last_scrape

    def logged_calls(self) -> list[dict]:
        """The replica's own record: one JSON line per answered call."""
        calls = []
        for line in self.log_path.read_text().splitlines():
            with contextlib.suppress(ValueError):
                rec = json.loads(line)
                if rec.get("rpc") == "Plan" and "code" in rec:
                    calls.append(rec)
        return calls

    def signal(self, signum: int) -> None:
        self.signalled_at = time.time()
        self.proc.send_signal(signum)

    def close(self) -> int | None:
        if self.proc.poll() is None:
            self.proc.kill()
        code = self.proc.wait(timeout=30)
        self._log.close()
        return code


def start_replicas(workdir: Path, n: int, attempts: int = 5, **kwargs) -> list[Replica]:
    """``n`` serving replicas on distinct free ports. A port is only known free when it is
    chosen: another process (or an outgoing connection's ephemeral port) can take it before
    the replica binds it. A replica that exits for that reason is started again on new ports,
    up to ``attempts`` times."""
    ports = free_ports(2 * n)
    replicas = [Replica(i, workdir, (ports[2 * i], ports[2 * i + 1]), **kwargs)
                for i in range(n)]
    try:
        for i in range(n):
            for attempt in range(attempts):
                try:
                    replicas[i].wait_serving(120.0)
                    break
                except PortTaken:
                    replicas[i].close()
                    if attempt == attempts - 1:
                        raise
                    replicas[i] = Replica(i, workdir, tuple(free_ports(2)), **kwargs)
    except BaseException:
        for r in replicas:
            r.close()
        raise
    return replicas


class Faults(threading.Thread):
    """At ``kill_at`` s: scrape every replica, SIGKILL replica 0. At ``drain_at`` s: run
    ``pre_stop`` (take replica 1 out of the balancer, then wait, as Kubernetes' endpoint
    removal and the chart's preStop sleep do), scrape, SIGTERM replica 1, then scrape it until
    it exits."""

    def __init__(self, replicas: list[Replica], kill_at: float, drain_at: float,
                 pre_stop=None) -> None:
        super().__init__(daemon=True)
        self.replicas, self.kill_at, self.drain_at = replicas, kill_at, drain_at
        self.pre_stop = pre_stop
        self.at_kill: list[dict | None] = []
        self.at_drain: list[dict | None] = []
        self.kill_time = self.dead_time = self.drain_time = self.drain_s = None
        self.drain_begin = None
        self.t0 = time.monotonic()

    def _sleep_until(self, t: float) -> None:
        time.sleep(max(0.0, self.t0 + t - time.monotonic()))

    def run(self) -> None:
        killed, drained = self.replicas[0], self.replicas[1]
        self._sleep_until(self.kill_at)
        self.at_kill = [r.scrape() for r in self.replicas]
        killed.signal(signal.SIGKILL)
        self.kill_time = killed.signalled_at
        killed.proc.wait()  # gone: its sockets are closed, nothing reaches it any more
        self.dead_time = time.time()
        self._sleep_until(self.drain_at)
        self.drain_begin = time.time()  # it leaves the balancer, or gets SIGTERM, from now
        if self.pre_stop is not None:
            self.pre_stop(drained)
        self.at_drain = [r.scrape() for r in self.replicas]
        drained.signal(signal.SIGTERM)
        self.drain_time = drained.signalled_at
        while drained.proc.poll() is None:
            drained.scrape()
            time.sleep(0.05)
        self.drain_s = round(time.time() - self.drain_time, 2)


def replica_report(replicas: list[Replica], faults: Faults, failed_ids: set[str],
                   exit_codes: list[int | None]) -> list[dict]:
    out = []
    roles = ["killed (SIGKILL)", "drained (SIGTERM)"] + ["kept"] * (len(replicas) - 2)
    for r, role in zip(replicas, roles, strict=True):
        calls = r.logged_calls()
        codes = Counter(c["code"] for c in calls)
        after_term = before_drain = 0
        if r.signalled_at is not None and r.index == 1:
            after_term = sum(1 for c in calls if _ts(c["ts"]) >= r.signalled_at)
            before_drain = sum(1 for c in calls
                               if faults.drain_begin - 0.5 <= _ts(c["ts"]) < faults.drain_begin)
        out.append({
            "replica": r.index, "role": role, "address": r.address,
            "exit_code": exit_codes[r.index],
            "plans_answered_metrics": sum((r.last_scrape or {}).get("answered", {}).values()),
            "plans_answered_log": dict(codes),
            "plans_at_kill_metrics": sum(((faults.at_kill[r.index] or {})
                                          .get("answered", {})).values()),
            "in_flight_at_kill": (faults.at_kill[r.index] or {}).get("in_flight"),
            "in_flight_at_sigterm": (faults.at_drain[r.index] or {}).get("in_flight"),
            "answered_after_sigterm": after_term if r.index == 1 else None,
            "answered_in_the_last_0.5_s_before_its_drain": before_drain if r.index == 1 else None,
            "sigterm_to_exit_s": faults.drain_s if r.index == 1 else None,
            "failed_call_ids_in_its_log": sorted(failed_ids & {c.get("request_id")
                                                               for c in calls}),
        })
    return out


def _ts(iso: str) -> float:
    """Seconds since the epoch of an ISO time in UTC: a log line's ``ts`` (ms) or a ghz
    detail's ``timestamp`` (up to ns)."""
    base, _, frac = iso.rstrip("Z").partition(".")
    return calendar.timegm(time.strptime(base, "%Y-%m-%dT%H:%M:%S")) + float(f"0.{frac or 0}")


# grpc-go's error for a call it could not open because the connection was closing (GOAWAY):
# the call left the client for no server
NOT_SENT = "the connection is draining"


def refused_at_reload(details: list[dict], reload_at: float | None) -> dict:
    """ghz's calls that its own client failed at nginx's reload without sending them.

    On a reload nginx's old worker ends the client connection (GOAWAY); ghz's grpc-go client
    fails a call it opens in that instant with UNAVAILABLE "the connection is draining",
    before a byte of it reaches nginx (so nginx's access log has no line for it). A client
    that retries UNAVAILABLE, as ``IsochronClient`` does, sends it again."""
    refused = [d for d in details if NOT_SENT in (d.get("error") or "")]
    after = [round(_ts(d["timestamp"]) - reload_at, 4) for d in refused] if reload_at else []
    return {"count": len(refused), "s_after_reload": after}


def spread(counts: list[int]) -> float | None:
    return max(counts) / min(counts) if counts and min(counts) > 0 else None


# --------------------------------------------------------------------------- nginx + ghz
def nginx_config(workdir: Path, listen: int, upstreams: list[str]) -> Path:
    """The shipped deploy/nginx/isochron.conf with its upstream and port replaced, inside a
    minimal main configuration (foreground, logs in ``workdir``)."""
    site = NGINX_CONF.read_text()
    lines = [ln for ln in site.splitlines() if "# isochron replica" not in ln]
    at = next(i for i, ln in enumerate(lines) if ln.startswith("upstream isochron"))
    lines[at + 1:at + 1] = [f"    server {u} max_fails=1 fail_timeout=5s;" for u in upstreams]
    site = "\n".join(lines)
    site = re.sub(r"listen \d+ http2;", f"listen 127.0.0.1:{listen} http2;", site)
    site = site.replace("/var/log/nginx/isochron.log", str(workdir / "access.log"))
    conf = workdir / "nginx.conf"
    temp = workdir / "nginx-temp"
    temp.mkdir(exist_ok=True)
    conf.write_text(f"""worker_processes 1;
pid {workdir}/nginx.pid;
error_log {workdir}/error.log warn;
events {{ worker_connections 1024; }}
http {{
    client_body_temp_path {temp}/body;
    proxy_temp_path {temp}/proxy;
    fastcgi_temp_path {temp}/fastcgi;
    uwsgi_temp_path {temp}/uwsgi;
    scgi_temp_path {temp}/scgi;
{site}
}}
""")
    return conf


def protoset(workdir: Path) -> Path:
    out = workdir / "isochron.protoset"
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", "-I", str(PROTO),
                    "--include_imports", f"--descriptor_set_out={out}",
                    "isochron/v1/isochron.proto"], check=True, cwd=ROOT)
    return out


def parse_access_log(path: Path) -> list[dict]:
    calls = []
    pattern = re.compile(r'([0-9.]+) ([0-9.]+) (\d+) "([^"]*)" "([^"]*)" "([^"]*)" "([^"]*)" '
                         r'"([^"]*)"')
    for line in path.read_text().splitlines():
        m = pattern.match(line)
        if not m or "/Plan" not in m.group(8):
            continue
        end, took = float(m.group(1)), float(m.group(2))
        upstreams = [u.strip() for u in m.group(4).split(",") if u.strip() and u.strip() != "-"]
        calls.append({"start": end - took, "end": end, "status": int(m.group(3)),
                      "upstreams": upstreams, "upstream_status": m.group(5),
                      "grpc_status": m.group(6), "request_id": m.group(7)})
    return calls


def run_nginx(workdir: Path, args, *, pre_stop: bool = True) -> dict:
    """``pre_stop``: before its SIGTERM, the drained replica leaves nginx's upstream (a
    reload) and gets ``args.pre_stop`` s for the calls nginx had sent it; without it, nginx
    keeps sending calls until the replica refuses connections."""
    nginx, ghz = tool("nginx"), tool("ghz")
    if nginx is None or ghz is None:
        raise RuntimeError("needs nginx and ghz (make deploy-tools installs them)")
    replicas = start_replicas(workdir, 3, grace=args.grace, drain_delay=args.drain_delay,
                              workers=args.workers)
    (listen,) = free_ports(1)
    conf = nginx_config(workdir, listen, [r.address for r in replicas])
    proxy = subprocess.Popen([nginx, "-p", str(workdir), "-c", str(conf), "-g", "daemon off;"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait_port(listen, proxy, 10.0)
        request = workdir / "request.json"
        request.write_text(json_format.MessageToJson(plan_request()))
        ghz_out = workdir / "ghz.json"
        cmd = [ghz, "--insecure", "--protoset", str(protoset(workdir)),
               "--call", f"{SERVICE}.Plan", "-D", str(request),
               "-m", '{"x-request-id": "ghz-{{.RequestNumber}}"}',
               "-c", str(args.concurrency), "--connections", "1", "-z", f"{args.load_s}s",
               "--duration-stop", "wait", "-t", "30s", "--cpus", "1",
               "-O", "json", "-o", str(ghz_out), f"127.0.0.1:{listen}"]
        def leave_upstream(drained: Replica) -> None:
            nginx_config(workdir, listen, [r.address for r in replicas if r is not drained])
            proxy.send_signal(signal.SIGHUP)  # reload: new workers, old ones finish their calls
            time.sleep(args.pre_stop)

        faults = Faults(replicas, args.kill_at, args.drain_at,
                        leave_upstream if pre_stop else None)
        load = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        faults.start()
        _, ghz_err = load.communicate(timeout=args.load_s + 60)
        faults.join(timeout=args.grace + args.drain_delay + 30)
        for r in replicas[2:]:
            r.scrape()
        summary = json.loads(ghz_out.read_text())
    finally:
        proxy.send_signal(signal.SIGQUIT)  # graceful: nginx flushes its log
        try:
            proxy.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proxy.kill()
        codes = [r.proc.poll() for r in replicas]
        for r in replicas:
            r.close()
    calls = parse_access_log(workdir / "access.log")
    refused = refused_at_reload(summary.get("details") or [], faults.drain_begin if pre_stop
                                else None)
    killed = replicas[0].address
    failed = [c for c in calls if c["grpc_status"] not in ("0",)]
    failed_ids = {c["request_id"] for c in failed}
    explained = [c for c in failed
                 if c["upstreams"] and c["upstreams"][-1] == killed
                 and c["start"] <= faults.dead_time + 0.01]
    moved = [c for c in calls if len(c["upstreams"]) > 1 and c["grpc_status"] == "0"]
    per_replica = replica_report(replicas, faults, failed_ids, codes)
    status_dist = summary.get("statusCodeDistribution", {})
    return {
        "balancer": "nginx " + _nginx_version(nginx) + " (deploy/nginx/isochron.conf), "
                    "load from ghz over one connection",
        "drain": (f"the drained replica left the upstream (nginx reload) {args.pre_stop} s "
                  "before its SIGTERM" if pre_stop else
                  "SIGTERM while nginx still sent calls to the replica"),
        "replicas_are": "processes (python -m service.server), not containers",
        "ghz": {"calls": summary.get("count"), "status": status_dist,
                "errors": summary.get("errorDistribution", {}),
                "rps": summary.get("rps"), "average_latency_s": summary.get("average", 0) / 1e9,
                "stderr": ghz_err.decode()[-500:]},
        "calls_in_access_log": len(calls),
        "refused_by_the_client_at_the_reload": refused,
        "failed": len(failed),
        "failed_explained_by_kill": len(explained),
        "failed_calls": [{k: c[k] for k in ("request_id", "upstreams", "upstream_status",
                                            "grpc_status", "status")}
                         | {"started_s_before_gone": round(faults.dead_time - c["start"], 4)}
                         for c in failed],
        "moved_to_another_replica": len(moved),
        "calls_per_replica_log": {r.address: sum(1 for c in calls if c["upstreams"]
                                                 and c["upstreams"][-1] == r.address)
                                  for r in replicas},
        "replicas": per_replica,
        "spread_before_kill": spread([p["plans_at_kill_metrics"] for p in per_replica]),
        "exit_codes": codes,
        "kill_at_s": args.kill_at, "drain_at_s": args.drain_at, "concurrency": args.concurrency,
        "sigkill_to_gone_s": round(faults.dead_time - faults.kill_time, 4),
    }


def _nginx_version(nginx: str) -> str:
    out = subprocess.run([nginx, "-v"], capture_output=True, text=True)
    m = re.search(r"nginx/(\S+)", out.stderr)
    return m.group(1) if m else "?"


def _wait_port(port: int, proc: subprocess.Popen, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"nginx exited: {proc.stderr.read().decode()}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.05)
    raise RuntimeError(f"nginx not listening on {port}")


# --------------------------------------------------------------------------- client-side
def run_client(workdir: Path, args) -> dict:
    from isochron_client import IsochronClient, IsochronError

    replicas = start_replicas(workdir, 3, grace=args.grace, drain_delay=args.drain_delay,
                              workers=args.workers)
    target = "ipv4:" + ",".join(r.address for r in replicas)
    request = plan_request()
    records: list[dict] = []
    lock = threading.Lock()
    client = IsochronClient(target, timeout=30.0, options=[
        ("grpc.service_config", json.dumps(CLIENT_SERVICE_CONFIG))])
    try:
        client.wait_ready(30.0)
        stop_at = time.monotonic() + args.load_s

        def worker(w: int) -> None:
            i = 0
            while time.monotonic() < stop_at:
                rid = f"py-{w}-{i}"
                i += 1
                start = time.time()
                code, message = "OK", ""
                try:
                    client.plan(request, request_id=rid)
                except IsochronError as err:
                    code, message = err.code.name, str(err)[:300]
                with lock:
                    records.append({"request_id": rid, "start": start, "end": time.time(),
                                    "code": code, "message": message})

        faults = Faults(replicas, args.kill_at, args.drain_at)
        faults.start()
        with futures.ThreadPoolExecutor(args.concurrency) as pool:
            list(pool.map(worker, range(args.concurrency)))
        faults.join(timeout=args.grace + args.drain_delay + 30)
        for r in replicas[2:]:
            r.scrape()
    finally:
        client.close()
        codes = [r.proc.poll() for r in replicas]
        for r in replicas:
            r.close()
    failed = [c for c in records if c["code"] != "OK"]
    failed_ids = {c["request_id"] for c in failed}
    explained = [c for c in failed
                 if c["start"] <= faults.dead_time and c["end"] >= faults.kill_time]
    per_replica = replica_report(replicas, faults, failed_ids, codes)
    return {
        "balancer": "client-side round_robin (IsochronClient, grpc " + grpc.__version__
                    + ") over " + target + ", retry on UNAVAILABLE, health checking",
        "service_config": CLIENT_SERVICE_CONFIG,
        "replicas_are": "processes (python -m service.server), not containers",
        "calls": len(records),
        "calls_per_s": len(records) / args.load_s,
        "status": dict(Counter(c["code"] for c in records)),
        "errors": dict(Counter(c["message"] for c in failed)),
        "failed": len(failed),
        "failed_explained_by_kill": len(explained),
        "failed_calls": [{"request_id": c["request_id"], "code": c["code"],
                          "started_s_before_gone": round(faults.dead_time - c["start"], 4),
                          "ended_s_after_kill": round(c["end"] - faults.kill_time, 4)}
                         for c in failed],
        "replicas": per_replica,
        "spread_before_kill": spread([p["plans_at_kill_metrics"] for p in per_replica]),
        "exit_codes": codes,
        "kill_at_s": args.kill_at, "drain_at_s": args.drain_at, "concurrency": args.concurrency,
        "sigkill_to_gone_s": round(faults.dead_time - faults.kill_time, 4),
    }


# --------------------------------------------------------------------------- goals
def goals(run: dict) -> dict:
    """The goals of one run, each True or False, from the counts above."""
    drained = run["replicas"][1]
    return {
        # every failed call had started on the killed replica before the kill
        "only_calls_started_on_the_killed_replica_fail":
            run["failed"] == run["failed_explained_by_kill"],
        "failures_at_most_the_concurrency": run["failed"] <= run["concurrency"],
        "drained_replica_exits_0": run["exit_codes"][1] == 0,
        # it was under load when its drain began (so losing none means something)
        "drained_replica_was_under_load":
            drained["answered_in_the_last_0.5_s_before_its_drain"] > 0,
        "drained_replica_loses_none": not any(
            c.get("upstreams", [""])[-1:] == [drained["address"]]
            for c in run["failed_calls"]) and run["failed"] == run["failed_explained_by_kill"],
        "every_replica_took_calls_before_the_kill":
            all(p["plans_at_kill_metrics"] > 0 for p in run["replicas"]),
        # a call the load generator's client failed without sending it came in the second
        # after nginx's reload (its GOAWAY), and only if there was a reload
        "calls_not_sent_only_at_the_reload": _not_sent_at_reload(run),
    }


def _not_sent_at_reload(run: dict) -> bool:
    refused = run.get("refused_by_the_client_at_the_reload")
    if refused is None:  # the client-side run: its client retries UNAVAILABLE
        return True
    after = refused["s_after_reload"]
    return len(after) == refused["count"] and all(-0.05 <= t <= 1.0 for t in after)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--load-s", type=float, default=7.0, help="load duration per run, s")
    parser.add_argument("--kill-at", type=float, default=2.0, help="SIGKILL replica 0 at, s")
    parser.add_argument("--drain-at", type=float, default=4.0,
                        help="drain replica 1 (pre-stop, then SIGTERM) at, s")
    parser.add_argument("--pre-stop", type=float, default=0.5,
                        help="s between leaving nginx's upstream and SIGTERM")
    parser.add_argument("--concurrency", type=int, default=6)
    parser.add_argument("--workers", type=int, default=4, help="threads per replica")
    parser.add_argument("--grace", type=float, default=3.0)
    parser.add_argument("--drain-delay", type=float, default=1.0)
    parser.add_argument("--runs", default="nginx,nginx_no_prestop,client",
                        help="comma-separated: nginx, nginx_no_prestop, client")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--workdir", type=Path, help="keep logs and configs here")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    result = {"benchmark": "deploy", "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                               time.gmtime()),
              "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "load_average_at_start": os.getloadavg()},
              "request": "Plan: 3 joints, 4 waypoints, trapezoid + sinusoidal, omit_trajectories",
              "settings": {k: v for k, v in vars(args).items() if k not in ("out", "workdir")},
              "replicas_are": "processes: Docker is not needed; the chart runs the same "
                              "server command in each pod",
              "runs": {}}
    with tempfile.TemporaryDirectory(prefix="isochron-deploy-") as tmp:
        if args.workdir:
            tmp = args.workdir
        runs = (("nginx", run_nginx),
                ("nginx_no_prestop", functools.partial(run_nginx, pre_stop=False)),
                ("client", run_client))
        for name, fn in runs:
            if name not in args.runs.split(","):
                continue
            workdir = Path(tmp) / name
            workdir.mkdir(parents=True)
            run = fn(workdir, args)
            run["goals"] = goals(run)
            run["settings"] = result["settings"]
            result["runs"][name] = run
            print(f"{name}: {json.dumps(_brief(run))}", flush=True)
    result["machine"]["load_average_at_end"] = os.getloadavg()
    result["total_s"] = time.perf_counter() - started
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return result


def _brief(run: dict) -> dict:
    return {"replicas": "processes", "failed": run["failed"],
            "explained_by_kill": run["failed_explained_by_kill"],
            "not_sent_at_reload": run.get("refused_by_the_client_at_the_reload", {}).get("count"),
            "per_replica_before_kill": [p["plans_at_kill_metrics"] for p in run["replicas"]],
            "per_replica_total": [sum(p["plans_answered_log"].values()) for p in run["replicas"]],
            "goals_met": all(run["goals"].values())}


if __name__ == "__main__":
    main()
