"""A Plan's methods spread over idle solver workers (``--plan-workers``).

Oracles: the same request answered by a server that keeps each Plan in one worker
(``plan_workers=1``, whose bytes are tested against the protobuf library elsewhere), the
operating system (each worker process's CPU time, a worker killed with a signal), and
wall-clock times compared with the time of the same Plan measured in the same test.
"""

from __future__ import annotations

import os
import re
import signal
import time

import grpc
import pytest
from svc_helpers import joint_request, random_walk, wait_until

from service.config import from_args
from service.plans import MethodCosts, groups
from service.workers import KILL_GRACE_S
from solvers.methods import METHODS

#: diagnostics that time the computation itself (they differ from run to run)
_TIMINGS = re.compile(r"(solve|chain)_time")


def _cpu_s(pid: int) -> float:
    """CPU time of a process's main thread (where a worker solves), from /proc, in s."""
    with open(f"/proc/{pid}/schedstat") as f:
        return int(f.read().split()[0]) * 1e-9


def _comparable(response):
    """The response without what times the computation: request id, solve times, the
    methods' timing diagnostics."""
    out = type(response)()
    out.CopyFrom(response)
    out.ClearField("request_id")
    for result in out.results:
        result.ClearField("solve_time")
        keep = [d for d in result.diagnostics if not _TIMINGS.search(d.name)]
        del result.diagnostics[:]
        result.diagnostics.extend(keep)
    return out


# --------------------------------------------------------------------------- the order
def test_the_costliest_group_comes_first_and_unseen_methods_weigh_the_mean():
    costs = MethodCosts()
    assert costs.order([["a"], ["b"], ["c"]]) == [0, 1, 2]  # nothing seen: equal, in order
    costs.observe([("a", "OK", "", 1.0), ("b", "OK", "", 3.0), ("c", "OK", "", 0.5)])
    assert costs.order([["a"], ["b"], ["c"]]) == [1, 0, 2]
    assert costs.order([["a", "c"], ["b"]]) == [1, 0]  # a group weighs the sum
    # d weighs the mean of a, b, c (1.5): between b and a
    assert costs.order([["a"], ["b"], ["c"], ["d"]]) == [1, 3, 0, 2]
    costs.observe([("b", "OK", "", 0.0)] * 10)  # b's recent solves were fast
    assert costs.order([["a"], ["b"], ["c"]])[-1] == 1


def test_ruckig_is_claimed_with_toppra_which_runs_first():
    names = ["linear", "ruckig", "cubic_spline", "toppra"]
    assert groups(names) == [[0], [3, 1], [2]]
    assert groups(["ruckig", "linear"]) == [[0], [1]]  # nothing to build on: alone
    every = list(METHODS)
    together = [g for g in groups(every) if len(g) > 1]
    assert together == [[every.index("toppra"), every.index("ruckig")]]


def test_plan_workers_flag():
    assert from_args(["--plan-workers", "1"], environ={}).plan_workers == 1
    assert from_args([], environ={"ISOCHRON_PLAN_WORKERS": "3"}).plan_workers == 3
    with pytest.raises(SystemExit):
        from_args(["--plan-workers", "-1"], environ={})


# --------------------------------------------------------------------------- through gRPC
def test_a_spread_plan_answers_what_one_worker_answers_and_uses_both(local_server):
    request = joint_request(random_walk(48, 6, seed=5))
    spread, spread_stub, _ = local_server(workers=2)
    _one, one_stub, _ = local_server(workers=2, plan_workers=1)
    expected = _comparable(one_stub.Plan(request, timeout=120))
    assert len(expected.results) >= 8
    spread_stub.Plan(request, timeout=120)  # the method costs are known from here on
    pids = spread.pool.pids
    before = [_cpu_s(p) for p in pids]
    got = spread_stub.Plan(request, timeout=120)
    used = [_cpu_s(p) - b for p, b in zip(pids, before, strict=True)]
    assert _comparable(got) == expected
    assert [r.method for r in got.results] == [r.method for r in expected.results]
    # both workers solved a fair share
    assert min(used) >= 0.2 * sum(used) > 0, used


def test_a_crash_in_one_share_fails_the_call_and_frees_the_other_worker(local_server):
    request = joint_request(random_walk(1024, 6, seed=7))
    small = joint_request(random_walk(8, 6))
    server, stub, _ = local_server(workers=2)
    expected = _comparable(stub.Plan(small, timeout=120))
    future = stub.Plan.future(request, timeout=300)
    assert wait_until(lambda: len(server.pool.busy_pids()) == 2, timeout=60)
    victim, _other = server.pool.busy_pids()
    os.kill(victim, signal.SIGSEGV)
    with pytest.raises(grpc.RpcError) as info:
        future.result()
    assert info.value.code() == grpc.StatusCode.UNAVAILABLE
    assert not server.pool.busy_pids()  # the other share was stopped, nothing left busy
    assert wait_until(lambda: len(server.pool.pids) == 2 and victim not in server.pool.pids,
                      timeout=120)
    # what the failed call left in its claim pipe is not taken by the next ones: each of
    # them answers every method, spread again
    for _ in range(4):
        assert _comparable(stub.Plan(small, timeout=120)) == expected


def test_a_deadline_stops_every_worker_of_a_spread_plan(local_server):
    server, stub, _ = local_server(workers=2)
    # long enough spread that the deadline and the kill grace are small beside it: 4096
    # waypoints of 12 joints (0.7-1.5 s spread here), doubled once while it takes under 1.5 s
    n, full = 4096, 0.0
    while full < 1.5 and n <= 8192:  # (the server takes at most 10 000 waypoints)
        request = joint_request(random_walk(n, 12, seed=8))
        request.omit_trajectories = True
        stub.Plan(request, timeout=300)  # warm: the method costs are known from here on
        start = time.perf_counter()
        assert stub.Plan(request, timeout=300).results
        full = time.perf_counter() - start
        n *= 2
    start = time.perf_counter()
    future = stub.Plan.future(request, timeout=0.15 * full)
    assert wait_until(lambda: len(server.pool.busy_pids()) == 2, timeout=0.15 * full)
    with pytest.raises(grpc.RpcError) as info:
        future.result()
    assert info.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    # both stop at the deadline (or are killed a grace later), long before their shares
    # would have ended
    assert wait_until(lambda: not server.pool.busy_pids(), timeout=10)
    assert time.perf_counter() - start < 0.15 * full + KILL_GRACE_S + 0.3 < full, full
    assert wait_until(lambda: len(server.pool.pids) == 2, timeout=120)
