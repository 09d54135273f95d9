"""The runnable examples/*.py scripts work against the real server (joint-space ones; the
Cartesian one, 03_lecture_line.py, takes the server several seconds and is exercised through
its YAML file by the CLI tests instead).

Oracle: the scripts' own end-of-motion check printed against the request's goal (the goal is
in the request file, not computed by the client).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from client_helpers import EXAMPLES


def _run(script: str, address: str, *args: str) -> str:
    env = dict(os.environ, ISOCHRON_ADDRESS=address)
    done = subprocess.run([sys.executable, str(EXAMPLES / script), *args], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def test_plan_from_yaml_script_lists_every_method(isochron_address, client):
    out = _run("01_plan_from_yaml.py", isochron_address)
    for m in client.methods():
        if not m.on_request:  # the default plan: every method but those run on request
            assert re.search(rf"^{re.escape(m.name)}\s", out, re.M), m.name


def test_point_to_point_script_reaches_the_goal_for_each_motion_type(isochron_address):
    out = _run("02_point_to_point_numpy.py", isochron_address)
    for motion in ("axis_by_axis", "simultaneous", "coordinated"):
        assert f"{motion}:" in out
    errors = [float(x) for x in re.findall(r"end error (\S+) rad", out)]
    assert errors and max(errors) < 1e-9


@pytest.mark.parametrize("period", ["0.004", "0.002"])
def test_stream_script_ends_exactly_on_the_goal(isochron_address, period):
    out = _run("04_stream_to_controller.py", isochron_address, "--method", "linear",
               "--period", period)
    total = int(re.search(r"(\d+) setpoints over", out).group(1))
    sent = int(re.search(r"sent (\d+) setpoints", out).group(1))
    assert sent == total
    assert float(re.search(r"(\S+) rad from the goal", out).group(1)) < 1e-9
