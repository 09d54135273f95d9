"""A container HEALTHCHECK through the standard gRPC health service (``grpc.health.v1``).

``python -m isochron_client.healthcheck [--address HOST:PORT] [--service NAME] [--timeout S]``
exits 0 when the server answers SERVING, 1 otherwise (NOT_SERVING while draining, no answer,
unknown service). The default address is ``127.0.0.1:$ISOCHRON_PORT`` (port 50051 when unset),
so a Dockerfile ``HEALTHCHECK CMD ["python", "-m", "isochron_client.healthcheck"]`` follows the
port the server was configured with. The same check as ``grpc-health-probe``, without a Go
binary in the image.
"""

from __future__ import annotations

import argparse
import os
import sys


def check(address: str, service: str = "", timeout: float = 3.0) -> tuple[bool, str]:
    """(serving, status name or error) of ``service`` at ``address``."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    with grpc.insecure_channel(address) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        try:
            reply = stub.Check(health_pb2.HealthCheckRequest(service=service), timeout=timeout)
        except grpc.RpcError as exc:
            return False, f"{exc.code().name}: {exc.details()}"
    name = health_pb2.HealthCheckResponse.ServingStatus.Name(reply.status)
    return reply.status == health_pb2.HealthCheckResponse.SERVING, name


def main(argv: list[str] | None = None) -> int:
    port = os.environ.get("ISOCHRON_PORT", "50051")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", default=f"127.0.0.1:{port}")
    parser.add_argument("--service", default="", help='service name ("" = whole server)')
    parser.add_argument("--timeout", type=float, default=3.0, help="deadline in s")
    args = parser.parse_args(argv)
    ok, status = check(args.address, args.service, args.timeout)
    print(f"{args.address} {args.service or '(server)'}: {status}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
