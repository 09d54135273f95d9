"""A container HEALTHCHECK through the standard gRPC health service (``grpc.health.v1``).

``python -m isochron_client.healthcheck [--address HOST:PORT] [--service NAME] [--timeout S]``
exits 0 when the server answers SERVING, 1 otherwise (NOT_SERVING while draining, no answer,
unknown service). The default address is ``127.0.0.1:$ISOCHRON_PORT`` (port 50051 when unset),
so a Dockerfile ``HEALTHCHECK CMD ["python", "-m", "isochron_client.healthcheck"]`` follows the
port the server was configured with. The same check as ``grpc-health-probe``, without a Go
binary in the image. For a TLS server: ``--tls-ca`` (the CA of the server certificate),
and for mutual TLS ``--tls-cert`` / ``--tls-key`` (defaults: ``ISOCHRON_HEALTH_TLS_CA``,
``ISOCHRON_HEALTH_TLS_CERT``, ``ISOCHRON_HEALTH_TLS_KEY``; ``--tls-server-name`` when the
certificate does not name the address dialled).
"""

from __future__ import annotations

import argparse
import os
import sys


def check(address: str, service: str = "", timeout: float = 3.0, *, credentials=None,
          server_name: str = "") -> tuple[bool, str]:
    """(serving, status name or error) of ``service`` at ``address`` (TLS with
    ``credentials``, a ``grpc.ChannelCredentials``)."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    options = [("grpc.ssl_target_name_override", server_name)] if server_name else []
    channel = (grpc.secure_channel(address, credentials, options=options) if credentials
               else grpc.insecure_channel(address))
    with channel:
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
    env = os.environ.get
    parser.add_argument("--tls-ca", default=env("ISOCHRON_HEALTH_TLS_CA", ""),
                        help="PEM CA of the server certificate (set: TLS)")
    parser.add_argument("--tls-cert", default=env("ISOCHRON_HEALTH_TLS_CERT", ""),
                        help="PEM client certificate (mutual TLS)")
    parser.add_argument("--tls-key", default=env("ISOCHRON_HEALTH_TLS_KEY", ""),
                        help="PEM key of the client certificate")
    parser.add_argument("--tls-server-name", default="",
                        help="name the server certificate must carry, if not the address")
    args = parser.parse_args(argv)
    credentials = None
    if args.tls_ca or args.tls_cert:
        from isochron_client.client import tls_credentials

        credentials = tls_credentials(args.tls_ca or None, args.tls_cert or None,
                                      args.tls_key or None)
    ok, status = check(args.address, args.service, args.timeout, credentials=credentials,
                       server_name=args.tls_server_name)
    print(f"{args.address} {args.service or '(server)'}: {status}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
