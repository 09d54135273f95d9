"""Three replicas under load, one killed (SIGKILL) and one drained (SIGTERM): behind nginx as
an L7 gRPC balancer (load from ghz) and with client-side round_robin (the Python client).

The replicas are processes (``python -m service.server``), not containers. The run is
:mod:`bench.bench_deploy` (which also writes the figures the README quotes); this test checks
its goals against independent records of the same calls: the load generator's own count
(ghz's summary, the client's per-call results), nginx's access log (each call's upstreams and
times), each replica's JSON log (one line per answered call, with the request id) and its
Prometheus ``/metrics``, and the exit codes the operating system reports.
"""

from __future__ import annotations

import pytest

from bench import bench_deploy


@pytest.fixture(scope="module")
def runs(tmp_path_factory, request):
    missing = [t for t in ("nginx", "ghz") if bench_deploy.tool(t) is None]
    if missing:
        pytest.skip(f"{' and '.join(missing)} not installed (make deploy-tools installs them)")
    out = tmp_path_factory.mktemp("deploy") / "deploy.json"
    result = bench_deploy.main(["--out", str(out), "--runs", "nginx,client"])
    capman = request.config.pluginmanager.getplugin("capturemanager")
    with capman.global_and_fixture_disabled():
        for name, run in result["runs"].items():
            print(f"\n[multi-replica, {name}] 3 replicas as processes (not containers): "
                  f"{bench_deploy._brief(run)}")
    return result["runs"]


@pytest.mark.parametrize("name", ["nginx", "client"])
def test_only_calls_in_flight_on_the_killed_replica_fail(runs, name):
    run = runs[name]
    assert run["goals"]["only_calls_started_on_the_killed_replica_fail"], run["failed_calls"]
    assert run["failed"] <= run["concurrency"]
    killed = run["replicas"][0]
    assert killed["exit_code"] == -9
    # no failed call was answered by another replica (it would be in that replica's log)
    assert all(not r["failed_call_ids_in_its_log"] for r in run["replicas"][1:])
    # the failures were not hidden behind a code that a client would not retry elsewhere
    if name == "client":
        assert set(run["status"]) <= {"OK", "UNAVAILABLE"}


@pytest.mark.parametrize("name", ["nginx", "client"])
def test_the_drained_replica_loses_none(runs, name):
    run = runs[name]
    drained = run["replicas"][1]
    assert run["goals"]["drained_replica_loses_none"], run["failed_calls"]
    assert drained["exit_code"] == 0
    # it really was under load when its drain began
    assert run["goals"]["drained_replica_was_under_load"], drained
    # and it left within its drain delay + grace (+ the time to exit)
    settings = run["settings"]
    assert drained["sigterm_to_exit_s"] <= settings["drain_delay"] + settings["grace"] + 3.0


@pytest.mark.parametrize("name", ["nginx", "client"])
def test_calls_spread_over_every_replica(runs, name):
    run = runs[name]
    before = [r["plans_at_kill_metrics"] for r in run["replicas"]]
    assert min(before) > 0, before
    # per-call balancing: three replicas each took a third of the calls while all were up
    assert run["spread_before_kill"] <= 1.5, before
    # the kept replica took the load of the other two afterwards
    totals = [sum(r["plans_answered_log"].values()) for r in run["replicas"]]
    assert totals[2] > max(totals[0], totals[1]), totals


@pytest.mark.parametrize("name", ["nginx", "client"])
def test_counts_agree_between_records(runs, name):
    run = runs[name]
    answered = sum(r["plans_answered_log"].get("OK", 0) for r in run["replicas"])
    if name == "nginx":
        calls, ok = run["ghz"]["calls"], run["ghz"]["status"].get("OK", 0)
        # nginx logged every call ghz sent, and the same failures; the only calls it has no
        # line for are those ghz's client failed unsent ("the connection is draining"),
        # counted from ghz's own per-call details, in the second after the reload's GOAWAY
        not_sent = run["refused_by_the_client_at_the_reload"]
        assert run["goals"]["calls_not_sent_only_at_the_reload"], not_sent
        assert not_sent["count"] == sum(n for e, n in run["ghz"]["errors"].items()
                                        if bench_deploy.NOT_SENT in e)
        assert run["calls_in_access_log"] == calls - not_sent["count"]
        assert calls - ok == run["failed"] + not_sent["count"]
        by_upstream = run["calls_per_replica_log"]
        for r in run["replicas"][1:]:  # nginx's view of who answered = the replicas' own
            assert by_upstream[r["address"]] == sum(r["plans_answered_log"].values())
    else:
        calls, ok = run["calls"], run["status"].get("OK", 0)
    # every OK the client saw was logged by exactly one replica as answered (the killed one
    # may have logged a call whose answer it could not send any more)
    killed_logged_failures = len(run["replicas"][0]["failed_call_ids_in_its_log"])
    assert answered == ok + killed_logged_failures
    # the kept replica's /metrics, scraped after the load, count what it logged
    kept = run["replicas"][2]
    assert kept["plans_answered_metrics"] == sum(kept["plans_answered_log"].values())
    # the killed replica's scrape came just before the kill: at most its log's count
    killed = run["replicas"][0]
    assert killed["plans_at_kill_metrics"] <= sum(killed["plans_answered_log"].values())


def test_calls_not_sent_are_timed_from_ghz_details():
    """ghz's timestamps (UTC, ns) against the reload's epoch time, worked by hand."""
    reload_at = 1_800_000_000.25  # 2027-01-15T08:00:00.25Z
    details = [
        {"timestamp": "2027-01-15T08:00:00.750000001Z", "status": "Unavailable",
         "error": f"rpc error: code = Unavailable desc = {bench_deploy.NOT_SENT}"},
        {"timestamp": "2027-01-15T08:00:00.300000000Z", "status": "Unavailable",
         "error": "rpc error: code = Unavailable desc = unexpected HTTP status code 502"},
        {"timestamp": "2027-01-15T08:00:01Z", "status": "OK", "error": ""},
    ]
    out = bench_deploy.refused_at_reload(details, reload_at)
    assert out["count"] == 1
    assert out["s_after_reload"] == [pytest.approx(0.5, abs=1e-4)]


@pytest.mark.parametrize("taken", ["grpc", "metrics"])
def test_a_replica_whose_port_was_taken_is_started_on_new_ports(tmp_path, monkeypatch, taken):
    """A port chosen free can be taken before the replica binds it (the CI run that found this
    lost its metrics port to another process). Here a listening socket holds the port the
    first choice returns; the replica must still come up, on other ports, and the first one
    must have exited because of that port."""
    import socket

    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    held.listen()
    port = held.getsockname()[1]
    real = bench_deploy.free_ports
    calls = []

    def first_taken(n):
        ports = real(n)
        if not calls:
            ports[0 if taken == "grpc" else 1] = port
        calls.append(list(ports))
        return ports

    monkeypatch.setattr(bench_deploy, "free_ports", first_taken)
    try:
        (replica,) = bench_deploy.start_replicas(tmp_path, 1, grace=1.0, drain_delay=0.0,
                                                 workers=1)
    finally:
        held.close()
    try:
        assert len(calls) == 2 and port not in calls[1]
        assert (replica.port, replica.metrics_port) == tuple(calls[1])
        assert replica.proc.poll() is None
    finally:
        replica.close()
