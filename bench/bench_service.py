"""Service benchmark: what the gRPC layer costs over calling the solvers directly.

Run: ``python -m bench.bench_service`` (``--calls N``, ``--quick``). Results go to
``bench/results/service.json``. Loopback only; the server runs as a real subprocess
(``python -m service.server``), the client here.

1. Plan latency, 6 joints, 8 waypoints, every method: median and p99 over ``--calls`` calls
   (default 200), and the ratio to :func:`solvers.plan.plan` called in this process on the
   same Problem (target: median ratio <= 1.25). Direct and gRPC calls alternate, so both see
   the same machine load.
2. Sample stream throughput: a 60 s, 6-joint trajectory at 500 Hz (30 001 samples), in
   samples per second received (and, separately, also decoded into numpy by the client).
3. Throughput (Plans per second) with 1 and 2 server processes under concurrent load: a
   bounded number of requests from several client connections at once (runs alternate
   between 1 and 2 processes; the best of each is reported).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent import futures
from pathlib import Path

import grpc
import numpy as np
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc

from service.config import ServerConfig
from service.convert import build_problem, duration
from service.validate import validate_plan
from solvers.plan import plan
from solvers.problem import Deadline

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "service.json"


def request_6dof(n: int = 8, seed: int = 0) -> pb.PlanRequest:
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.uniform(-0.5, 0.5, (n, 6)), axis=0)
    names = [f"j{i}" for i in range(6)]
    return pb.PlanRequest(
        joint_waypoints=pb.JointWaypoints(
            joint_names=names, points=[pb.JointPoint(positions=row.tolist()) for row in q]),
        limits=[pb.JointLimits(joint_name=n, max_velocity=1.0, max_acceleration=2.0,
                               max_jerk=10.0) for n in names])


class Server:
    def __init__(self, processes: int = 1, workers: int = 4) -> None:
        self.keep_log = False  # set when a call failed: the log is reported, not deleted
        self.log = tempfile.NamedTemporaryFile(
            "w+", prefix="isochron-bench-server-", suffix=".log", delete=False)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.server", "--host", "127.0.0.1", "--port", "0",
             "--metrics-port", "0", "--processes", str(processes), "--workers", str(workers),
             "--log-level", "WARNING"],
            stdout=subprocess.PIPE, stderr=self.log, text=True, cwd=ROOT)
        line = self.proc.stdout.readline()
        if "listening on port" not in line:
            raise RuntimeError(f"server did not start: {line!r}")
        self.address = f"127.0.0.1:{int(line.split('port')[1].split()[0])}"

    def channel(self) -> grpc.Channel:
        ch = grpc.insecure_channel(self.address, options=[("grpc.use_local_subchannel_pool", 1)])
        grpc.channel_ready_future(ch).result(timeout=30)
        return ch

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
        if not self.keep_log:
            os.unlink(self.log.name)


def percentile(values, q):
    return float(np.percentile(np.asarray(values), q))


def bench_latency(calls: int) -> dict:
    request = request_6dof()
    inp = validate_plan(request, ServerConfig())
    problem, _ = build_problem(inp, Deadline.none())
    server = Server()
    try:
        channel = server.channel()
        stub = pb_grpc.TrajectoryServiceStub(channel)
        for _ in range(3):  # warm up both paths
            stub.Plan(request, timeout=60)
            plan(problem)
        direct, remote = [], []
        for _ in range(calls):
            t = time.perf_counter()
            plan(problem)
            direct.append(time.perf_counter() - t)
            t = time.perf_counter()
            response = stub.Plan(request, timeout=60)
            remote.append(time.perf_counter() - t)
        channel.close()
    finally:
        server.close()
    methods = [(r.method, pb.MethodStatus.Name(r.status)) for r in response.results]
    return {
        "request": "6 joints, 8 waypoints, every method (limits V=1, A=2, J=10)",
        "methods": methods,
        "calls": calls,
        "grpc_median_s": statistics.median(remote),
        "grpc_p99_s": percentile(remote, 99),
        "direct_median_s": statistics.median(direct),
        "direct_p99_s": percentile(direct, 99),
        "median_ratio": statistics.median(remote) / statistics.median(direct),
        "p99_ratio": percentile(remote, 99) / percentile(direct, 99),
        "median_overhead_s": statistics.median(remote) - statistics.median(direct),
        "median_paired_overhead_s": statistics.median(
            [r - d for r, d in zip(remote, direct, strict=True)]),
        "target_median_ratio": 1.25,
    }


def bench_sample(repeats: int) -> dict:
    times = np.linspace(0.0, 60.0, 13)
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.uniform(-0.5, 0.5, (13, 6)), axis=0)
    names = [f"j{i}" for i in range(6)]
    plan_request = pb.PlanRequest(
        joint_waypoints=pb.JointWaypoints(joint_names=names, points=[
            pb.JointPoint(positions=row.tolist(), time_from_start=duration(t))
            for row, t in zip(q, times, strict=True)]),
        limits=[pb.JointLimits(joint_name=n, max_velocity=10.0, max_acceleration=100.0)
                for n in names],
        methods=["linear"])
    request = pb.SampleRequest(plan=plan_request, method="linear", sample_period=duration(0.002))
    server = Server()
    rates = {"received": [], "decoded": []}
    counts = []
    try:
        channel = server.channel()
        stub = pb_grpc.TrajectoryServiceStub(channel)
        for _ in range(repeats + 1):
            for kind, rate in rates.items():
                t = time.perf_counter()
                n = 0
                for chunk in stub.Sample(request, timeout=120):
                    n += len(chunk.points)
                    if kind == "decoded":  # the client turns them into numpy arrays
                        for attr in ("positions", "velocities", "accelerations"):
                            np.array([getattr(p, attr) for p in chunk.points])
                rate.append(n / (time.perf_counter() - t))
                counts.append(n)
        channel.close()
    finally:
        server.close()
    return {"stream": "60 s, 6 joints, 500 Hz, linear, 1000 points per chunk",
            "samples": counts[-1], "repeats": repeats,
            # the first run of each is warm-up
            "samples_per_s_median": statistics.median(rates["received"][1:]),
            "samples_per_s_best": max(rates["received"][1:]),
            "decoded_samples_per_s_median": statistics.median(rates["decoded"][1:]),
            "note": "received: chunks arrive and are parsed; decoded: the client also "
                    "builds numpy arrays of positions, velocities, accelerations"}


def bench_throughput(processes: int, requests: int, concurrency: int) -> dict:
    request = request_6dof(seed=1)
    server = Server(processes=processes, workers=2)
    errors: list[str] = []
    try:
        # 4 connections per concurrent caller, so SO_REUSEPORT's per-connection hashing
        # spreads them evenly over the processes
        channels = [server.channel() for _ in range(4 * concurrency)]
        stubs = [pb_grpc.TrajectoryServiceStub(c) for c in channels]
        for s in stubs:
            s.Plan(request, timeout=120)  # warm up every connection / process

        def one(i: int) -> float | None:
            t = time.perf_counter()
            try:
                stubs[i % len(stubs)].Plan(request, timeout=300)
            except grpc.RpcError as err:  # counted and reported, never hidden
                errors.append(f"{err.code().name}: {err.details()}")
                return None
            return time.perf_counter() - t

        start = time.perf_counter()
        with futures.ThreadPoolExecutor(concurrency) as pool:
            latencies = [x for x in pool.map(one, range(requests)) if x is not None]
        wall = time.perf_counter() - start
        for c in channels:
            c.close()
    finally:
        server.keep_log = bool(errors)
        server.close()
    return {"processes": processes, "requests": requests, "concurrency": concurrency,
            "connections": 4 * concurrency, "wall_s": wall,
            "plans_per_s": len(latencies) / wall,
            "latency_median_s": statistics.median(latencies) if latencies else None,
            "errors": errors, **({"server_log": server.log.name} if errors else {})}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=200, help="Plan calls (>= 200 for p99)")
    parser.add_argument("--requests", type=int, default=32, help="requests per throughput run")
    parser.add_argument("--concurrency", type=int, default=4)
    parser.add_argument("--quick", action="store_true", help="fewer calls, for a smoke run")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    calls = 20 if args.quick else args.calls
    requests = 8 if args.quick else args.requests
    started = time.time()
    result = {
        "benchmark": "service",
        "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_average_at_start": os.getloadavg()},
        "plan_latency": bench_latency(calls),
        "sample_stream": bench_sample(3 if not args.quick else 1),
    }
    # alternate 1 and 2 processes so both see the same (shared-machine) load
    runs = {1: [], 2: []}
    for _ in range(1 if args.quick else 2):
        for p in (1, 2):
            runs[p].append(bench_throughput(p, requests, args.concurrency))
    one = max(runs[1], key=lambda r: r["plans_per_s"])
    two = max(runs[2], key=lambda r: r["plans_per_s"])
    result["throughput"] = {
        "one_process": one, "two_processes": two,
        "runs_plans_per_s": {str(p): [r["plans_per_s"] for r in rs] for p, rs in runs.items()},
        "speedup_2_over_1": two["plans_per_s"] / one["plans_per_s"],
        "note": "best of the alternating runs; the machine's cores are shared with other work "
                "(see load_average), so the speedup is a lower bound of what 2 free cores give"}
    result["machine"]["load_average_at_end"] = os.getloadavg()
    result["total_s"] = time.time() - started
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    lat = result["plan_latency"]
    print(f"Plan 6x8 all methods: gRPC median {lat['grpc_median_s'] * 1e3:.1f} ms, "
          f"p99 {lat['grpc_p99_s'] * 1e3:.1f} ms; direct median "
          f"{lat['direct_median_s'] * 1e3:.1f} ms; median ratio {lat['median_ratio']:.3f} "
          f"(target <= 1.25)")
    sample = result["sample_stream"]
    print(f"Sample stream: {sample['samples_per_s_median']:.0f} samples/s received, "
          f"{sample['decoded_samples_per_s_median']:.0f} samples/s decoded to numpy")
    print(f"Throughput: 1 process {one['plans_per_s']:.2f} Plans/s, 2 processes "
          f"{two['plans_per_s']:.2f} Plans/s (x{result['throughput']['speedup_2_over_1']:.2f})")
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
