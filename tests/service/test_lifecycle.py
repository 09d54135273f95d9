"""Operational behaviour: health, reflection (also through grpcurl and grpc-health-probe),
deadlines, cancellation, the concurrency bound, metrics, JSON logs, SIGTERM draining and
solver worker processes (see test_workers.py).

Oracles: the gRPC standard services' own clients, wall-clock times measured against the
solve time of the same request on the same machine, the Prometheus exposition, the server's
own log order, and the operating system (process liveness, exit codes, signals).

Timing is robust by construction: a call that must still be in flight while something else
is checked is a Sample stream the test itself holds open (HTTP/2 flow control blocks the
server until the test reads it), not a solve that merely tends to last long enough; wall-clock
bounds are fractions of a solve time measured in the same test.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent import futures
from pathlib import Path

import grpc
import numpy as np
import pytest
from google.protobuf import descriptor_pool, message_factory
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import (
    ProtoReflectionDescriptorDatabase,
)
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc
from svc_helpers import (
    BIG,
    call_error,
    counter,
    joint_request,
    random_walk,
    slow_plan_request,
    wait_until,
)

from bench.bench_deploy import PortTaken, port_taken
from service import metrics

ROOT = Path(__file__).resolve().parents[2]
SERVICE = "isochron.v1.TrajectoryService"


def tool(name: str) -> str | None:
    local = ROOT / ".tools" / "bin" / name
    return str(local) if local.exists() else shutil.which(name)


def stub_for(address: str):
    channel = grpc.insecure_channel(address, options=BIG)
    return channel, pb_grpc.TrajectoryServiceStub(channel)


# --------------------------------------------------------------------------- slow request
@pytest.fixture(scope="session")
def slow_request(isochron_address):
    """A real all-methods 6-joint request whose plan takes >= 2 s here, and that time."""
    return slow_plan_request(isochron_address, 2.0)


def solve_time(stub, request) -> float:
    """Wall-clock time of one complete Plan of ``request`` now (s)."""
    start = time.perf_counter()
    assert stub.Plan(request, timeout=300).results
    return time.perf_counter() - start


def held_sample_request() -> pb.SampleRequest:
    """A Sample of 300 001 points (300 s at 1 ms, 6 joints, ~50 MB): far more than HTTP/2
    flow control lets the server send before the client reads, so the call stays in flight
    (server handler blocked on its write) for as long as the test holds the stream."""
    plan = joint_request([[0.0] * 6, [0.3] * 6], velocity=1 / 1000, acceleration=1.0,
                         methods=["linear"])
    req = pb.SampleRequest(plan=plan, method="linear", chunk_size=1000)
    req.sample_period.FromNanoseconds(1_000_000)
    return req


def read_rest(first: pb.SampleResponse, stream) -> int:
    """Points received on a Sample stream whose first chunk was already read."""
    return len(first.points) + sum(len(chunk.points) for chunk in stream)


# --------------------------------------------------------------------------- health
def test_health_service_reports_serving_for_server_and_service(isochron_channel):
    health = health_pb2_grpc.HealthStub(isochron_channel)
    for name in ("", SERVICE):
        response = health.Check(health_pb2.HealthCheckRequest(service=name), timeout=5)
        assert response.status == health_pb2.HealthCheckResponse.SERVING
    with pytest.raises(grpc.RpcError) as info:
        health.Check(health_pb2.HealthCheckRequest(service="no.such.Service"), timeout=5)
    assert info.value.code() == grpc.StatusCode.NOT_FOUND


def test_reflection_describes_the_service_well_enough_to_call_it(isochron_channel):
    db = ProtoReflectionDescriptorDatabase(isochron_channel)
    services = db.get_services()
    assert SERVICE in services and "grpc.health.v1.Health" in services
    pool = descriptor_pool.DescriptorPool(db)
    service = pool.FindServiceByName(SERVICE)
    assert {m.name for m in service.methods} == {"Plan", "Sample", "ListRobots",
                                                  "ListMethods", "DescribeRobot"}
    # call ListMethods with message classes built only from the reflected descriptors
    method = service.FindMethodByName("ListMethods")
    request_cls = message_factory.GetMessageClass(method.input_type)
    response_cls = message_factory.GetMessageClass(method.output_type)
    call = isochron_channel.unary_unary(f"/{SERVICE}/ListMethods",
                                        request_serializer=request_cls.SerializeToString,
                                        response_deserializer=response_cls.FromString)
    response = call(request_cls(), timeout=5)
    assert "linear" in [m.name for m in response.methods]


@pytest.mark.skipif(tool("grpcurl") is None, reason="grpcurl not installed")
def test_grpcurl_lists_describes_and_calls_through_reflection(isochron_address):
    grpcurl = tool("grpcurl")
    listed = subprocess.run([grpcurl, "-plaintext", isochron_address, "list"],
                            capture_output=True, text=True, timeout=30, check=True).stdout
    assert SERVICE in listed.split()
    body = json.dumps({
        "jointWaypoints": {"jointNames": ["a"], "points": [{"positions": [0]},
                                                           {"positions": [2]}]},
        "limits": [{"jointName": "a", "maxVelocity": 0.5, "maxAcceleration": 1}],
        "methods": ["linear"]})
    out = subprocess.run([grpcurl, "-plaintext", "-d", body, isochron_address,
                          f"{SERVICE}/Plan"], capture_output=True, text=True, timeout=30,
                         check=True).stdout
    result = json.loads(out)["results"][0]
    assert result["status"] == "METHOD_STATUS_OK" and result["duration"] == "4s"
    bad = subprocess.run([grpcurl, "-plaintext", "-d", '{"methods": ["x"]}', isochron_address,
                          f"{SERVICE}/Plan"], capture_output=True, text=True, timeout=30)
    assert bad.returncode != 0 and "InvalidArgument" in bad.stderr + bad.stdout


@pytest.mark.skipif(tool("grpc-health-probe") is None, reason="grpc-health-probe not installed")
def test_grpc_health_probe_passes_for_server_and_service(isochron_address):
    probe = tool("grpc-health-probe")
    for args in ([], [f"-service={SERVICE}"]):
        done = subprocess.run([probe, f"-addr={isochron_address}", *args],
                              capture_output=True, text=True, timeout=30)
        assert done.returncode == 0, done.stderr
    unknown = subprocess.run([probe, f"-addr={isochron_address}", "-service=no.such"],
                             capture_output=True, text=True, timeout=30)
    assert unknown.returncode != 0


# --------------------------------------------------------------------------- deadlines
def test_deadline_shorter_than_the_solve_is_exceeded_promptly_and_frees_the_worker(
        server_factory, slow_request):
    request, full = slow_request
    address = server_factory(workers=1)
    channel, stub = stub_for(address)
    before = counter("isochron_rpc_total", rpc="Plan", code="DEADLINE_EXCEEDED")
    deadline = 0.3
    start = time.perf_counter()
    with pytest.raises(grpc.RpcError) as info:
        stub.Plan(request, timeout=deadline)
    answered = time.perf_counter() - start
    assert info.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert answered < deadline + 0.25 * full, (answered, full)
    # the one worker is free again well before the solve would have ended
    stub.ListMethods(pb.ListMethodsRequest(), timeout=full * 10 + 10)
    freed = time.perf_counter() - start
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="Plan",
                                      code="DEADLINE_EXCEEDED") == before + 1)
    # and it plans again; that complete solve, timed now on this server, is the reference
    # (with the fixture's earlier one: the slower of two real solve times of this request)
    now = solve_time(stub, request)
    assert freed < 0.75 * max(full, now), (freed, full, now)
    channel.close()


def test_cancel_after_begin_frees_the_worker(server_factory, slow_request):
    request, full = slow_request
    address = server_factory(workers=1)
    channel, stub = stub_for(address)
    before = counter("isochron_rpc_total", rpc="Plan", code="CANCELLED")
    in_flight = metrics.IN_FLIGHT.labels("Plan")._value.get()
    start = time.perf_counter()
    future = stub.Plan.future(request, timeout=full * 10)
    assert wait_until(lambda: metrics.IN_FLIGHT.labels("Plan")._value.get() > in_flight)
    time.sleep(0.1)
    assert future.cancel()
    stub.ListMethods(pb.ListMethodsRequest(), timeout=full * 10 + 10)
    freed = time.perf_counter() - start
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="Plan",
                                      code="CANCELLED") == before + 1)
    now = solve_time(stub, request)  # the reference, as in the deadline test
    assert freed < 0.75 * max(full, now), (freed, full, now)
    channel.close()


def test_sample_stream_stops_at_the_deadline(server_factory):
    address = server_factory(workers=1)
    channel, stub = stub_for(address)
    # 1000 s at 1 ms: 1e6 samples in 1001 chunks; far more than 0.5 s of streaming
    plan = joint_request([[0.0] * 6, [1.0] * 6], velocity=1 / 1000, acceleration=1.0,
                         methods=["linear"])
    req = pb.SampleRequest(plan=plan, method="linear", chunk_size=1000)
    req.sample_period.FromNanoseconds(1_000_000)
    received = 0
    start = time.perf_counter()
    with pytest.raises(grpc.RpcError) as info:
        for chunk in stub.Sample(req, timeout=0.5):
            received += len(chunk.points)
    assert info.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert 0 < received < 1_000_001
    stub.ListMethods(pb.ListMethodsRequest(), timeout=5)
    assert time.perf_counter() - start < 3.0
    channel.close()


# --------------------------------------------------------------------------- metrics
def test_a_response_over_the_size_cap_is_resource_exhausted_with_its_size(server_factory):
    address = server_factory(max_response_bytes=10_000)
    channel, stub = stub_for(address)
    request = joint_request(random_walk(200, 6), methods=["linear"])  # ~60 kB of pieces
    err = call_error(stub.Plan, request, timeout=30)
    assert (err.code, err.reason) == (grpc.StatusCode.RESOURCE_EXHAUSTED, "RESPONSE_TOO_LARGE")
    assert int(err.metadata["response_bytes"]) > 10_000
    small = joint_request(random_walk(3, 2), methods=["linear"])
    assert stub.Plan(small, timeout=10).results  # small answers still fit
    channel.close()


def test_metrics_count_rpcs_by_code_and_solver_methods_by_outcome(isochron_stub):
    ok = counter("isochron_rpc_total", rpc="Plan", code="OK")
    bad = counter("isochron_rpc_total", rpc="Plan", code="INVALID_ARGUMENT")
    linear = counter("isochron_method_results_total", method="linear", status="OK", reason="")
    latency = {code: counter("isochron_rpc_latency_seconds_count", rpc="Plan", code=code)
               for code in ("OK", "INVALID_ARGUMENT")}
    isochron_stub.Plan(joint_request(random_walk(3, 2), methods=["linear"]), timeout=10)
    with pytest.raises(grpc.RpcError):
        isochron_stub.Plan(pb.PlanRequest(), timeout=10)
    assert counter("isochron_rpc_total", rpc="Plan", code="OK") == ok + 1
    assert counter("isochron_rpc_total", rpc="Plan", code="INVALID_ARGUMENT") == bad + 1
    assert counter("isochron_method_results_total", method="linear", status="OK",
                   reason="") == linear + 1
    for code, before in latency.items():  # the latency histogram is by RPC and code
        assert counter("isochron_rpc_latency_seconds_count", rpc="Plan", code=code) == before + 1


# --------------------------------------------------------------------------- processes
def free_port(count: int = 1) -> int:
    """A port p with p .. p + count - 1 all free now (checked by binding)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + count > 65535:
            continue
        ok = True
        for p in range(base, base + count):
            with socket.socket() as s, contextlib.suppress(OSError):
                s.bind(("127.0.0.1", p))
                continue
            ok = False
        if ok:
            return base
    raise RuntimeError("no free ports")


class ServerProcess:
    """``python -m service.server`` as a real subprocess; reads the port it prints."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.server", "--host", "127.0.0.1", "--port", "0",
             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env=env)
        self.stderr_lines: list[str] = []
        self._err = threading.Thread(target=self._drain, daemon=True)
        self._err.start()
        line = self.proc.stdout.readline()
        if "listening on port" not in line and self.proc.wait(30) is not None:
            self._err.join(10)
            if port_taken(self.stderr()):
                raise PortTaken(self.stderr())
        assert "listening on port" in line, (line, self.stderr())
        self.port = int(line.split("port")[1].split()[0])
        self.address = f"127.0.0.1:{self.port}"

    def _drain(self) -> None:
        for line in self.proc.stderr:
            self.stderr_lines.append(line)

    def stderr(self) -> str:
        return "".join(self.stderr_lines)

    def logs(self) -> list[dict]:
        out = []
        for line in self.stderr_lines:
            with contextlib.suppress(json.JSONDecodeError):
                out.append(json.loads(line))
        return out

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


def with_metrics_port(*args: str) -> tuple[ServerProcess, int]:
    """A ServerProcess with its metrics on a free port, and that port. A port is only known
    free when it is chosen: if another process takes it first, a new one is chosen."""
    for attempt in range(5):
        mport = free_port()
        try:
            return ServerProcess("--metrics-port", str(mport), *args), mport
        except PortTaken:
            if attempt == 4:
                raise
    raise AssertionError("unreachable")


def scrape(port: int) -> str:
    import urllib.request

    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as r:
        return r.read().decode()


def metric_value(text: str, name: str, **labels) -> float:
    want = ",".join(f'{k}="{v}"' for k, v in sorted(labels.items()))
    for line in text.splitlines():
        if line.startswith(name + "{"):
            got = line[len(name) + 1:line.index("}")]
            if ",".join(sorted(got.split(","))) == want:
                return float(line.rsplit(" ", 1)[1])
    return 0.0


def test_sigterm_drains_an_in_flight_plan_and_refuses_new_calls(slow_request):
    request, full = slow_request
    server, mport = with_metrics_port("--workers", "4", "--grace", "60", "--drain-delay", "0.5")
    try:
        channel, stub = stub_for(server.address)
        # a stream the test holds open keeps the server draining (not exited) for as long as
        # the checks below take, however fast or slow the machine is
        held = stub.Sample(held_sample_request(), timeout=300)
        first = next(held)
        future = stub.Plan.future(request, timeout=full * 20 + 30)
        assert wait_until(lambda: metric_value(scrape(mport), "isochron_rpc_in_flight",
                                               rpc="Plan") >= 1, timeout=30)
        server.proc.send_signal(signal.SIGTERM)
        health_channel = grpc.insecure_channel(server.address)
        health = health_pb2_grpc.HealthStub(health_channel)
        # during the drain delay health says NOT_SERVING
        assert wait_until(lambda: _health(health) == health_pb2.HealthCheckResponse.NOT_SERVING,
                          timeout=10)
        # then new calls are refused -- by a live, draining process, not an exited one
        assert wait_until(lambda: _refused(server.address), timeout=20)
        assert server.proc.poll() is None
        # the in-flight calls still finish completely
        assert read_rest(first, held) == first.total_points
        response = future.result()
        assert len(response.results) > 0 and response.request_id
        assert server.proc.wait(30) == 0
        logs = server.logs()
        drained = [i for i, r in enumerate(logs) if "draining" in r.get("msg", "")]
        mine = [i for i, r in enumerate(logs) if r.get("request_id") == response.request_id]
        assert drained and mine
        assert logs[mine[-1]]["rpc"] == "Plan" and logs[mine[-1]]["code"] == "OK"
        # the Plan was in flight when SIGTERM was handled: its log line comes after
        assert mine[-1] > drained[0], (mine, drained)
        sampled = [i for i, r in enumerate(logs) if r.get("rpc") == "Sample"]
        assert sampled and logs[sampled[-1]]["code"] == "OK" and sampled[-1] > drained[0]
        channel.close()
        health_channel.close()
    finally:
        server.stop()


def _health(health) -> int | None:
    try:
        return health.Check(health_pb2.HealthCheckRequest(service=SERVICE), timeout=1).status
    except grpc.RpcError:
        return None


def _refused(address: str) -> bool:
    channel = grpc.insecure_channel(address)
    try:
        pb_grpc.TrajectoryServiceStub(channel).ListMethods(pb.ListMethodsRequest(), timeout=1)
        return False
    except grpc.RpcError as err:
        return err.code() == grpc.StatusCode.UNAVAILABLE
    finally:
        channel.close()


def test_configuration_comes_from_flags_over_environment():
    from service.config import from_args

    config = from_args(["--workers", "3"], {"ISOCHRON_WORKERS": "5", "ISOCHRON_PORT": "6000",
                                            "ISOCHRON_MAX_SAMPLES": "77"})
    assert (config.workers, config.port, config.max_samples) == (3, 6000, 77)
    assert from_args([], {}).port == 50051 and from_args([], {}).metrics_port == 9090
    assert np.isclose(from_args(["--grace", "2.5"], {}).grace_s, 2.5)


# --------------------------------------------------------------------------- internal errors
def test_an_uncaught_exception_is_internal_with_the_request_id_never_unknown():
    """A handler bug (here a servicer whose ListRobots raises) answers INTERNAL, not UNKNOWN."""
    from service.config import ServerConfig
    from service.server import TrajectoryService, _unary

    class Broken(TrajectoryService):
        @_unary("ListRobots")
        def ListRobots(self, request, context, call):  # noqa: N802
            raise ZeroDivisionError("a bug")

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    pb_grpc.add_TrajectoryServiceServicer_to_server(Broken(ServerConfig()), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        channel, stub = stub_for(f"127.0.0.1:{port}")
        err = call_error(stub.ListRobots, pb.ListRobotsRequest(), timeout=5)
        assert err.code == grpc.StatusCode.INTERNAL and err.reason == "INTERNAL"
        assert err.metadata["request_id"] in err.message
        assert "ZeroDivisionError" not in err.message  # details stay in the server log
        assert stub.ListMethods(pb.ListMethodsRequest(), timeout=5).methods  # still serving
        channel.close()
    finally:
        server.stop(0)


def test_a_second_server_on_a_port_in_use_fails_instead_of_sharing_it(isochron_address):
    from service.server import create_server

    port = int(isochron_address.rsplit(":", 1)[1])
    with pytest.raises(RuntimeError):
        create_server(f"127.0.0.1:{port}")


def test_one_worker_per_core_follows_affinity_and_a_cgroup_quota(tmp_path):
    from service.config import ServerConfig, cgroup_cpu_quota

    cores = len(os.sched_getaffinity(0))
    quota = cgroup_cpu_quota()
    expected = cores if quota is None else min(cores, max(1, int(np.ceil(quota))))
    assert ServerConfig(workers=0).solver_workers == max(1, expected)
    assert ServerConfig(workers=3).solver_workers == 3
    cpu_max = tmp_path / "cpu.max"
    cpu_max.write_text("150000 100000\n")
    assert cgroup_cpu_quota(str(cpu_max)) == 1.5
    cpu_max.write_text("max 100000\n")
    assert cgroup_cpu_quota(str(cpu_max)) is None
    assert cgroup_cpu_quota(str(tmp_path / "absent")) is None
