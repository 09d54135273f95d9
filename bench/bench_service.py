"""Service benchmark: the serving layer against a baseline commit and the direct library call.

Run: ``python -m bench.bench_service`` (``--quick`` for a smoke run, ``--baseline COMMIT``,
default e784c2c: the tree before the vectorised checks and the byte-built responses).
Results go to
``bench/results/service.json``. Loopback only; every server runs as a real subprocess
(``python -m service.server``), the baseline from a ``git archive`` of its commit with its
own generated stubs; all runs alternate in one session so they see the same machine load.

1. Plan latency, 6 joints, 8 waypoints, every method, one caller: median and p99 of this
   tree (a Plan's methods spread over the idle workers), of this tree with
   ``--plan-workers 1`` (each Plan in one worker: the serving overhead alone), of the
   baseline, and of :func:`solvers.plan.plan` called in this process; beside
   the wall times, the CPU time of each call (this process's, plus for a served call every
   thread of the server and its workers, from ``/proc/<pid>/task/*/schedstat``), which the
   other load on a shared machine does not inflate (the solver workers run at nice 10).
   Run it with ``OPENBLAS_NUM_THREADS=1``, the servers' workers' setting, so that the
   in-process Plan runs numpy as they do (recorded under ``machine``).
   ``plan_latency_512``: the same with 512 waypoints, 15 calls each.
2. Throughput (Plans/s) with 4 concurrent callers calling back to back for 4 s a run, 5
   rounds (with 3, the ratio of two variants moved by 0.4 between runs here), medians:
   baseline (1 process), this tree with a worker per core, and with one worker (what the
   pool's parallelism earns); with the CPU time per call of the load and of the server.
   The figures of the retired ``--processes`` flag are in the results of commit e61a1fa,
   under ``throughput_with_processes_flag``.
3. Health under load: ``--max-concurrent-rpcs 4`` and twice that (8) slow Plans kept in
   flight; health Check latency (p50, p99, max) and failures; the codes the load got and,
   for this tree, whether the metrics counted every call.
4. RSS over three rounds of 2000 small Plans (front end + workers).
5. SIGTERM with 20 Plans in flight: how many complete OK.
6. Sample stream throughput: 60 s, 6 joints at 500 Hz (30 001 samples).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from concurrent import futures
from pathlib import Path

import grpc
import numpy as np
from grpc_health.v1 import health_pb2, health_pb2_grpc
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc

from service.config import ServerConfig
from service.convert import build_problem, duration
from service.validate import validate_plan
from solvers.plan import plan
from solvers.problem import Deadline

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "service.json"
BASELINE = "e784c2c"


def request_6dof(n: int = 8, seed: int = 0, methods=()) -> pb.PlanRequest:
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.uniform(-0.5, 0.5, (n, 6)), axis=0)
    names = [f"j{i}" for i in range(6)]
    return pb.PlanRequest(
        joint_waypoints=pb.JointWaypoints(
            joint_names=names, points=[pb.JointPoint(positions=row.tolist()) for row in q]),
        limits=[pb.JointLimits(joint_name=n, max_velocity=1.0, max_acceleration=2.0,
                               max_jerk=10.0) for n in names], methods=list(methods))


def baseline_tree(commit: str) -> Path:
    """The baseline commit's files in a temporary directory, with its stubs generated."""
    out = Path(tempfile.mkdtemp(prefix=f"isochron-{commit}-"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    (out / "gen" / "python").mkdir(parents=True)
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", "-I", "proto",
                    "--python_out=gen/python", "--grpc_python_out=gen/python",
                    "proto/isochron/v1/isochron.proto"], cwd=out, check=True)
    return out


class Server:
    """``python -m service.server`` of ``root`` (this tree or the baseline's)."""

    def __init__(self, *args: str, root: Path = ROOT, metrics_port: int = 0) -> None:
        self.log = tempfile.NamedTemporaryFile(
            "w+", prefix="isochron-bench-server-", suffix=".log", delete=False)
        env = dict(os.environ)
        if root != ROOT:  # the baseline's packages first
            env["PYTHONPATH"] = os.pathsep.join([str(root), str(root / "gen" / "python")])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.server", "--host", "127.0.0.1", "--port", "0",
             "--metrics-port", str(metrics_port), "--log-level", "WARNING", *args],
            stdout=subprocess.PIPE, stderr=self.log, text=True, cwd=root, env=env)
        line = self.proc.stdout.readline()
        if "listening on port" not in line:
            raise RuntimeError(f"server did not start: {line!r}, see {self.log.name}")
        self.address = f"127.0.0.1:{int(line.split('port')[1].split()[0])}"

    def channel(self) -> grpc.Channel:
        ch = grpc.insecure_channel(self.address, options=[
            ("grpc.use_local_subchannel_pool", 1),
            ("grpc.max_receive_message_length", 64 * 1024 * 1024)])
        grpc.channel_ready_future(ch).result(timeout=60)
        return ch

    def rss(self) -> int:
        """Resident bytes of the server and every process below it."""
        total, todo = 0, [self.proc.pid]
        while todo:
            pid = todo.pop()
            try:
                with open(f"/proc/{pid}/statm") as f:
                    total += int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
                with open(f"/proc/{pid}/task/{pid}/children") as f:
                    todo += [int(c) for c in f.read().split()]
            except OSError:
                pass
        return total

    def cpu_ns(self) -> int:
        """CPU time (ns) so far of every thread of the server and the processes below it."""
        total, todo = 0, [self.proc.pid]
        while todo:
            pid = todo.pop()
            try:
                for task in os.listdir(f"/proc/{pid}/task"):
                    with open(f"/proc/{pid}/task/{task}/schedstat") as f:
                        total += int(f.read().split()[0])
                with open(f"/proc/{pid}/task/{pid}/children") as f:
                    todo += [int(c) for c in f.read().split()]
            except OSError:
                pass
        return total

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
        os.unlink(self.log.name)


def percentile(values, q):
    return float(np.percentile(np.asarray(values), q)) if values else None


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


# --------------------------------------------------------------------------- 1. latency
def _cpu_call(fn, server: Server | None = None) -> tuple[float, float]:
    """(wall s, CPU s) of one call: this process's CPU time, plus the server's if given.

    The server's CPU time is read (``/proc``, about 0.3 ms a read) before and after the
    timed span, so neither the wall time nor this process's CPU time includes the reads."""
    served = server.cpu_ns() if server else 0
    wall, cpu = time.perf_counter(), time.process_time_ns()
    fn()
    wall, cpu = time.perf_counter() - wall, time.process_time_ns() - cpu
    served = server.cpu_ns() - served if server else 0
    return wall, (cpu + served) * 1e-9


def bench_latency(calls: int, base: Path, waypoints: int = 8) -> dict:
    request = request_6dof(waypoints)
    problem, _ = build_problem(validate_plan(request, ServerConfig()), Deadline.none())
    servers = {"this": Server(), "one_worker_a_plan": Server("--plan-workers", "1"),
               "baseline": Server(root=base)}
    samples: dict[str, list[float]] = {k: [] for k in (*servers, "direct")}
    cpu: dict[str, list[float]] = {k: [] for k in samples}
    try:
        stubs = {k: pb_grpc.TrajectoryServiceStub(s.channel()) for k, s in servers.items()}
        for _ in range(3):  # warm up every path
            plan(problem)
            for stub in stubs.values():
                stub.Plan(request, timeout=120)
        calls_of = {"direct": (lambda: plan(problem), None),
                    **{k: (lambda stub=stub: stub.Plan(request, timeout=120), servers[k])
                       for k, stub in stubs.items()}}
        order = list(calls_of)
        shuffle = random.Random(0).shuffle
        for _ in range(calls):
            # interleaved, so all see the same load, in a fresh order each round: what ran
            # just before a call (a solve in this process, or the other server's) leaves the
            # caches of the two cores in a state that no variant may always inherit
            shuffle(order)
            for k in order:
                wall, used = _cpu_call(*calls_of[k])
                samples[k].append(wall)
                cpu[k].append(used)
    finally:
        for s in servers.values():
            s.close()
    out = {k: {"median_s": statistics.median(v), "p99_s": percentile(v, 99),
               "cpu_median_s": statistics.median(cpu[k])}
           for k, v in samples.items()}
    return {"request": f"6 joints, {waypoints} waypoints, every method (V=1, A=2, J=10)",
            "calls": calls,
            **out,
            "median_ratio_this_over_baseline": out["this"]["median_s"]
            / out["baseline"]["median_s"],
            "median_ratio_this_over_direct": out["this"]["median_s"] / out["direct"]["median_s"],
            "median_ratio_baseline_over_direct": out["baseline"]["median_s"]
            / out["direct"]["median_s"],
            "cpu_ratio_this_over_direct": out["this"]["cpu_median_s"]
            / out["direct"]["cpu_median_s"],
            "cpu_ratio_baseline_over_direct": out["baseline"]["cpu_median_s"]
            / out["direct"]["cpu_median_s"],
            "median_ratio_one_worker_a_plan_over_direct":
                out["one_worker_a_plan"]["median_s"] / out["direct"]["median_s"],
            "cpu_ratio_one_worker_a_plan_over_direct":
                out["one_worker_a_plan"]["cpu_median_s"] / out["direct"]["cpu_median_s"],
            "note": "direct = solvers.plan.plan in this process (its CPU time); this / "
                    "baseline = a Plan through gRPC (client CPU + every server thread's); "
                    "this spreads a Plan's methods over the idle workers, "
                    "one_worker_a_plan is this tree with --plan-workers 1"}


# --------------------------------------------------------------------------- 2. throughput
def _throughput(server: Server, request, duration_s: float, concurrency: int) -> dict:
    """Plans/s with ``concurrency`` callers, each calling Plan back to back for
    ``duration_s`` s (after a warm-up call on every channel), and the CPU time per call of
    this process (the load) and of the server."""
    channels = [server.channel() for _ in range(2 * concurrency)]
    stubs = [pb_grpc.TrajectoryServiceStub(c) for c in channels]
    for s in stubs:
        s.Plan(request, timeout=300)
    codes: dict[str, int] = {}
    latencies: list[float] = []
    lock = threading.Lock()
    stop_at = time.monotonic() + duration_s

    def caller(i: int) -> None:
        stub = stubs[i % len(stubs)]
        while time.monotonic() < stop_at:
            t = time.perf_counter()
            try:
                stub.Plan(request, timeout=300)
                code = "OK"
            except grpc.RpcError as err:
                code = err.code().name
            with lock:
                codes[code] = codes.get(code, 0) + 1
                if code == "OK":
                    latencies.append(time.perf_counter() - t)

    cpu, served = time.process_time(), server.cpu_ns()
    start = time.perf_counter()
    with futures.ThreadPoolExecutor(concurrency) as pool:
        list(pool.map(caller, range(concurrency)))
    wall = time.perf_counter() - start
    cpu, served = time.process_time() - cpu, (server.cpu_ns() - served) * 1e-9
    for c in channels:
        c.close()
    calls = max(sum(codes.values()), 1)
    return {"plans_per_s": len(latencies) / wall, "wall_s": wall, "codes": codes,
            "latency_median_s": statistics.median(latencies) if latencies else None,
            "load_cpu_per_call_s": cpu / calls, "server_cpu_per_call_s": served / calls}


def bench_throughput(base: Path, duration_s: float, concurrency: int, rounds: int) -> dict:
    request = request_6dof(seed=1)
    cores = len(os.sched_getaffinity(0))
    variants = {
        "baseline": ((), base),
        f"this_1_process_{cores}_workers": ((), ROOT),
        "this_1_worker": (("--workers", "1"), ROOT),
    }
    runs: dict[str, list[dict]] = {k: [] for k in variants}
    for _ in range(rounds):
        for name, (args, root) in variants.items():
            server = Server(*args, root=root)
            try:
                runs[name].append(_throughput(server, request, duration_s, concurrency))
            finally:
                server.close()
    best = {k: max(v, key=lambda r: r["plans_per_s"]) for k, v in runs.items()}
    rate = {k: statistics.median(r["plans_per_s"] for r in v) for k, v in runs.items()}
    this1 = rate[f"this_1_process_{cores}_workers"]
    return {"request": "6 joints, 8 waypoints, every method",
            "load": f"{concurrency} Python callers in this process, {duration_s} s a run; the "
                    "variants alternate, each run in a fresh server",
            "duration_s": duration_s, "concurrency": concurrency, "rounds": rounds,
            "best": best,
            "runs_plans_per_s": {k: [r["plans_per_s"] for r in v] for k, v in runs.items()},
            "median_plans_per_s": rate,
            "ratio_this_over_baseline": this1 / rate["baseline"],
            "ratio_workers_per_core_over_1_worker": this1 / rate["this_1_worker"],
            "note": "ratios of the medians over the rounds"}


# --------------------------------------------------------------------------- 3. health
def _scrape_total(port: int, rpc: str) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=10) as r:
        text = r.read().decode()
    total = 0.0
    for line in text.splitlines():
        if line.startswith("isochron_rpc_total{") and f'rpc="{rpc}"' in line:
            total += float(line.rsplit(" ", 1)[1])
    return total


def bench_health_under_load(base: Path, probes: int, cap: int = 4) -> dict:
    slow = request_6dof(n=48, seed=5)
    out = {}
    for name, root in (("this", ROOT), ("baseline", base)):
        mport = _free_port()
        args = ["--max-concurrent-rpcs", str(cap)]
        server = Server(*args, root=root, metrics_port=mport)
        try:
            channel = server.channel()
            stub = pb_grpc.TrajectoryServiceStub(channel)
            t = _timed(lambda stub=stub: stub.Plan(slow, timeout=300))
            health = health_pb2_grpc.HealthStub(server.channel())
            stop = threading.Event()
            codes: dict[str, int] = {}
            lock = threading.Lock()
            sent = [0]

            def load(stub=stub, stop=stop, codes=codes, lock=lock, sent=sent):
                while not stop.is_set():
                    try:
                        stub.Plan(slow, timeout=300)
                        code = "OK"
                    except grpc.RpcError as err:
                        code = err.code().name
                        time.sleep(0.05)  # a refused caller retries after a pause
                    with lock:
                        codes[code] = codes.get(code, 0) + 1
                        sent[0] += 1

            threads = [threading.Thread(target=load, daemon=True) for _ in range(2 * cap)]
            for th in threads:
                th.start()
            time.sleep(max(1.0, 2 * t))
            latencies, failed = [], {}
            for _ in range(probes):
                t0 = time.perf_counter()
                try:
                    health.Check(health_pb2.HealthCheckRequest(), timeout=5)
                    latencies.append(time.perf_counter() - t0)
                except grpc.RpcError as err:
                    failed[err.code().name] = failed.get(err.code().name, 0) + 1
                time.sleep(0.05)
            stop.set()
            for th in threads:
                th.join(600)
            counted = _scrape_total(mport, "Plan") - 1  # minus the timing call
            out[name] = {"solve_s": t, "probes": probes, "health_p50_s": percentile(latencies, 50),
                         "health_p99_s": percentile(latencies, 99),
                         "health_max_s": max(latencies) if latencies else None,
                         "health_failed": failed, "load_codes": codes, "load_calls": sent[0],
                         "load_calls_counted_in_metrics": counted}
            channel.close()
        finally:
            server.close()
    return {"cap": cap, "in_flight": 2 * cap,
            "request": "6 joints, 48 waypoints, every method", **out,
            "goal": "health p99 <= 0.1 s; load gets only OK or RESOURCE_EXHAUSTED, all counted"}


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------- 4. RSS
def bench_rss(rounds: int, calls: int) -> dict:
    request = request_6dof(seed=2, methods=["linear", "cubic_spline", "trapezoid"])
    server = Server()
    try:
        stub = pb_grpc.TrajectoryServiceStub(server.channel())
        stub.Plan(request, timeout=60)
        rss = [server.rss()]
        for _ in range(rounds):
            with futures.ThreadPoolExecutor(4) as pool:
                list(pool.map(lambda _: stub.Plan(request, timeout=60), range(calls)))
            rss.append(server.rss())
    finally:
        server.close()
    return {"request": "6 joints, 8 waypoints, linear + cubic_spline + trapezoid",
            "calls_per_round": calls, "rss_bytes_after_warmup_and_each_round": rss,
            "ratio_last_over_first_round": rss[-1] / rss[1]}


# --------------------------------------------------------------------------- 5. SIGTERM
def bench_sigterm(in_flight: int = 20) -> dict:
    request = request_6dof(n=24, seed=4)
    server = Server("--grace", "300")
    try:
        stub = pb_grpc.TrajectoryServiceStub(server.channel())
        calls = [stub.Plan.future(request, timeout=600) for _ in range(in_flight)]
        time.sleep(0.5)
        server.proc.send_signal(signal.SIGTERM)
        ok = 0
        codes: dict[str, int] = {}
        for c in calls:
            try:
                c.result()
                ok += 1
            except grpc.RpcError as err:
                codes[err.code().name] = codes.get(err.code().name, 0) + 1
        exit_code = server.proc.wait(600)
    finally:
        server.close()
    return {"in_flight": in_flight, "ok": ok, "failed": codes, "exit_code": exit_code}


# --------------------------------------------------------------------------- 6. Sample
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
    rates = []
    try:
        stub = pb_grpc.TrajectoryServiceStub(server.channel())
        for _ in range(repeats + 1):
            t = time.perf_counter()
            n = sum(len(chunk.points) for chunk in stub.Sample(request, timeout=120))
            rates.append(n / (time.perf_counter() - t))
    finally:
        server.close()
    return {"stream": "60 s, 6 joints, 500 Hz, linear, 1000 points per chunk", "samples": n,
            "samples_per_s_median": statistics.median(rates[1:])}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=100, help="sequential Plan calls")
    parser.add_argument("--load-s", type=float, default=4.0, help="s per throughput run")
    parser.add_argument("--concurrency", type=int, default=4)
    parser.add_argument("--baseline", default=BASELINE)
    parser.add_argument("--rounds", type=int, default=5, help="throughput rounds")
    parser.add_argument("--only", nargs="*", help="sections to (re-)run, e.g. health_under_load")
    parser.add_argument("--quick", action="store_true", help="fewer calls, for a smoke run")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    quick = args.quick
    base = baseline_tree(args.baseline)
    started = time.time()
    result = {
        "benchmark": "service", "baseline_commit": args.baseline,
        "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_average_at_start": os.getloadavg(),
                    "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")},
    }
    sections = {
        "plan_latency": lambda: bench_latency(10 if quick else args.calls, base),
        "plan_latency_512": lambda: bench_latency(3 if quick else 15, base, 512),
        "throughput": lambda: bench_throughput(base, 1.0 if quick else args.load_s,
                                               args.concurrency, 1 if quick else args.rounds),
        "health_under_load": lambda: bench_health_under_load(base, 20 if quick else 100),
        "rss": lambda: bench_rss(3, 100 if quick else 2000),
        "sigterm": bench_sigterm,
        "sample_stream": lambda: bench_sample(1 if quick else 3),
    }
    wanted = args.only or list(sections)
    if args.only and args.out.exists():  # re-run some sections, keep the others' figures
        previous = json.loads(args.out.read_text())
        result = {**previous, **{k: v for k, v in result.items() if k != "machine"},
                  "machine": {**previous.get("machine", {}),
                              f"load_average_at_start_of_{'_'.join(wanted)}":
                              result["machine"]["load_average_at_start"]}}
    for name in wanted:
        result[name] = sections[name]()
    suffix = f"_of_{'_'.join(wanted)}" if args.only else ""
    result["machine"][f"load_average_at_end{suffix}"] = os.getloadavg()
    result[f"total_s{suffix}"] = time.time() - started
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in wanted}, indent=1)[:3000])
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
