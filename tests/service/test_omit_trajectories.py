"""PlanRequest.omit_trajectories: the checks without the pieces, so large answers fit the
default 4 MiB receive limit of gRPC clients."""

import grpc
import numpy as np
from isochron.v1 import isochron_pb2_grpc
from svc_helpers import joint_request, random_walk

DEFAULT_CLIENT_LIMIT = 4 * 1024 * 1024


def test_omitting_trajectories_keeps_every_check_and_drops_only_the_pieces(isochron_stub):
    request = joint_request(random_walk(8, 6, seed=3))
    full = isochron_stub.Plan(request, timeout=120)
    request.omit_trajectories = True
    slim = isochron_stub.Plan(request, timeout=120)
    assert [r.method for r in slim.results] == [r.method for r in full.results]
    for a, b in zip(full.results, slim.results, strict=True):
        assert not b.HasField("trajectory")
        assert _comparable(a) == _comparable(b)


def _comparable(result):
    """The result without its trajectory and wall-clock figures (which differ per call)."""
    out = type(result)()
    out.CopyFrom(result)
    out.ClearField("solve_time")
    out.ClearField("trajectory")
    timings = [d for d in out.diagnostics if d.name.endswith("solve_time")]
    for d in timings:
        out.diagnostics.remove(d)
    return out


def test_a_large_plan_fits_a_default_client_once_trajectories_are_omitted(isochron_address):
    # 512 waypoints x 6 joints, every method (jerk limited: Ruckig too): the pieces pass 4 MiB
    request = joint_request(random_walk(512, 6, seed=4), jerk=10.0)
    with grpc.insecure_channel(isochron_address) as channel:  # default 4 MiB limit
        stub = isochron_pb2_grpc.TrajectoryServiceStub(channel)
        try:
            stub.Plan(request, timeout=300)
            too_large = False
        except grpc.RpcError as err:
            too_large = err.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        request.omit_trajectories = True
        slim = stub.Plan(request, timeout=300)
    assert too_large, "the full answer should not fit the default limit (test premise)"
    assert slim.ByteSize() < DEFAULT_CLIENT_LIMIT
    assert all(np.isfinite(r.duration.seconds) for r in slim.results)
