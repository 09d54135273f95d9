# Isochron: `make run` starts the service, `make test` runs the whole suite (linters and the
# container smoke test included). Both set everything up on first use.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
TOOLS := $(CURDIR)/.tools
BUF := $(TOOLS)/node_modules/.bin/buf
GEN := gen/python/isochron/v1/isochron_pb2.py
export PATH := $(TOOLS)/bin:$(PATH)

.PHONY: setup run test pytest lint docker-smoke bench fmt clean cpp cpp-deps cpp-test deploy-tools

$(VENV)/.deps: requirements.txt requirements-dev.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q --disable-pip-version-check -U pip
	$(VENV)/bin/pip install -q --disable-pip-version-check -r requirements-dev.txt
	touch $@

$(GEN): proto/isochron/v1/isochron.proto $(VENV)/.deps
	mkdir -p gen/python
	$(PY) -m grpc_tools.protoc -I proto --python_out=gen/python --pyi_out=gen/python \
	  --grpc_python_out=gen/python proto/isochron/v1/isochron.proto

# The editable install maps the generated package too, so it comes after the stubs.
$(VENV)/.installed: $(GEN) pyproject.toml
	$(VENV)/bin/pip install -q --disable-pip-version-check --no-deps -e .
	touch $@

# Real gRPC clients the tests drive the server with (grpcurl, grpc-health-probe) and buf.
$(TOOLS)/.installed:
	mkdir -p $(TOOLS)/bin
	GOBIN=$(TOOLS)/bin go install github.com/fullstorydev/grpcurl/cmd/grpcurl@v1.9.3
	GOBIN=$(TOOLS)/bin go install github.com/grpc-ecosystem/grpc-health-probe@v0.4.63
	npm install --silent --no-audit --no-fund --prefix $(TOOLS) @bufbuild/buf@1.75.0
	touch $@

# The Helm chart's linter and renderer, the load generator and the L7 balancer of the
# multi-replica test (tests/deploy, bench/bench_deploy.py).
$(TOOLS)/bin/helm:
	mkdir -p $(TOOLS)/bin
	GOBIN=$(TOOLS)/bin go install helm.sh/helm/v4/cmd/helm@v4.3.2
$(TOOLS)/bin/ghz:
	mkdir -p $(TOOLS)/bin
	GOBIN=$(TOOLS)/bin go install github.com/bojand/ghz/cmd/ghz@v0.120.0
deploy-tools: $(TOOLS)/bin/helm $(TOOLS)/bin/ghz
	@command -v nginx >/dev/null || command -v /usr/sbin/nginx >/dev/null || \
	  { apt-get update -qq && RUNLEVEL=1 apt-get install -y -qq --no-install-recommends nginx; }

setup: $(VENV)/.installed

run: setup
	$(PY) -m service.server $(ARGS)

lint: setup $(TOOLS)/.installed deploy-tools
	$(VENV)/bin/ruff check .
	cd proto && $(BUF) lint
	$(VENV)/bin/hadolint Dockerfile
	$(TOOLS)/bin/helm lint --strict deploy/helm/isochron

pytest: setup $(TOOLS)/.installed deploy-tools
	$(PY) -m pytest -q $(PYTEST_ARGS)

# On this project's registry-less CI, with-docker provides the daemon and a local base image;
# elsewhere a working `docker` is used directly (base image: python:3.11-slim-bookworm).
WITH_DOCKER ?= ../shared/tools/with-docker
docker-smoke: setup
	@if [ -x "$(WITH_DOCKER)" ]; then $(WITH_DOCKER) scripts/docker-smoke; \
	elif docker info >/dev/null 2>&1; then scripts/docker-smoke; \
	else echo "docker-smoke: needs Docker (or $(WITH_DOCKER))" >&2; exit 1; fi

test: lint pytest cpp-test docker-smoke

bench: setup
	$(PY) -m bench.run_all

fmt: setup
	$(VENV)/bin/ruff check --fix .

# The C++ client (clients/cpp): Debian's gRPC, protobuf and GoogleTest, installed where missing.
CPP_DEBS := cmake g++ pkg-config protobuf-compiler libprotobuf-dev protobuf-compiler-grpc \
  libgrpc++-dev libgtest-dev
CPP_BUILD := clients/cpp/build
SUDO := $(if $(filter 0,$(shell id -u)),,sudo)

cpp-deps:
	@missing=$$(for p in $(CPP_DEBS); do \
	  dpkg-query -W -f='$${Status}\n' "$$p" 2>/dev/null | grep -q 'ok installed' || echo "$$p"; \
	done); \
	if [ -n "$$missing" ]; then \
	  echo "apt-get install" $$missing; log=$$(mktemp); \
	  { $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install \
	    -y -qq --no-install-recommends $$missing; } >"$$log" 2>&1 || { cat "$$log"; exit 1; }; \
	  rm -f "$$log"; \
	fi

# The google/rpc protos (status, error details) come from the pinned googleapis-common-protos.
cpp: cpp-deps setup
	cmake -S clients/cpp -B $(CPP_BUILD) -DCMAKE_BUILD_TYPE=Release \
	  -DISOCHRON_GOOGLEAPIS_PROTOS="$$($(PY) -c 'import pathlib, google.rpc.status_pb2 as m; \
	    print(pathlib.Path(m.__file__).parents[2])')" >/dev/null
	cmake --build $(CPP_BUILD) -j2

cpp-test: cpp
	cd $(CPP_BUILD) && ctest --output-on-failure

clean:
	rm -rf $(VENV) gen $(TOOLS) $(CPP_BUILD)
