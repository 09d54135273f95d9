"""Solver worker processes and admission control: what the front end answers while the
solvers are busy, and what happens to a call whose worker runs too long, grows too large,
crashes, or whose server or parent dies.

Oracles: the operating system (process ids alive or gone, signals the test sends itself:
SIGSEGV stands for a native crash, SIGSTOP for a solver stuck in native code), wall-clock
times compared with the solve time of the same request measured in the same test, the
google.rpc.Status details decoded by the C-core Python client, and the Prometheus registry.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent import futures
from pathlib import Path

import grpc
import pytest
from google.rpc import error_details_pb2
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_status import rpc_status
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

from service import metrics
from service.server import graceful_stop

ROOT = Path(__file__).resolve().parents[2]
def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is dead too
        return f.read().split(") ", 1)[1][0] != "Z"


@pytest.fixture(scope="module")
def slow(isochron_address):
    """A request every method of which together takes >= 1.5 s to plan here, and that time."""
    return slow_plan_request(isochron_address, 1.5)


def rich(err: grpc.RpcError):
    """(code, ErrorInfo, RetryInfo or None) of a failed call."""
    status = rpc_status.from_call(err)
    assert status is not None, (err.code(), err.details())
    info = retry = None
    for detail in status.details:
        if detail.Is(error_details_pb2.ErrorInfo.DESCRIPTOR):
            info = error_details_pb2.ErrorInfo()
            detail.Unpack(info)
        elif detail.Is(error_details_pb2.RetryInfo.DESCRIPTOR):
            retry = error_details_pb2.RetryInfo()
            detail.Unpack(retry)
    return err.code(), info, retry


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


# --------------------------------------------------------------------------- admission
def test_health_listing_and_bad_input_answer_at_once_with_twice_the_cap_in_flight(
        local_server, slow):
    request, full = slow
    server, stub, channel = local_server(workers=1, max_concurrent_rpcs=2)
    health = health_pb2_grpc.HealthStub(channel)
    refused_before = counter("isochron_rpc_total", rpc="Plan", code="RESOURCE_EXHAUSTED")
    in_flight = metrics.IN_FLIGHT.labels("Plan")._value.get()
    admitted = [stub.Plan.future(request, timeout=300) for _ in range(2)]
    assert wait_until(lambda: metrics.IN_FLIGHT.labels("Plan")._value.get() >= in_flight + 2)
    assert wait_until(lambda: counter("isochron_workers_queued") == 1)  # one runs, one waits
    assert counter("isochron_workers_busy") == 1  # the pool's one worker
    # twice the cap: the two over it are refused at once, with a retry hint
    for _ in range(2):
        with pytest.raises(grpc.RpcError) as info:
            stub.Plan(request, timeout=full * 0.5)
        code, error_info, retry = rich(info.value)
        assert code == grpc.StatusCode.RESOURCE_EXHAUSTED and error_info.reason == "OVERLOADED"
        assert retry is not None and retry.retry_delay.ToTimedelta().total_seconds() > 0
        assert int(error_info.metadata["retry_after_ms"]) > 0
    # meanwhile the front end answers everything that needs no solver, each far faster
    # than one solve of the request in flight
    answers = [
        timed(lambda: health.Check(health_pb2.HealthCheckRequest(), timeout=5)),
        timed(lambda: stub.ListMethods(pb.ListMethodsRequest(), timeout=5)),
        timed(lambda: stub.ListRobots(pb.ListRobotsRequest(), timeout=5)),
        timed(lambda: call_error(stub.Plan, pb.PlanRequest(), timeout=5)),
    ]
    assert max(answers) < 0.2 * full, (answers, full)
    assert all(f.exception() is None for f in admitted)  # both admitted calls complete
    assert counter("isochron_rpc_total", rpc="Plan",
                   code="RESOURCE_EXHAUSTED") == refused_before + 2
    # the gauges are read from the pool when scraped: nothing busy, nothing queued now
    assert wait_until(lambda: counter("isochron_workers_busy") == 0)
    assert counter("isochron_workers_queued") == 0


def test_a_held_sample_stream_takes_a_slot_but_no_worker(local_server):
    server, stub, channel = local_server(workers=1, max_concurrent_rpcs=1)
    plan = joint_request([[0.0] * 6, [0.3] * 6], velocity=1 / 1000, acceleration=1.0,
                         methods=["linear"])
    held_req = pb.SampleRequest(plan=plan, method="linear", chunk_size=1000)
    held_req.sample_period.FromNanoseconds(1_000_000)  # 300 001 points: flow control holds it
    held = stub.Sample(held_req, timeout=120)
    first = next(held)
    small = joint_request(random_walk(3, 2), methods=["linear"])
    with pytest.raises(grpc.RpcError) as info:
        stub.Plan(small, timeout=10)
    assert rich(info.value)[1].reason == "OVERLOADED"
    assert stub.ListMethods(pb.ListMethodsRequest(), timeout=10).methods
    assert len(first.points) + sum(len(c.points) for c in held) == 300_001
    assert wait_until(lambda: _plans(stub, small), timeout=10)


def _plans(stub, request) -> bool:
    try:
        return bool(stub.Plan(request, timeout=10).results)
    except grpc.RpcError as err:
        assert err.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        return False


# --------------------------------------------------------------------------- bounds on one call
def test_the_servers_time_cap_stops_a_call_without_deadline(local_server, slow):
    request, full = slow
    server, stub, _ = local_server(workers=1, max_request_s=0.3)
    start = time.perf_counter()
    err = call_error(stub.Plan, request)  # no client deadline at all
    answered = time.perf_counter() - start
    assert (err.code, err.reason) == (grpc.StatusCode.RESOURCE_EXHAUSTED, "TIME_CAP_EXCEEDED")
    assert err.metadata["max_request_s"] == "0.3"
    assert answered < 0.3 + 0.5 * full, (answered, full)
    # a client deadline longer than the cap is capped the same way
    err = call_error(stub.Plan, request, timeout=full * 10)
    assert err.reason == "TIME_CAP_EXCEEDED"
    # the cap counts the wait for a worker too: let a replaced worker start first
    assert wait_until(lambda: len(server.pool.pids) == 1, timeout=120)
    assert stub.Plan(joint_request(random_walk(3, 2), methods=["linear"]), timeout=60).results


def test_a_worker_stuck_past_the_deadline_is_killed_and_replaced(local_server, slow):
    request, full = slow
    server, stub, _ = local_server(workers=1)
    restarts = counter("isochron_worker_restarts_total", reason="deadline")
    future = stub.Plan.future(request, timeout=0.2 * full + 0.5)
    assert wait_until(lambda: server.pool.busy_pids())
    (pid,) = server.pool.busy_pids()
    os.kill(pid, signal.SIGSTOP)  # stuck: it can poll no deadline any more
    with pytest.raises(grpc.RpcError) as info:
        future.result()
    assert info.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert wait_until(lambda: not alive(pid), timeout=10)
    assert wait_until(lambda: counter("isochron_worker_restarts_total",
                                      reason="deadline") == restarts + 1)
    assert stub.Plan(joint_request(random_walk(3, 2), methods=["linear"]), timeout=120).results
    assert pid not in server.pool.pids and len(server.pool.pids) == 1


def test_a_worker_over_the_memory_cap_is_killed_and_the_call_told_why(local_server, slow):
    request, _full = slow
    # 1 MiB: below what any Python process holds, so the first check during a solve trips it
    server, stub, _ = local_server(workers=1, worker_memory_mb=1)
    (pid,) = server.pool.pids
    restarts = counter("isochron_worker_restarts_total", reason="memory")
    err = call_error(stub.Plan, request, timeout=300)
    assert (err.code, err.reason) == (grpc.StatusCode.RESOURCE_EXHAUSTED,
                                      "MEMORY_CAP_EXCEEDED")
    assert err.metadata["worker_memory_mb"] == "1"
    assert wait_until(lambda: not alive(pid), timeout=10)
    assert counter("isochron_worker_restarts_total", reason="memory") == restarts + 1


def test_a_worker_crash_fails_only_its_call_with_a_retryable_code(local_server, slow):
    request, full = slow
    server, stub, _ = local_server(workers=2, plan_workers=1)  # one worker a call
    restarts = counter("isochron_worker_restarts_total", reason="crashed")
    victim = stub.Plan.future(request, timeout=300)
    assert wait_until(lambda: len(server.pool.busy_pids()) == 1)
    (pid,) = server.pool.busy_pids()
    other = stub.Plan.future(request, timeout=300)  # on the second worker
    assert wait_until(lambda: len(server.pool.busy_pids()) == 2)
    os.kill(pid, signal.SIGSEGV)  # what a native crash in a solver does
    with pytest.raises(grpc.RpcError) as info:
        victim.result()
    code, error_info, _ = rich(info.value)
    assert code == grpc.StatusCode.UNAVAILABLE and error_info.reason == "WORKER_CRASHED"
    assert other.result().results  # the call beside it is untouched
    assert counter("isochron_worker_restarts_total", reason="crashed") == restarts + 1
    assert wait_until(lambda: len(server.pool.pids) == 2 and pid not in server.pool.pids,
                      timeout=120)
    assert all(alive(p) for p in server.pool.pids)
    assert stub.Plan(joint_request(random_walk(3, 2), methods=["linear"]), timeout=60).results


# --------------------------------------------------------------------------- lifecycle
def _server_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "service.server", "--host", "127.0.0.1", "--port", "0",
            "--metrics-port", "0", *args]


def _listening(proc: subprocess.Popen, timeout: float = 180) -> dict:
    """The 'listening' log record of a server subprocess (its worker pids)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if record.get("msg") == "listening":
            return record
    raise AssertionError("the server never logged 'listening'")


def test_workers_end_when_their_server_is_killed():
    proc = subprocess.Popen(_server_cmd("--workers", "2"), cwd=ROOT, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        pids = _listening(proc)["worker_pids"]
        assert len(pids) == 2 and all(alive(p) for p in pids)
        proc.kill()  # SIGKILL: the server can clean nothing up
        proc.wait(10)
        assert wait_until(lambda: not any(alive(p) for p in pids), timeout=10)
    finally:
        proc.kill()


def test_a_worker_that_cannot_start_makes_the_server_exit_non_zero():
    script = ("import sys, svc_faults, service.workers as w; "
              "w._worker_main = svc_faults.worker_that_cannot_start; "
              "from service import server; sys.exit(server.main(sys.argv[1:]))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT / "tests" / "service"), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script, *_server_cmd(
        "--workers", "1")[3:]], cwd=ROOT, env=env,
        capture_output=True, text=True, timeout=300)
    assert done.returncode != 0, done.stderr[-2000:]
    assert "failed to start" in done.stderr or "started" in done.stderr


_EMBEDDED = """
import sys
import grpc
from isochron.v1 import isochron_pb2 as pb, isochron_pb2_grpc as pbg
from service.config import ServerConfig
from service.server import create_server

if __name__ == "__main__":  # the workers are spawned and import the main module again
    server, port = create_server("127.0.0.1:0", ServerConfig(workers=2, metrics_port=0))
    stub = pbg.TrajectoryServiceStub(grpc.insecure_channel(f"127.0.0.1:{port}"))
    stub.ListMethods(pb.ListMethodsRequest(), timeout=30)
    print("served", flush=True)
    sys.exit(0)  # never stopped: the interpreter's exit must still end
"""


def test_a_process_that_embeds_a_server_can_exit_without_stopping_it():
    """The workers ignore SIGTERM (the front end drains them), so the exit handler of
    multiprocessing, which terminates and then joins its children, must not be left to
    wait for them."""
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", _EMBEDDED], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and "served" in done.stdout, done.stderr[-2000:]
    assert time.monotonic() - start < 60


def test_health_watch_streams_end_when_the_server_stops(local_server):
    server, _stub, channel = local_server(workers=1)
    watch = health_pb2_grpc.HealthStub(channel).Watch(health_pb2.HealthCheckRequest(),
                                                      timeout=120)
    assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
    seen = []
    ended = threading.Event()

    def read():
        try:
            for response in watch:
                seen.append(response.status)
        except grpc.RpcError as err:
            seen.append(err.code())
        ended.set()

    threading.Thread(target=read, daemon=True).start()
    start = time.perf_counter()
    stopped = graceful_stop(server, grace=60)
    assert ended.wait(10), seen
    assert stopped.wait(30)
    assert time.perf_counter() - start < 30  # far from the 60 s grace
    assert health_pb2.HealthCheckResponse.NOT_SERVING in seen


def test_a_call_whose_replica_is_killed_before_it_answered_is_retried_on_another(slow):
    request, full = slow
    procs = [subprocess.Popen(_server_cmd("--workers", "1"), cwd=ROOT, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    try:
        ports = [int(p.stdout.readline().split("port")[1].split()[0]) for p in procs]
        records = [_listening(p) for p in procs]
        config = json.dumps({"loadBalancingConfig": [{"round_robin": {}}], "methodConfig": [{
            "name": [{"service": "isochron.v1.TrajectoryService"}],
            "retryPolicy": {"maxAttempts": 3, "initialBackoff": "0.1s", "maxBackoff": "1s",
                            "backoffMultiplier": 2,
                            "retryableStatusCodes": ["UNAVAILABLE"]}}]})
        target = "ipv4:" + ",".join(f"127.0.0.1:{p}" for p in ports)
        # a call is retried only while its request fits the client's retry buffer (256 KiB
        # by default): this request is larger, so the buffer is made room for
        channel = grpc.insecure_channel(target, options=[
            *BIG, ("grpc.service_config", config), ("grpc.enable_retries", 1),
            ("grpc.per_rpc_retry_buffer_size", 16 << 20), ("grpc.retry_buffer_size", 64 << 20)])
        grpc.channel_ready_future(channel).result(timeout=30)
        stub = pb_grpc.TrajectoryServiceStub(channel)
        workers = [r["worker_pids"][0] for r in records]
        idle_ticks = [_cpu_ticks(w) for w in workers]
        calls = [stub.Plan.future(request, timeout=full * 20 + 60) for _ in range(4)]
        # round_robin spreads the calls over the replicas it has connected to (both, or the
        # first one ready): kill a replica while its worker is still solving its first call
        # (nothing of it has been answered)
        assert wait_until(lambda: any(_cpu_ticks(w) > t + 10
                                      for w, t in zip(workers, idle_ticks, strict=True)),
                          timeout=30)
        victim = next(i for i in range(2) if _cpu_ticks(workers[i]) > idle_ticks[i] + 10)
        time.sleep(0.2 * full)
        procs[victim].kill()
        results = [c.result() for c in calls]
        assert all(r.results for r in results)
        channel.close()
    finally:
        for p in procs:
            p.kill()


def _cpu_ticks(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().split(") ", 1)[1].split()
        return int(fields[11]) + int(fields[12])
    except OSError:
        return 0


# --------------------------------------------------------------------------- thread pool
def test_many_fast_calls_beside_solves_all_answer(local_server, slow):
    """More listing calls than front-end threads, while every worker solves: all answer."""
    request, full = slow
    server, stub, channel = local_server(workers=1, max_concurrent_rpcs=2)
    solving = [stub.Plan.future(request, timeout=300) for _ in range(2)]
    with futures.ThreadPoolExecutor(32) as pool:
        answers = list(pool.map(lambda _: len(stub.ListMethods(pb.ListMethodsRequest(),
                                                               timeout=30).methods),
                                range(200)))
    assert min(answers) > 0
    assert all(f.result().results for f in solving)


def test_every_deadline_expiry_is_counted_as_deadline_exceeded(local_server, slow):
    """Running or queued, a call whose deadline passes is DEADLINE_EXCEEDED, never CANCELLED."""
    request, full = slow
    server, stub, _ = local_server(workers=1)
    labels = {code: counter("isochron_rpc_total", rpc="Plan", code=code)
              for code in ("DEADLINE_EXCEEDED", "CANCELLED")}
    calls = [stub.Plan.future(request, timeout=0.1 * full + 0.05 * i) for i in range(6)]
    for c in calls:
        with pytest.raises(grpc.RpcError) as info:
            c.result()
        assert info.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="Plan",
                                      code="DEADLINE_EXCEEDED") == labels["DEADLINE_EXCEEDED"] + 6)
    assert counter("isochron_rpc_total", rpc="Plan", code="CANCELLED") == labels["CANCELLED"]


def test_workers_run_numpy_with_one_blas_thread_unless_the_environment_says(local_server,
                                                                             monkeypatch):
    """Each worker's environment (read from /proc) holds one BLAS / OpenMP thread; a count
    the operator set is kept."""
    from service.workers import WORKER_THREADS_ENV

    for name in WORKER_THREADS_ENV:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    server, _, _ = local_server(workers=1)
    (pid,) = server.pool.pids
    with open(f"/proc/{pid}/environ", "rb") as f:
        env = dict(item.split(b"=", 1) for item in f.read().split(b"\0") if b"=" in item)
    assert env[b"OPENBLAS_NUM_THREADS"] == b"1" and env[b"OMP_NUM_THREADS"] == b"1"
    assert env[b"MKL_NUM_THREADS"] == b"3"
