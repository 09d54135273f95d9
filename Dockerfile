# Isochron gRPC trajectory service.
#   docker build -t isochron .
#   docker run --rm -p 50051:50051 -p 9090:9090 isochron [--workers 4 ...]
# Every server flag is also an ISOCHRON_* environment variable (python -m service.server -h).
# The default base is what `make test` builds and runs: Python 3.11 on Debian 12 (bookworm);
# scripts/docker-smoke checks the image it tests has that Python and Debian release.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# ---- build: dependencies, generated gRPC stubs, the project, in one venv
FROM ${BASE_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/isochron
ENV PATH=/opt/isochron/bin:$PATH
WORKDIR /src
COPY requirements.txt ./
# C++ headers and static libraries of the Pinocchio and CasADi wheels are not needed at run
# time (about 230 MB).
RUN pip install --no-cache-dir -r requirements.txt \
    && site="$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" \
    && rm -rf "$site/cmeel.prefix/include" "$site/casadi/include" \
    && find "$site" -name '*.a' -delete
COPY pyproject.toml ./
COPY proto/ proto/
RUN mkdir -p gen/python \
    && python -m grpc_tools.protoc -I proto --python_out=gen/python --pyi_out=gen/python \
       --grpc_python_out=gen/python proto/isochron/v1/isochron.proto
COPY solvers/ solvers/
COPY service/ service/
COPY clients/ clients/
RUN pip install --no-cache-dir --no-deps .

# ---- runtime: the venv, the robot models, a non-root user
FROM ${BASE_IMAGE}
# Pinocchio's wheel links OpenMP (libgomp) from the system. The version follows the base image's
# Debian release, so it is not pinned here.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /opt/isochron /opt/isochron
COPY robots/ /opt/isochron/robots/
RUN useradd --uid 10001 --user-group --no-create-home --shell /usr/sbin/nologin isochron
ENV PATH=/opt/isochron/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLCONFIGDIR=/tmp/matplotlib \
    ISOCHRON_ROBOTS_DIR=/opt/isochron/robots \
    ISOCHRON_PORT=50051 \
    ISOCHRON_METRICS_PORT=9090 \
    ISOCHRON_GRACE=8
WORKDIR /tmp
# Fail the build, not the first request, if an import is broken (outside the source tree).
RUN python -c "import service.server, isochron_client.cli, isochron.v1.isochron_pb2_grpc"
USER 10001
# gRPC (TrajectoryService, health, reflection) and Prometheus /metrics.
EXPOSE 50051 9090
# SIGTERM: health goes NOT_SERVING, in-flight RPCs get ISOCHRON_GRACE = 8 s to finish, which
# is shorter than `docker stop`'s 10 s and Kubernetes' 30 s.
STOPSIGNAL SIGTERM
# The standard grpc.health.v1 check against 127.0.0.1:$ISOCHRON_PORT (no Go binary needed).
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-m", "isochron_client.healthcheck", "--timeout", "4"]
ENTRYPOINT ["python", "-m", "service.server"]
