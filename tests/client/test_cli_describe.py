"""``isochron describe FILE.urdf`` against the real server (typer's CliRunner, in process).

Oracles: the joint records the URDF file was written from (tests/robot_shapes.py), the
mesh names added to the file, and the server's own DescribeRobot answer through the client.
"""

from __future__ import annotations

import robot_shapes as rs
from isochron_client.cli import app
from typer.testing import CliRunner

runner = CliRunner()


def test_describe_prints_joints_mimic_relations_chains_and_warnings(isochron_address, client,
                                                                     tmp_path):
    path = tmp_path / "arm7.urdf"
    text = rs.decorate(rs.urdf(rs.ARM7_GRIPPER, "arm7"))
    path.write_text(text)
    result = runner.invoke(app, ["describe", str(path), "--held", "finger_joint1=0.02",
                                 "--address", isochron_address], terminal_width=200)
    assert result.exit_code == 0, result.output
    out = result.stdout
    for j in rs.ARM7_GRIPPER:
        if j.type != "fixed":
            assert j.name in out
    assert "finger_joint1 × 1 + 0" in out  # the mimic relation of finger_joint2
    assert "planning joints: " + ", ".join(rs.ARM7_JOINTS) in out
    assert "finger_joint1 = 0.02" in out and "finger_joint2 = 0.02 (follows finger_joint1)" in out
    assert "tool frame: hand_tcp" in out
    assert rs.MESH_FILES[0] in out and "<transmission>" in out
    described = client.describe(text, held_positions={"finger_joint1": 0.02})
    for w in described.warnings:
        assert w[:60] in out.replace("\n", " ") or w[:30] in out


def test_describe_a_builtin_and_a_bad_file(isochron_address, tmp_path):
    result = runner.invoke(app, ["describe", "--robot", "scara", "--address", isochron_address],
                           terminal_width=200)
    assert result.exit_code == 0, result.output
    assert "task axes: x y z rz" in result.stdout
    bad = tmp_path / "bad.urdf"
    bad.write_text(rs.urdf(rs.ARM7_GRIPPER).replace('<mimic joint="finger_joint1"',
                                                     '<mimic joint="ghost"'))
    result = runner.invoke(app, ["describe", str(bad), "--address", isochron_address])
    assert result.exit_code == 1
    assert "ghost" in result.output and "MALFORMED_URDF" in result.output
    result = runner.invoke(app, ["describe", "--address", isochron_address])
    assert result.exit_code == 2
