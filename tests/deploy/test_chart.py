"""The Helm chart deploy/helm/isochron, rendered by the real ``helm template`` and parsed with
PyYAML.

Oracles: the server's own configuration parser (:func:`service.config.from_args` reading the
rendered environment must give exactly the values that were set, for every field of
:class:`service.config.ServerConfig`), the Kubernetes object model (selectors must match the pod
labels, named ports must exist, the probe must hit the gRPC port), the Dockerfile's user, and
arithmetic on the rendered numbers (the termination grace covers preStop + drain + grace).
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from service import config as config_mod
from service.config import ServerConfig

ROOT = Path(__file__).resolve().parents[2]
CHART = ROOT / "deploy" / "helm" / "isochron"


def _helm() -> str | None:
    local = ROOT / ".tools" / "bin" / "helm"
    return str(local) if local.exists() else shutil.which("helm")


HELM = _helm()
pytestmark = pytest.mark.skipif(HELM is None, reason="helm not installed (make test installs it)")


def render(tmp_path: Path, values: dict | None = None, *, release: str = "cell") -> dict:
    """``helm template`` with ``values`` (a values file); returns {(kind, name): manifest}."""
    cmd = [HELM, "template", release, str(CHART), "--namespace", "robots"]
    if values is not None:
        f = tmp_path / "values.yaml"
        f.write_text(yaml.safe_dump(values))
        cmd += ["-f", str(f)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    docs = [d for d in yaml.safe_load_all(out.stdout) if d]
    objects = {(d["kind"], d["metadata"]["name"]): d for d in docs}
    assert len(objects) == len(docs), "two objects of one kind share a name"
    return objects


def render_fails(tmp_path: Path, values: dict) -> str:
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(values))
    out = subprocess.run([HELM, "template", "cell", str(CHART), "-f", str(f)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode != 0, "helm rendered values that must be refused"
    return out.stderr


def one(objects: dict, kind: str) -> dict:
    found = [o for (k, _), o in objects.items() if k == kind]
    assert len(found) == 1, f"{len(found)} objects of kind {kind}"
    return found[0]


def container(deployment: dict) -> dict:
    (c,) = deployment["spec"]["template"]["spec"]["containers"]
    return c


def env_of(c: dict) -> dict[str, str]:
    return {e["name"]: e["value"] for e in c.get("env", []) if "value" in e}


def server_config(c: dict) -> ServerConfig:
    """What the server in this container would run with: its own parser on the rendered env
    and args (the image's ENTRYPOINT is ``python -m service.server``)."""
    return config_mod.from_args(c.get("args", []), environ=env_of(c))


def flag_key(field: str) -> str:
    """The values key of a ServerConfig field: camelCase of its flag (``grace_s`` -> grace)."""
    head, *rest = field.removesuffix("_s").split("_")
    return head + "".join(w.capitalize() for w in rest)


def cores(quantity: str) -> float:
    """A Kubernetes CPU quantity in cores."""
    return float(quantity[:-1]) / 1000 if quantity.endswith("m") else float(quantity)


def mebibytes(quantity: str) -> float:
    units = {"Ki": 1 / 1024, "Mi": 1.0, "Gi": 1024.0}
    m = re.fullmatch(r"([0-9.]+)(Ki|Mi|Gi)", quantity)
    assert m, quantity
    return float(m.group(1)) * units[m.group(2)]


# ------------------------------------------------------------------------------- defaults
@pytest.fixture(scope="module")
def default(tmp_path_factory):
    return render(tmp_path_factory.mktemp("default"))


def test_default_objects(default):
    kinds = sorted(k for k, _ in default)
    assert kinds == ["Deployment", "HorizontalPodAutoscaler", "PodDisruptionBudget",
                     "Service", "Service"]


def test_probes_are_native_grpc_on_the_health_service(default):
    c = container(one(default, "Deployment"))
    grpc_port = next(p["containerPort"] for p in c["ports"] if p["name"] == "grpc")
    assert grpc_port == server_config(c).port
    for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
        assert c[probe]["grpc"] == {"port": grpc_port, "service": ""}, probe
        assert c[probe]["timeoutSeconds"] >= 1
    # a liveness probe must not restart a pod that is merely busy: it tolerates a longer
    # outage than readiness, which only takes the pod out of rotation
    live, ready = c["livenessProbe"], c["readinessProbe"]
    assert (live["periodSeconds"] * live["failureThreshold"]
            > ready["periodSeconds"] * ready["failureThreshold"])


def test_security_context(default):
    pod = one(default, "Deployment")["spec"]["template"]["spec"]
    c = container(one(default, "Deployment"))
    sc = c["securityContext"]
    assert sc["readOnlyRootFilesystem"] is True
    assert sc["allowPrivilegeEscalation"] is False
    assert sc["privileged"] is False
    assert sc["capabilities"]["drop"] == ["ALL"]
    assert pod["securityContext"]["runAsNonRoot"] is True
    # the image's own user (Dockerfile USER), so the pod runs what the image was tested with
    user = re.search(r"^USER\s+(\d+)", (ROOT / "Dockerfile").read_text(), re.M).group(1)
    assert pod["securityContext"]["runAsUser"] == int(user)
    assert pod["automountServiceAccountToken"] is False
    # the only writable place is an emptyDir on /tmp, where MPLCONFIGDIR points
    mounts = {m["mountPath"]: m["name"] for m in c["volumeMounts"]}
    volumes = {v["name"]: v for v in pod["volumes"]}
    assert "emptyDir" in volumes[mounts["/tmp"]]
    assert env_of(c)["MPLCONFIGDIR"].startswith("/tmp/")


def test_termination_grace_covers_prestop_drain_and_grace(default):
    pod = one(default, "Deployment")["spec"]["template"]["spec"]
    c = container(one(default, "Deployment"))
    cfg = server_config(c)
    command = c["lifecycle"]["preStop"]["exec"]["command"]
    assert command[0] == "sleep"
    pre_stop = float(command[1])
    assert pre_stop > 0 and cfg.drain_delay_s > 0
    assert pod["terminationGracePeriodSeconds"] > pre_stop + cfg.drain_delay_s + cfg.grace_s


def test_prometheus_annotations_name_the_metrics_port(default):
    d = one(default, "Deployment")
    c = container(d)
    ann = d["spec"]["template"]["metadata"]["annotations"]
    metrics_port = next(p["containerPort"] for p in c["ports"] if p["name"] == "metrics")
    assert ann["prometheus.io/scrape"] == "true"
    assert int(ann["prometheus.io/port"]) == metrics_port == server_config(c).metrics_port
    assert ann["prometheus.io/path"] == "/metrics"


def test_resources_from_the_benchmark(default):
    """One solver worker is one core of solver work (bench/results/service.json: a worker
    per core plans well over one worker's throughput), so a pod requests one core per
    worker and may not be limited below it."""
    import json

    bench = json.loads((ROOT / "bench" / "results" / "service.json").read_text())
    assert bench["throughput"]["ratio_workers_per_core_over_1_worker"] > 1.3
    c = container(one(default, "Deployment"))
    res = c["resources"]
    workers = server_config(c).workers
    assert workers >= 1  # explicit: the server's default counts the node's cores
    assert cores(res["requests"]["cpu"]) == workers
    assert cores(res["limits"]["cpu"]) >= cores(res["requests"]["cpu"])
    assert mebibytes(res["limits"]["memory"]) >= mebibytes(res["requests"]["memory"]) >= 256


def test_services_select_the_pods(default):
    d = one(default, "Deployment")
    labels = d["spec"]["template"]["metadata"]["labels"]
    assert d["spec"]["selector"]["matchLabels"].items() <= labels.items()
    port_names = {p["name"] for p in container(d)["ports"]}
    services = {name: o for (kind, name), o in default.items() if kind == "Service"}
    assert set(services) == {"cell-isochron", "cell-isochron-headless"}
    regular, headless = services["cell-isochron"], services["cell-isochron-headless"]
    assert regular["spec"]["type"] == "ClusterIP" and "clusterIP" not in regular["spec"]
    assert headless["spec"]["clusterIP"] == "None"
    assert headless["spec"]["publishNotReadyAddresses"] is False
    for svc in services.values():
        assert svc["spec"]["selector"].items() <= labels.items()
        grpc_port = next(p for p in svc["spec"]["ports"] if p["name"] == "grpc")
        assert grpc_port["targetPort"] in port_names
        assert grpc_port["appProtocol"] == "kubernetes.io/h2c"


def test_hpa_and_pdb(default):
    d = one(default, "Deployment")
    labels = d["spec"]["template"]["metadata"]["labels"]
    hpa = one(default, "HorizontalPodAutoscaler")
    assert hpa["spec"]["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment",
                                             "name": d["metadata"]["name"]}
    (metric,) = hpa["spec"]["metrics"]
    assert metric["resource"]["name"] == "cpu"
    assert 0 < metric["resource"]["target"]["averageUtilization"] <= 100
    assert 1 < hpa["spec"]["minReplicas"] <= hpa["spec"]["maxReplicas"]
    assert "replicas" not in d["spec"], "the HPA owns the replica count"
    pdb = one(default, "PodDisruptionBudget")
    assert pdb["spec"]["selector"]["matchLabels"].items() <= labels.items()
    # a voluntary eviction may never take every replica the HPA keeps at least
    assert pdb["spec"]["maxUnavailable"] < hpa["spec"]["minReplicas"]


def test_values_keys_are_server_flags():
    values = yaml.safe_load((CHART / "values.yaml").read_text())
    known = {flag_key(f.name) for f in dataclasses.fields(ServerConfig)}
    assert set(values["server"]) <= known, set(values["server"]) - known


# ------------------------------------------------------------------------------ non-default
def non_default(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value * 3 + 7
    if isinstance(value, float):
        return value * 2.5 + 0.25
    return {"INFO": "DEBUG", "[::]": "0.0.0.0"}.get(value, value + "x")


def test_every_server_flag_is_settable(tmp_path):
    base = ServerConfig()
    want = {f.name: non_default(getattr(base, f.name)) for f in dataclasses.fields(base)}
    want.update(port=50061, metrics_port=9191)  # valid ports
    values = {"server": {flag_key(k): v for k, v in want.items()}}
    objects = render(tmp_path, values)
    c = container(one(objects, "Deployment"))
    assert dataclasses.asdict(server_config(c)) == want
    # the ports follow the server's
    ports = {p["name"]: p["containerPort"] for p in c["ports"]}
    assert ports == {"grpc": want["port"], "metrics": want["metrics_port"]}
    assert c["readinessProbe"]["grpc"]["port"] == want["port"]
    ann = one(objects, "Deployment")["spec"]["template"]["metadata"]["annotations"]
    assert ann["prometheus.io/port"] == str(want["metrics_port"])
    # a process is a core: the CPU request is the user's to size, and the grace grows
    pod = one(objects, "Deployment")["spec"]["template"]["spec"]
    pre_stop = float(c["lifecycle"]["preStop"]["exec"]["command"][1])
    assert pod["terminationGracePeriodSeconds"] > (pre_stop + want["drain_delay_s"]
                                                   + want["grace_s"])


def test_extra_args_override_env(tmp_path):
    objects = render(tmp_path, {"extraArgs": ["--workers", "3"],
                                "extraEnv": [{"name": "ISOCHRON_MAX_JOINTS", "value": "12"}]})
    cfg = server_config(container(one(objects, "Deployment")))
    assert (cfg.workers, cfg.max_joints) == (3, 12)


def test_other_shapes(tmp_path):
    objects = render(tmp_path, {
        "autoscaling": {"enabled": False}, "replicaCount": 5,
        "podDisruptionBudget": {"minAvailable": 3},
        "service": {"headless": {"enabled": False}},
        "server": {"metricsPort": 0},
        "image": {"repository": "registry.example/isochron", "tag": "1.2.3"},
        "fullnameOverride": "planner",
    }, release="other")
    assert sorted(objects) == [("Deployment", "planner"), ("PodDisruptionBudget", "planner"),
                               ("Service", "planner")]
    d = objects[("Deployment", "planner")]
    c = container(d)
    assert d["spec"]["replicas"] == 5
    assert c["image"] == "registry.example/isochron:1.2.3"
    assert server_config(c).metrics_port == 0
    assert [p["name"] for p in c["ports"]] == ["grpc"]
    assert "prometheus.io/scrape" not in (d["spec"]["template"]["metadata"]
                                          .get("annotations") or {})
    assert [p["name"] for p in objects[("Service", "planner")]["spec"]["ports"]] == ["grpc"]
    pdb = objects[("PodDisruptionBudget", "planner")]["spec"]
    assert pdb["minAvailable"] == 3 and "maxUnavailable" not in pdb


def test_too_short_termination_grace_is_refused(tmp_path):
    err = render_fails(tmp_path, {"terminationGracePeriodSeconds": 12,
                                  "server": {"grace": 8, "drainDelay": 2},
                                  "preStopSleepSeconds": 5})
    assert "terminationGracePeriodSeconds=12" in err
    ok = render(tmp_path, {"terminationGracePeriodSeconds": 16,
                           "server": {"grace": 8, "drainDelay": 2}, "preStopSleepSeconds": 5})
    assert one(ok, "Deployment")["spec"]["template"]["spec"][
        "terminationGracePeriodSeconds"] == 16


def test_helm_lint_strict():
    out = subprocess.run([HELM, "lint", "--strict", str(CHART)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr


def test_shipped_nginx_config_is_valid(tmp_path):
    """deploy/nginx/isochron.conf as shipped, included in a minimal main configuration, passes
    ``nginx -t``."""
    from bench.bench_deploy import NGINX_CONF, tool

    nginx = tool("nginx")
    if nginx is None:
        pytest.skip("nginx not installed (make deploy-tools installs it)")
    site = NGINX_CONF.read_text().replace("/var/log/nginx/isochron.log",
                                          str(tmp_path / "access.log"))
    (tmp_path / "isochron.conf").write_text(site)
    main = tmp_path / "nginx.conf"
    main.write_text(f"pid {tmp_path}/nginx.pid;\nerror_log {tmp_path}/error.log;\n"
                    f"events {{}}\nhttp {{ include {tmp_path}/isochron.conf; }}\n")
    out = subprocess.run([nginx, "-t", "-p", str(tmp_path), "-c", str(main)],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert "grpc_pass grpc://isochron;" in site and "listen 50051 http2;" in site
