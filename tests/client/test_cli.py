"""The ``isochron`` command line against the real server (typer's CliRunner, in process).

Oracles: ListMethods (every method must have a row), ListRobots' names, the PNG file format
itself (signature and IHDR size, decoded by matplotlib), the Sample stream's announced total
for the CSV, the request's own bad value for the error output.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from client_helpers import EXAMPLE_FILES, EXAMPLES, planned_or_skip
from isochron_client import IsochronClient, load_request
from isochron_client.cli import app, format_use
from typer.testing import CliRunner

runner = CliRunner()


def _run(*args: str, address: str):
    return runner.invoke(app, [*args, "--address", address])


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_plan_prints_a_row_for_every_method(isochron_address, client, path):
    run = planned_or_skip(isochron_address, path)  # `isochron plan PATH`, once per session
    listed = [m.name for m in client.methods()]
    assert run.plan.methods, "the plan has no results"
    assert set(run.plan.methods) <= set(listed)
    table_rows = [line for line in run.stdout.splitlines() if line.startswith("│")]
    assert [row.split("│")[1].strip() for row in table_rows] == run.plan.methods
    for header in ("vel %", "acc %", "jerk %", "limits ok", "continuity", "path dev.",
                   "speed dev."):
        assert header in run.stdout
    if run.cartesian:  # every OK method reports its path and speed deviation
        for row, result in zip(table_rows, run.plan.results, strict=True):
            if result.ok and result.cartesian_deviation is not None:
                assert " mm / " in row.split("│")[10]
                assert " % (" in row.split("│")[11]


def test_plan_env_address_and_method_override(isochron_address, monkeypatch):
    monkeypatch.setenv("ISOCHRON_ADDRESS", isochron_address)
    result = runner.invoke(app, ["plan", str(EXAMPLES / "point_to_point.yaml"),
                                 "--methods", "linear"])
    assert result.exit_code == 0, result.output
    rows = [line for line in result.stdout.splitlines() if line.startswith("│")]
    assert [r.split("│")[1].strip() for r in rows] == ["linear"]
    # linear interpolation: the acceleration is an impulse at the ends -> shown as infinite
    assert "∞" in rows[0]


def test_plot_writes_a_png_of_the_requested_size(isochron_address, tmp_path):
    out = tmp_path / "plan.png"
    result = _run("plan", str(EXAMPLES / "ur5_joint.yaml"), "--plot", str(out),
                  "--plot-size", "900x700", address=isochron_address)
    assert result.exit_code == 0, result.output
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (900, 700)
    import matplotlib.image

    image = matplotlib.image.imread(out)
    assert image.shape[:2] == (700, 900)
    assert image[..., :3].std() > 0.01  # something was drawn


def test_sample_writes_every_streamed_point_as_csv(isochron_address, tmp_path):
    out = tmp_path / "q.csv"
    result = _run("sample", str(EXAMPLES / "ur5_joint.yaml"), "--method", "linear",
                  "--period", "0.002", "--out", str(out), "--chunk-size", "50",
                  address=isochron_address)
    assert result.exit_code == 0, result.output
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "time_s" and len(header) == 1 + 3 * 6
    with IsochronClient(isochron_address) as c:
        streamed = c.sample(load_request(EXAMPLES / "ur5_joint.yaml"), method="linear",
                            period=0.002)
    assert table.shape == (streamed.total_points, 1 + 3 * 6)
    assert table[0, 0] == 0.0
    assert table[-1, 0] == pytest.approx(streamed.result.duration, abs=1e-9)
    np.testing.assert_allclose(table[:, 1:7], streamed.positions, rtol=0, atol=1e-15)


def test_robots_lists_the_builtin_robots(isochron_address, client):
    result = _run("robots", address=isochron_address)
    assert result.exit_code == 0, result.output
    for name in ("planar_2dof", "scara", "ur5"):
        assert name in result.stdout
    for robot in client.robots():
        for joint in robot.joints:
            assert joint.name in result.stdout


def test_methods_lists_every_method(isochron_address, client):
    result = _run("methods", address=isochron_address)
    assert result.exit_code == 0, result.output
    for m in client.methods():
        assert m.name in result.stdout


def test_service_errors_print_reason_and_field_path(isochron_address, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("joint_waypoints:\n  joint_names: [a]\n  points:\n"
                   "    - positions: [0.0]\n    - positions: [.nan]\n"
                   "limits:\n  a: {max_velocity: 1.0, max_acceleration: 1.0}\n")
    result = _run("plan", str(bad), address=isochron_address)
    assert result.exit_code == 1
    assert "INVALID_ARGUMENT" in result.stderr
    assert "joint_waypoints.points[1].positions[0]" in result.stderr


def test_malformed_request_file_exits_2_naming_the_key(isochron_address, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: ur5\nmotion_typ: coordinated\n")
    result = _run("plan", str(bad), address=isochron_address)
    assert result.exit_code == 2
    assert "motion_typ" in result.stderr


def test_peak_use_formatting():
    assert format_use(float("inf")) == "∞"
    assert format_use(float("nan")) == "—"
    assert format_use(0.8754) == "87.5"


def test_long_sample_stream_with_progress_bar_arrives_complete(isochron_address, tmp_path):
    # > 20 000 samples: the progress bar path runs; the CSV holds every announced point.
    out = tmp_path / "long.csv"
    result = _run("sample", str(EXAMPLES / "point_to_point.yaml"), "--method", "linear",
                  "--period", "0.0001", "--out", str(out), address=isochron_address)
    assert result.exit_code == 0, result.output
    total = int(result.stdout.split(" samples")[0].split()[-1])
    assert total > 20_000
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape == (total, 1 + 3 * 2)


def test_strict_exits_3_when_a_method_breaks_a_limit(isochron_address):
    # linear interpolation always has an unbounded acceleration at the knots
    result = _run("plan", str(EXAMPLES / "point_to_point.yaml"), "--methods", "linear",
                  "--strict", address=isochron_address)
    assert result.exit_code == 3, result.output


def test_json_output_is_the_plan_response(isochron_address):
    from google.protobuf import json_format
    from isochron.v1 import isochron_pb2 as pb

    result = _run("plan", str(EXAMPLES / "point_to_point.yaml"), "--methods", "linear,ruckig",
                  "--json", address=isochron_address)
    assert result.exit_code == 0, result.output
    response = json_format.Parse(result.stdout, pb.PlanResponse())
    assert [r.method for r in response.results] == ["linear", "ruckig"]


def test_diagnostics_flag_prints_every_method_diagnostic(isochron_address, client):
    path = EXAMPLES / "ur5_joint.yaml"
    result = _run("plan", str(path), "--methods", "cubic_spline,ruckig", "-d",
                  address=isochron_address)
    assert result.exit_code == 0, result.output
    plan = client.plan(load_request(path), methods=["cubic_spline", "ruckig"])
    names = [n for r in plan for n in r.diagnostics] + list(plan.diagnostics)
    assert names
    for name in names:
        assert name in result.stdout


def test_plot_of_a_request_without_trajectories_is_a_clear_request_error(tmp_path):
    """``--plot`` with ``omit_trajectories: true`` would draw nothing: exit 2 naming the key,
    before any call (the address is a closed port: a call would fail with exit 1)."""
    spec = tmp_path / "omit.yaml"
    spec.write_text((EXAMPLES / "point_to_point.yaml").read_text()
                    + "\nomit_trajectories: true\n")
    out = tmp_path / "plan.png"
    result = _run("plan", str(spec), "--plot", str(out), address="127.0.0.1:1")
    assert result.exit_code == 2, result.output
    assert "omit_trajectories" in result.stderr and "--plot" in result.stderr
    assert not out.exists()


def test_plot_of_a_response_without_trajectories_says_so(isochron_address, tmp_path,
                                                        monkeypatch):
    """The library's plot_plan on an omit_trajectories answer writes a PNG that says why it
    has no curves, instead of failing (or claiming no method succeeded)."""
    import matplotlib.pyplot as plt
    from isochron_client.plot import plot_plan

    request = load_request(EXAMPLES / "point_to_point.yaml")
    request.omit_trajectories = True
    with IsochronClient(isochron_address, timeout=60.0) as c:
        plan = c.plan(request)
    assert any(r.ok for r in plan.results)
    assert all(r.trajectory is None for r in plan.results)
    texts = []
    real_savefig = plt.Figure.savefig

    def spy(fig, *args, **kwargs):
        texts.extend(t.get_text() for t in fig.texts)
        return real_savefig(fig, *args, **kwargs)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    path = plot_plan(plan, tmp_path / "omit.png", width_px=400, height_px=300)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any("omit_trajectories" in t for t in texts), texts
