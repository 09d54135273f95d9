"""Bounded error details, undecodable requests, complete metrics and reflection.

Oracles: the C-core Python client's own metadata limit (8 KiB by default: an error over it
arrives as RESOURCE_EXHAUSTED without details), the byte size of the trailers it received,
the Prometheus registry, the kernel's socket table (/proc/net/tcp*), and the real grpcurl
and ghz over reflection.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import grpc
import pytest
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc
from isochron_client import IsochronClient, IsochronError
from svc_helpers import call_error, counter, joint_request, random_walk, rich_error, wait_until

from bench.bench_deploy import port_taken

ROOT = Path(__file__).resolve().parents[2]
SERVICE = "isochron.v1.TrajectoryService"
#: the default hard limit of received metadata of C-core clients (Python, C++), bytes
METADATA_LIMIT = 8 * 1024


def tool(name: str) -> str | None:
    local = ROOT / ".tools" / "bin" / name
    return str(local) if local.exists() else shutil.which(name)


def trailer_bytes(err: grpc.RpcError) -> int:
    return sum(len(k) + len(v if isinstance(v, bytes) else v.encode())
               for k, v in err.trailing_metadata() or ()) + len((err.details() or "").encode())


def long_text_requests():
    """Requests whose errors echo long client text (the cases that broke C-core clients)."""
    base = joint_request(random_walk(3, 2), methods=["linear"])
    robot = pb.PlanRequest()
    robot.CopyFrom(base)
    robot.robot.name = "r" * 4096
    methods = pb.PlanRequest()
    methods.CopyFrom(base)
    methods.methods[:] = [f"m{i}" + "x" * 8000 for i in range(8)]
    options = pb.PlanRequest()
    options.CopyFrom(base)
    options.method_options["o" * 8000].values["g" * 8000] = 1.0
    joints = joint_request(random_walk(3, 64), names=[f"{i}" + "j" * 600 for i in range(64)],
                           robot="ur5")
    limits = pb.PlanRequest()
    limits.CopyFrom(joint_request(random_walk(3, 64), names=[f"{i}" + "k" * 600
                                                             for i in range(64)]))
    for lim in limits.limits:
        lim.joint_name = "u" + lim.joint_name  # 64 limits for unknown 600-character joints
    return {"robot_name_4k": robot, "method_names_8k": methods, "option_names_8k": options,
            "joint_names_600": joints, "limit_joint_names_600": limits}


@pytest.mark.parametrize("name", list(long_text_requests()))
def test_errors_echoing_long_text_stay_small_for_a_c_core_client(isochron_stub, name):
    request = long_text_requests()[name]
    with pytest.raises(grpc.RpcError) as info:
        isochron_stub.Plan(request, timeout=30)
    err = info.value
    # over the metadata limit the client itself would answer RESOURCE_EXHAUSTED, no details
    assert err.code() == grpc.StatusCode.INVALID_ARGUMENT, (err.code(), err.details())
    decoded = rich_error(err)
    assert decoded.reason and decoded.violations
    assert trailer_bytes(err) < METADATA_LIMIT / 2, trailer_bytes(err)
    for field, description in decoded.violations:
        assert len(description) <= 256
        # a field path is kept whole as the server built it: no cut inside brackets
        assert field.count("[") == field.count("]")


def test_the_python_client_decodes_a_bounded_error(isochron_address):
    with IsochronClient(isochron_address, timeout=30) as client, \
            pytest.raises(IsochronError) as info:
        client.plan_raw(joint_request(random_walk(3, 2), methods=["z" * 8000]))
    assert info.value.reason == "UNKNOWN_METHOD"
    assert info.value.fields == ["methods[0]"]


@pytest.mark.parametrize("payload", [
    b"\xff\xff\xff\xff",  # a truncated varint
    b"\x12\x05\x0a\x03\xff\xfe\xfd",  # joint_waypoints.joint_names[0] not UTF-8
], ids=["garbage", "non_utf8_joint_name"])
def test_undecodable_requests_are_invalid_argument_and_counted(isochron_channel, payload):
    before = counter("isochron_rpc_total", rpc="Plan", code="INVALID_ARGUMENT")
    call = isochron_channel.unary_unary(f"/{SERVICE}/Plan")
    with pytest.raises(grpc.RpcError) as info:
        call(payload, timeout=10)
    err = rich_error(info.value)
    assert (err.code, err.reason) == (grpc.StatusCode.INVALID_ARGUMENT, "UNDECODABLE_REQUEST")
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="Plan",
                                      code="INVALID_ARGUMENT") == before + 1)


def test_unknown_methods_are_unimplemented_and_counted(isochron_channel):
    before = counter("isochron_rpc_total", rpc="unknown", code="UNIMPLEMENTED")
    for method in (f"/{SERVICE}/NoSuchMethod", "/no.such.Service/X"):
        err = call_error(isochron_channel.unary_unary(method), b"", timeout=5)
        assert (err.code, err.reason) == (grpc.StatusCode.UNIMPLEMENTED, "UNIMPLEMENTED")
    assert counter("isochron_rpc_total", rpc="unknown", code="UNIMPLEMENTED") == before + 2
    assert counter("isochron_rpc_latency_seconds_count", rpc="unknown",
                   code="UNIMPLEMENTED") >= 2


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as the kernel lists them) of sockets listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, hexport = local.rsplit(":", 1)
                if state == "0A" and int(hexport, 16) == port:
                    found.add(addr)
    return found


def test_the_metrics_endpoint_binds_the_host_address():
    import socket

    for _attempt in range(5):  # a port chosen free can be taken before the server binds it
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            mport = s.getsockname()[1]
        proc = subprocess.Popen([sys.executable, "-m", "service.server", "--host",
                                 "127.0.0.1", "--port", "0", "--metrics-port", str(mport),
                                 "--workers", "1"], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        line = proc.stdout.readline()
        if "listening" in line or not port_taken(proc.stderr.read()):
            break
        proc.wait(10)
    try:
        assert "listening" in line
        assert _listening_addresses(mport) == {"0100007F"}  # 127.0.0.1 only
    finally:
        proc.kill()
        proc.wait(10)


# --------------------------------------------------------------------------- reflection
@pytest.mark.skipif(tool("grpcurl") is None, reason="grpcurl not installed")
@pytest.mark.parametrize("symbol, kind", [
    (f"{SERVICE}.Plan", "is a method"), (f"{SERVICE}.Sample", "is a method"),
    ("isochron.v1.PlanRequest", "is a message"), (SERVICE, "is a service"),
    ("isochron.v1.PlanRequest.joint_waypoints", "is a field"),
])
def test_grpcurl_describes_every_symbol(isochron_address, symbol, kind):
    done = subprocess.run([tool("grpcurl"), "-plaintext", isochron_address, "describe", symbol],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 0 and kind in done.stdout, done.stdout + done.stderr


def _reflect(channel, version: str, requests) -> list[bytes]:
    """The raw answers of ``grpc.reflection.<version>.ServerReflection`` to ``requests``."""
    call = channel.stream_stream(f"/grpc.reflection.{version}.ServerReflection/"
                                 "ServerReflectionInfo", request_serializer=lambda b: b,
                                 response_deserializer=lambda b: b)
    return list(call(iter([r.SerializeToString() for r in requests]), timeout=30))


def test_reflection_answers_the_same_as_v1_and_v1alpha(isochron_channel):
    """grpc/reflection/v1/reflection.proto declares the v1alpha messages field for field
    (the same names, numbers and types), so one request's bytes are a request of either
    version; the two services must answer them with the same bytes."""
    from grpc_reflection.v1alpha import reflection_pb2 as r

    requests = [r.ServerReflectionRequest(list_services=""),
                r.ServerReflectionRequest(file_containing_symbol=f"{SERVICE}.Plan"),
                r.ServerReflectionRequest(file_by_filename="isochron/v1/isochron.proto"),
                r.ServerReflectionRequest(file_containing_symbol="no.such.Symbol")]
    v1 = _reflect(isochron_channel, "v1", requests)
    assert v1 == _reflect(isochron_channel, "v1alpha", requests)
    answers = [r.ServerReflectionResponse.FromString(b) for b in v1]
    assert SERVICE in {s.name for s in answers[0].list_services_response.service}
    assert answers[1].file_descriptor_response.file_descriptor_proto
    assert answers[3].error_response.error_code == grpc.StatusCode.NOT_FOUND.value[0]


@pytest.mark.skipif(tool("grpcurl") is None, reason="grpcurl not installed")
def test_grpcurl_finds_reflection_at_its_first_try(isochron_address):
    """grpcurl asks for reflection v1 first and falls back to v1alpha on UNIMPLEMENTED;
    the server's own count of calls to unknown methods must not move."""
    before = counter("isochron_rpc_total", rpc="unknown", code="UNIMPLEMENTED")
    done = subprocess.run([tool("grpcurl"), "-plaintext", isochron_address, "list"],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 0 and SERVICE in done.stdout, done.stderr
    assert counter("isochron_rpc_total", rpc="unknown", code="UNIMPLEMENTED") == before


@pytest.mark.skipif(tool("ghz") is None, reason="ghz not installed")
def test_ghz_loads_the_service_over_reflection_and_calls_it(isochron_address):
    body = json.dumps({"jointWaypoints": {"jointNames": ["a"], "points": [
        {"positions": [0]}, {"positions": [1]}]},
        "limits": [{"jointName": "a", "maxVelocity": 1, "maxAcceleration": 1}],
        "methods": ["linear"]})
    start = time.perf_counter()
    done = subprocess.run([tool("ghz"), "--insecure", "--call", f"{SERVICE}/Plan", "-d", body,
                           "-n", "20", "-c", "2", "--format", "json", isochron_address],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["statusCodeDistribution"] == {"OK": 20}, report.get("errorDistribution")
    assert time.perf_counter() - start < 120


def test_a_stub_over_reflection_descriptors_can_call_plan(isochron_channel):
    from google.protobuf import descriptor_pool, message_factory
    from grpc_reflection.v1alpha.proto_reflection_descriptor_database import (
        ProtoReflectionDescriptorDatabase,
    )

    pool = descriptor_pool.DescriptorPool(ProtoReflectionDescriptorDatabase(isochron_channel))
    method = pool.FindMethodByName(f"{SERVICE}.Plan")  # resolved by its method symbol
    request_cls = message_factory.GetMessageClass(method.input_type)
    response_cls = message_factory.GetMessageClass(method.output_type)
    request = request_cls.FromString(
        joint_request(random_walk(3, 2), methods=["linear"]).SerializeToString())
    call = isochron_channel.unary_unary(f"/{SERVICE}/Plan",
                                        request_serializer=request_cls.SerializeToString,
                                        response_deserializer=response_cls.FromString)
    assert call(request, timeout=30).results[0].status == pb.METHOD_STATUS_OK
    assert pb_grpc  # the generated stubs are not needed for this


def test_health_checks_and_reflection_are_counted_with_their_final_code(isochron_channel):
    """The stock health and reflection servicers' calls land in the same counter: a Check of
    the server (OK), of an unknown service (NOT_FOUND), and a reflection stream."""
    from grpc_health.v1 import health_pb2, health_pb2_grpc
    from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

    ok = counter("isochron_rpc_total", rpc="Check", code="OK")
    missing = counter("isochron_rpc_total", rpc="Check", code="NOT_FOUND")
    listed = counter("isochron_rpc_total", rpc="ServerReflectionInfo", code="OK")
    health = health_pb2_grpc.HealthStub(isochron_channel)
    assert health.Check(health_pb2.HealthCheckRequest(service=""), timeout=5).status == \
        health_pb2.HealthCheckResponse.SERVING
    with pytest.raises(grpc.RpcError) as info:
        health.Check(health_pb2.HealthCheckRequest(service="no.such.Service"), timeout=5)
    assert info.value.code() == grpc.StatusCode.NOT_FOUND
    stub = reflection_pb2_grpc.ServerReflectionStub(isochron_channel)
    replies = list(stub.ServerReflectionInfo(
        iter([reflection_pb2.ServerReflectionRequest(list_services="")]), timeout=5))
    assert replies and replies[0].HasField("list_services_response")
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="Check", code="OK") == ok + 1)
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="Check",
                                      code="NOT_FOUND") == missing + 1)
    assert wait_until(lambda: counter("isochron_rpc_total", rpc="ServerReflectionInfo",
                                      code="OK") == listed + 1)
