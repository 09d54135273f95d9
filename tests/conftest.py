"""Shared test fixtures: a real Isochron server on an ephemeral port, reached over a real channel.

- ``isochron_address`` (session): ``"127.0.0.1:<port>"`` of a running server (default
  :class:`service.config.ServerConfig`, bound to 127.0.0.1 port 0).
- ``isochron_channel`` (session): a ``grpc.Channel`` to it.
- ``isochron_stub`` (session): an ``isochron_pb2_grpc.TrajectoryServiceStub`` on that channel.
- ``server_factory`` (function): ``server_factory(**config_changes) -> address`` starts a
  further server with its own configuration (e.g. ``workers=1, max_concurrent_rpcs=1``),
  stopped after the test.
- ``local_server`` (function): ``local_server(**config_changes) -> (server, stub, channel)``,
  the same with the server object itself (its worker pool, ``server.address``) and a
  channel that takes answers up to 64 MiB.

Property tests (hypothesis) draw the same examples on every run by default (profile
``repeatable``), so that a run on a clean clone passes or fails on the code alone. The
profile ``explore`` draws new ones each run, to look for new counterexamples:
``make test PYTEST_ARGS=--hypothesis-profile=explore`` (a failure prints the example and
``@reproduce_failure`` line to replay it).
"""

from __future__ import annotations

import grpc
import pytest
from hypothesis import settings

settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("repeatable")


def _start(**changes):
    from service.config import ServerConfig
    from service.server import create_server

    config = ServerConfig().with_(**changes)
    server, port = create_server("127.0.0.1:0", config)
    return server, f"127.0.0.1:{port}"


@pytest.fixture(scope="session")
def isochron_address():
    server, address = _start()
    yield address
    server.stop(0).wait()


@pytest.fixture(scope="session")
def isochron_channel(isochron_address):
    channel = grpc.insecure_channel(isochron_address)
    grpc.channel_ready_future(channel).result(timeout=10)
    yield channel
    channel.close()


@pytest.fixture(scope="session")
def isochron_stub(isochron_channel):
    from isochron.v1 import isochron_pb2_grpc

    return isochron_pb2_grpc.TrajectoryServiceStub(isochron_channel)


@pytest.fixture
def server_factory():
    servers = []

    def make(**changes) -> str:
        server, address = _start(**changes)
        servers.append(server)
        return address

    yield make
    for server in servers:
        server.stop(0).wait()


@pytest.fixture
def local_server():
    from isochron.v1 import isochron_pb2_grpc

    made = []

    def make(**changes):
        server, address = _start(**changes)
        server.address = address
        channel = grpc.insecure_channel(
            address, options=[("grpc.max_receive_message_length", 64 * 1024 * 1024)])
        made.append((server, channel))
        return server, isochron_pb2_grpc.TrajectoryServiceStub(channel), channel

    yield make
    for server, channel in made:
        channel.close()
        server.stop(0).wait(30)
