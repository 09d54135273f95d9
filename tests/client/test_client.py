"""The client library against the real server (fixture ``isochron_address``).

Oracles: the server's ``Sample`` stream, computed by the server's own evaluator
(``solvers.trajectory.Trajectory``), a code path separate from the client's
:class:`isochron_client.Trajectory`; dense local sampling for the reported peaks; the
request's own numbers for the field paths of errors.
"""

from __future__ import annotations

import grpc
import numpy as np
import pytest
from client_helpers import CARTESIAN_SAMPLED, EXAMPLE_FILES, EXAMPLES, planned_or_skip
from isochron_client import IsochronClient, IsochronError, load_request

PERIOD = 0.004  # s


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_local_evaluation_equals_the_server_sample_stream(isochron_address, client, path):
    run = planned_or_skip(isochron_address, path)
    request = load_request(path)
    ok = [r for r in run.plan if r.ok]
    assert ok, "no method produced a trajectory"
    if run.cartesian:  # each Sample re-solves the Cartesian path: a few methods suffice
        ok = [r for r in ok if r.method in CARTESIAN_SAMPLED] or ok[:1]
    for result in ok:
        streamed = client.sample(request, method=result.method, period=PERIOD, chunk_size=97)
        local = result.trajectory.sample(PERIOD)
        assert streamed.joint_names == run.plan.joint_names
        assert len(streamed) == len(local) == streamed.total_points
        # time_from_start travels as a Duration (ns), hence 0.5 ns.
        np.testing.assert_allclose(streamed.times, local.times, rtol=0, atol=0.51e-9)
        assert streamed.times[0] == 0.0
        assert streamed.times[-1] == pytest.approx(result.duration, abs=1e-9)
        for name in ("positions", "velocities", "accelerations"):
            np.testing.assert_allclose(getattr(streamed, name), getattr(local, name),
                                       rtol=0, atol=1e-9, err_msg=f"{result.method} {name}")


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_reported_peaks_match_dense_local_evaluation(isochron_address, path):
    run = planned_or_skip(isochron_address, path)
    for result in (r for r in run.plan if r.ok):
        traj = result.trajectory
        b, h = traj.breakpoints, np.diff(traj.breakpoints)
        # a fine grid, every breakpoint, and just left of each (the end of each piece)
        t = np.unique(np.concatenate([np.linspace(0.0, traj.duration, 20001), b,
                                      b[1:] - np.minimum(1e-9, h / 4)]))
        for derivative, quantity in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
            dense = np.abs(traj.evaluate(t, derivative)).max(axis=0)
            for j, check in enumerate(result.checks(quantity)):
                if check.unbounded:
                    continue
                # The server's peak is exact (solvers/peaks.py): never below this sample, and
                # above it by no more than a 20001-point sample can miss.
                where = (result.method, quantity, j, check.peak, dense[j])
                assert check.peak <= dense[j] * (1 + 1e-3) + 1e-12, where
                assert check.peak >= dense[j] * (1 - 1e-9) - 1e-12, where


def test_sample_chunks_stream_in_order_with_progress(client):
    request = load_request(EXAMPLES / "ur5_joint.yaml")
    seen = []
    samples = client.sample(request, method="linear", period=0.001, chunk_size=100,
                            progress=lambda done, total: seen.append((done, total)))
    total = len(samples)
    assert seen[-1] == (total, total)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    assert len(seen) == -(-total // 100)
    assert samples.result is not None and samples.result.method == "linear"
    assert samples.result.trajectory is None  # omitted on the stream


def test_methods_and_robots_are_listed(client):
    methods = client.methods()
    assert methods and all(m.name and m.description for m in methods)
    robots = {r.name: r for r in client.robots()}
    assert {"planar_2dof", "scara", "ur5"} <= set(robots)
    assert len(robots["ur5"].joints) == 6 and robots["ur5"].max_velocity.shape == (6,)


def test_bad_input_surfaces_reason_and_field_path(client):
    with pytest.raises(IsochronError) as info:
        client.plan(joint_names=["a", "b"], positions=[[0.0, 0.0], [1.0, float("nan")]],
                    limits={"max_velocity": 1.0, "max_acceleration": 1.0})
    err = info.value
    assert err.code == grpc.StatusCode.INVALID_ARGUMENT
    assert err.reason and err.reason == err.reason.upper() and err.domain
    assert "joint_waypoints.points[1].positions[1]" in err.fields
    assert "joint_waypoints.points[1].positions[1]" in str(err)


def test_unknown_robot_and_method_have_their_reasons(client):
    with pytest.raises(IsochronError) as info:
        client.plan(robot="no_such_robot", joint_names=["a"], positions=[[0.0], [1.0]])
    assert info.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert info.value.reason == "UNKNOWN_ROBOT"
    with pytest.raises(IsochronError) as info:
        client.plan(robot="planar_2dof", joint_names=["joint1", "joint2"],
                    positions=[[0.0, 0.0], [1.0, 1.0]], methods=["no_such_method"])
    assert info.value.reason == "UNKNOWN_METHOD"
    assert any(f.startswith("methods") for f in info.value.fields)


def test_unreachable_server_is_unavailable_not_a_hang():
    with IsochronClient("127.0.0.1:1", timeout=2.0) as c, pytest.raises(IsochronError) as info:
        c.methods()
    assert info.value.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def test_health_check_module_reports_serving(isochron_address):
    from isochron_client import healthcheck

    assert healthcheck.main(["--address", isochron_address]) == 0
    assert healthcheck.main(["--address", "127.0.0.1:1", "--timeout", "0.5"]) == 1
    with IsochronClient(isochron_address) as c:
        assert c.health() == "SERVING"
        assert c.health("isochron.v1.TrajectoryService") == "SERVING"


def test_request_id_travels_to_the_server_and_back(client):
    plan = client.plan(joint_names=["a"], positions=[[0.0], [1.0]], methods=["linear"],
                       limits={"max_velocity": 1.0, "max_acceleration": 1.0},
                       request_id="cell-7.job-42")
    assert plan.request_id == "cell-7.job-42"
    with pytest.raises(IsochronError) as info:
        client.plan(joint_names=["a"], positions=[[0.0], [float("inf")]],
                    request_id="cell-7.job-43")
    assert info.value.request_id == "cell-7.job-43"


def _held_stream(client: IsochronClient):
    """A Sample stream of 300 001 points x 6 joints (300 s at 1 ms, ~50 MB) whose first chunk
    is read: far beyond what HTTP/2 flow control lets a server send unread, so the call stays
    in flight on its replica until the test reads or closes it. Returns (chunks, first)."""
    names = [f"j{i}" for i in range(6)]
    chunks = client.sample_chunks(joint_names=names, positions=[[0.0] * 6, [0.3] * 6],
                                  limits={"max_velocity": 1e-3, "max_acceleration": 1.0},
                                  methods=["linear"], method="linear", period=1e-3,
                                  chunk_size=1000, timeout=120.0)
    return chunks, next(chunks)


SMALL = {"joint_names": ["a"], "positions": [[0.0], [1.0]], "methods": ["linear"],
         "limits": {"max_velocity": 1.0, "max_acceleration": 1.0}}


def test_round_robin_spreads_concurrent_calls_over_replicas(server_factory):
    # Two replicas that each take ONE call at a time (RESOURCE_EXHAUSTED beyond). While one
    # replica is busy with a stream this test holds open, a second call succeeds only if it
    # goes to the other replica.
    a = server_factory(workers=2, max_concurrent_rpcs=1)
    b = server_factory(workers=2, max_concurrent_rpcs=1)
    with IsochronClient(f"ipv4:{a},{b}", timeout=60.0, load_balancing="round_robin") as spread:
        spread.wait_ready(10.0)
        for _ in range(4):  # connect every subchannel
            spread.methods()
        held, _first = _held_stream(spread)
        assert spread.plan(**SMALL)["linear"].ok
        held.close()
    # Control: the default pick_first policy sends the second call to the busy replica too,
    # which refuses it (fresh replicas, so no earlier call is still being released).
    c = server_factory(workers=2, max_concurrent_rpcs=1)
    d = server_factory(workers=2, max_concurrent_rpcs=1)
    with IsochronClient(f"ipv4:{c},{d}", timeout=60.0) as pinned:
        pinned.wait_ready(10.0)
        held, first = _held_stream(pinned)
        with pytest.raises(IsochronError) as info:
            pinned.plan(**SMALL)
        assert info.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED
        received = len(first.times) + sum(len(ch.times) for ch in held)
        assert received == 300_001  # the held call itself completes


def test_a_yaml_path_is_a_request(client):
    by_path = client.plan(str(EXAMPLES / "point_to_point.yaml"), methods=["trapezoid"])
    by_message = client.plan(load_request(EXAMPLES / "point_to_point.yaml"),
                             methods=["trapezoid"])
    assert by_path.proto.results[0].trajectory == by_message.proto.results[0].trajectory


def test_sampling_a_planned_trajectory_again_needs_no_solve_and_gives_the_same_samples(client):
    request = load_request(EXAMPLES / "ur5_joint.yaml")
    plan = client.plan(request, methods=["cubic_spline"])
    result = plan["cubic_spline"]
    again = client.sample_trajectory(result, plan.joint_names, period=0.004, chunk_size=200)
    resolved = client.sample(request, method="cubic_spline", period=0.004, chunk_size=200)
    assert again.result is None and resolved.result is not None
    np.testing.assert_array_equal(again.times, resolved.times)
    for attr in ("positions", "velocities", "accelerations"):
        np.testing.assert_allclose(getattr(again, attr), getattr(resolved, attr), rtol=1e-12,
                                   atol=1e-12)
    # the client's own local evaluation of the planned pieces agrees too
    np.testing.assert_allclose(again.positions, result.trajectory.positions(again.times),
                               rtol=1e-9, atol=1e-9)
