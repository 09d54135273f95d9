"""TLS and mutual TLS: certificates made by the test (openssl CLI), checked with the Python
client, the real grpcurl and grpc-health-probe, and the container health check.

Oracle: the TLS handshake itself -- a client that does not trust the server, or that has no
certificate the server's client CA signed, gets no answer at all (UNAVAILABLE), while one
with the right credentials is served, health and reflection included.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from isochron.v1 import isochron_pb2 as pb
from isochron.v1 import isochron_pb2_grpc as pb_grpc
from isochron_client import IsochronClient, IsochronError, tls_credentials
from svc_helpers import joint_request, random_walk

from service.config import ServerConfig, from_args
from service.server import create_server

ROOT = Path(__file__).resolve().parents[2]
OPENSSL = shutil.which("openssl")
pytestmark = pytest.mark.skipif(OPENSSL is None, reason="openssl CLI not installed")


def tool(name: str) -> str | None:
    local = ROOT / ".tools" / "bin" / name
    return str(local) if local.exists() else shutil.which(name)


def _ssl(*args, cwd):
    subprocess.run([OPENSSL, *args], cwd=cwd, check=True, capture_output=True)


def _ca(directory: Path, name: str) -> None:
    _ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj",
         f"/CN={name}", "-keyout", f"{name}.key", "-out", f"{name}.pem", cwd=directory)


def _leaf(directory: Path, name: str, ca: str, *, server: bool) -> None:
    ext = directory / f"{name}.ext"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n" if server
                   else "extendedKeyUsage=clientAuth\n")
    _ssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={name}", "-keyout",
         f"{name}.key", "-out", f"{name}.csr", cwd=directory)
    _ssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
         "-CAcreateserial", "-days", "2", "-extfile", ext.name, "-out", f"{name}.pem",
         cwd=directory)


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("certs")
    _ca(d, "ca")
    _ca(d, "rogue")
    _leaf(d, "server", "ca", server=True)
    _leaf(d, "client", "ca", server=False)
    _leaf(d, "stranger", "rogue", server=False)  # a client certificate of another CA
    return d


@pytest.fixture(scope="module")
def tls_server(certs):
    config = ServerConfig(workers=1, tls_cert=str(certs / "server.pem"),
                          tls_key=str(certs / "server.key"))
    server, port = create_server("127.0.0.1:0", config)
    yield f"127.0.0.1:{port}"
    server.stop(0).wait(30)


@pytest.fixture(scope="module")
def mtls_server(certs):
    config = ServerConfig(workers=1, tls_cert=str(certs / "server.pem"),
                          tls_key=str(certs / "server.key"),
                          tls_client_ca=str(certs / "ca.pem"))
    server, port = create_server("127.0.0.1:0", config)
    yield f"127.0.0.1:{port}"
    server.stop(0).wait(30)


def small_request() -> pb.PlanRequest:
    return joint_request(random_walk(3, 2), methods=["linear"])


def _unavailable(channel: grpc.Channel) -> bool:
    stub = pb_grpc.TrajectoryServiceStub(channel)
    try:
        stub.ListMethods(pb.ListMethodsRequest(), timeout=5)
    except grpc.RpcError as err:
        return err.code() == grpc.StatusCode.UNAVAILABLE
    finally:
        channel.close()
    return False


def test_tls_serves_a_client_that_trusts_the_ca_and_nobody_else(tls_server, certs):
    with IsochronClient(tls_server, timeout=60,
                        credentials=tls_credentials(certs / "ca.pem")) as client:
        assert client.plan_raw(small_request()).results[0].status == pb.METHOD_STATUS_OK
        assert client.health() == "SERVING"
    assert _unavailable(grpc.insecure_channel(tls_server))  # plaintext: no answer
    rogue = grpc.ssl_channel_credentials((certs / "rogue.pem").read_bytes())
    assert _unavailable(grpc.secure_channel(tls_server, rogue))  # does not trust it


def test_mutual_tls_needs_a_client_certificate_of_the_client_ca(mtls_server, certs):
    ca = certs / "ca.pem"
    with IsochronClient(mtls_server, timeout=60, credentials=tls_credentials(
            ca, certs / "client.pem", certs / "client.key")) as client:
        assert client.plan_raw(small_request()).results
        assert client.health() == "SERVING"
    for creds in (tls_credentials(ca),  # no certificate
                  tls_credentials(ca, certs / "stranger.pem", certs / "stranger.key")):
        with IsochronClient(mtls_server, timeout=10, credentials=creds) as client, \
                pytest.raises(IsochronError) as info:
            client.methods()
        assert info.value.code == grpc.StatusCode.UNAVAILABLE
    health = health_pb2_grpc.HealthStub(grpc.secure_channel(mtls_server, tls_credentials(ca)))
    with pytest.raises(grpc.RpcError) as info:
        health.Check(health_pb2.HealthCheckRequest(), timeout=5)
    assert info.value.code() == grpc.StatusCode.UNAVAILABLE  # health is behind it too


@pytest.mark.skipif(tool("grpcurl") is None, reason="grpcurl not installed")
def test_grpcurl_reaches_reflection_and_plan_only_with_the_credentials(mtls_server, certs):
    grpcurl = tool("grpcurl")
    base = [grpcurl, "-cacert", str(certs / "ca.pem")]
    mine = ["-cert", str(certs / "client.pem"), "-key", str(certs / "client.key")]
    listed = subprocess.run([*base, *mine, mtls_server, "list"], capture_output=True,
                            text=True, timeout=30)
    assert listed.returncode == 0 and "isochron.v1.TrajectoryService" in listed.stdout, \
        listed.stderr
    described = subprocess.run([*base, *mine, mtls_server, "describe",
                                "isochron.v1.TrajectoryService.Plan"], capture_output=True,
                               text=True, timeout=30)
    assert "is a method" in described.stdout, described.stderr
    refused = subprocess.run([*base, mtls_server, "list"], capture_output=True, text=True,
                             timeout=30)
    assert refused.returncode != 0


@pytest.mark.skipif(tool("grpc-health-probe") is None, reason="grpc-health-probe not installed")
def test_grpc_health_probe_with_tls_flags(tls_server, mtls_server, certs):
    probe = tool("grpc-health-probe")
    ca = ["-tls", f"-tls-ca-cert={certs / 'ca.pem'}"]
    client = [f"-tls-client-cert={certs / 'client.pem'}",
              f"-tls-client-key={certs / 'client.key'}"]

    def run(address, *args):
        return subprocess.run([probe, f"-addr={address}", *args], capture_output=True,
                              text=True, timeout=30).returncode

    assert run(tls_server, *ca) == 0
    assert run(tls_server) != 0  # plaintext probe of a TLS server
    assert run(mtls_server, *ca, *client) == 0
    assert run(mtls_server, *ca) != 0


def test_the_container_health_check_speaks_tls(mtls_server, certs):
    base = [sys.executable, "-m", "isochron_client.healthcheck", "--address", mtls_server,
            "--tls-ca", str(certs / "ca.pem")]
    ok = subprocess.run([*base, "--tls-cert", str(certs / "client.pem"), "--tls-key",
                         str(certs / "client.key")], capture_output=True, text=True,
                        timeout=60)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert subprocess.run(base, capture_output=True, timeout=60).returncode != 0


def test_tls_settings_come_from_flags_or_environment(certs):
    env = {"ISOCHRON_TLS_CERT": "s.pem", "ISOCHRON_TLS_KEY": "s.key",
           "ISOCHRON_TLS_CLIENT_CA": "ca.pem"}
    config = from_args([], env)
    assert (config.tls_cert, config.tls_key, config.tls_client_ca) == ("s.pem", "s.key",
                                                                        "ca.pem")
    assert from_args(["--tls-cert", "x.pem", "--tls-key", "x.key"], {}).tls
    assert not from_args([], {}).tls  # plaintext stays the default
    with pytest.raises(SystemExit):
        from_args(["--tls-cert", "x.pem"], {})  # a certificate needs its key
