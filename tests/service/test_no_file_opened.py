"""The server opens no file on behalf of a request (URDF meshes, ./ipopt.opt, anything).

Oracles: a Python audit hook (``sys.addaudithook``: every ``open`` / ``os.listdir`` /
``os.scandir`` of the interpreter, from any thread) around requests served in-process, and
``strace`` on a server process for what C and C++ libraries (Pinocchio, IPOPT through
casadi) open. The requests: a decorated URDF naming meshes by package://, relative and file://
paths, Cartesian and joint motion, TOPPRA with its IPOPT certificate forced on, Sample and
DescribeRobot. Each set runs once to load lazily imported modules, then again under watch.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from isochron.v1 import isochron_pb2 as pb
from svc_helpers import dur

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
_WATCH = {"on": False, "events": []}
_LOCK = threading.Lock()
_HOOKED = [False]


def _hook(event, args):
    if _WATCH["on"] and event in ("open", "os.listdir", "os.scandir", "glob.glob"):
        with _LOCK:
            _WATCH["events"].append((event, args[0] if args else None))


def _requests(stub):
    from test_robot_descriptions_service import cartesian_request, joint_request

    req, _, _ = cartesian_request("arm7_gripper", methods=("cubic_spline", "toppra"))
    req.method_options["toppra"].values["certificate"] = 2
    stub.Plan(req, timeout=300)
    j = joint_request("continuous_wrist", methods=("toppra", "trapezoid"))
    j.method_options["toppra"].values["certificate"] = 2
    stub.Plan(j, timeout=300)
    list(stub.Sample(pb.SampleRequest(plan=j, method="trapezoid", sample_period=dur(0.01)),
                     timeout=300))
    if hasattr(stub, "DescribeRobot"):
        stub.DescribeRobot(pb.DescribeRobotRequest(robot=req.robot), timeout=60)


def test_audit_hook_sees_no_open_while_requests_are_served(isochron_stub):
    if not _HOOKED[0]:  # audit hooks cannot be removed: this one only records when asked
        sys.addaudithook(_hook)
        _HOOKED[0] = True
    _requests(isochron_stub)  # warm: lazy imports open module files once
    _WATCH["events"].clear()
    _WATCH["on"] = True
    try:
        _requests(isochron_stub)
    finally:
        _WATCH["on"] = False
    assert _WATCH["events"] == []


_SCRIPT = """
import sys
sys.path[:0] = {paths!r}
import grpc
from isochron.v1 import isochron_pb2_grpc as pbg
from service.config import ServerConfig
from service.server import create_server
from test_no_file_opened import _requests



def main():  # guarded: the solver workers are spawned and import this module again
    server, port = create_server("127.0.0.1:0", ServerConfig())
    stub = pbg.TrajectoryServiceStub(grpc.insecure_channel(f"127.0.0.1:{{port}}"))
    _requests(stub)
    for marker in ("/isochron-trace-begin", None, "/isochron-trace-end"):
        if marker is None:
            _requests(stub)
            continue
        try:
            open(marker)
        except OSError:
            pass
    server.stop(0).wait(30)


if __name__ == "__main__":
    main()
"""


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
def test_strace_sees_no_file_opened_by_a_serving_process(tmp_path):
    script = tmp_path / "serve.py"
    script.write_text(_SCRIPT.format(paths=[str(ROOT), str(ROOT / "tests"), str(HERE)]))
    log = tmp_path / "trace.txt"
    run = subprocess.run(["strace", "-f", "-qq", "-e", "trace=%file", "-o", str(log),
                          sys.executable, str(script)], capture_output=True, text=True,
                         timeout=600, cwd=tmp_path)
    if run.returncode != 0 and "ptrace" in run.stderr:
        pytest.skip(f"strace cannot trace here: {run.stderr.strip()[:200]}")
    assert run.returncode == 0, run.stderr[-2000:]
    lines = log.read_text().splitlines()
    begin = next(i for i, ln in enumerate(lines) if "/isochron-trace-begin" in ln)
    end = next(i for i, ln in enumerate(lines) if "/isochron-trace-end" in ln)
    assert begin < end
    watched = lines[begin + 1:end]
    # kernel pseudo-files the C library reads for itself (glibc's malloc reads
    # /proc/sys/vm/overcommit_memory for a new thread arena) are not files
    opened = [ln for ln in watched if ("open(" in ln or "openat(" in ln or "openat2(" in ln)
              and '"/proc/' not in ln and '"/sys/' not in ln]
    assert opened == [], opened[:10]
    # and at no time (warm-up included) a file a URDF names or a relative path
    everything = "\n".join(lines)
    for name in ("ipopt.opt", "acme_description", "meshes/collision", "/nonexistent/isochron",
                 "textures/t.png"):
        assert name not in everything, name
    relative = [ln for ln in lines if 'AT_FDCWD, "' in ln and 'AT_FDCWD, "/' not in ln
                and ("open" in ln)]
    assert relative == [], relative[:5]
