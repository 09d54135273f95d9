"""Helpers of the client tests: the example files, planned once per session through the CLI.

Cartesian examples take the server seconds (IK on a dense path, a knot search per method), so
each example is planned ONCE: by ``isochron plan FILE`` run in process (typer's CliRunner),
with the client class wrapped so the :class:`PlanResult` the CLI received is kept as well.
The CLI tests then check the printed table, the library tests the result.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import grpc
import pytest
from isochron_client import IsochronClient, IsochronError, PlanResult, load_request
from isochron_client import cli as cli_module
from typer.testing import CliRunner

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.yaml"))

#: methods sampled for the Cartesian examples (their Sample re-solves the path each time)
CARTESIAN_SAMPLED = ("linear", "cubic_spline", "cubic_task_velocities")


@dataclass
class ExampleRun:
    path: Path
    exit_code: int
    stdout: str
    stderr: str
    plan: PlanResult | None
    error: IsochronError | None

    @property
    def cartesian(self) -> bool:
        return load_request(self.path).WhichOneof("motion") == "cartesian_waypoints"


_cache: dict[tuple[str, Path], ExampleRun] = {}


def run_example(address: str, path: Path) -> ExampleRun:
    """``isochron plan PATH --address ADDRESS``, once per session, with its PlanResult."""
    key = (address, path)
    if key not in _cache:
        seen: dict[str, object] = {}

        class Recording(IsochronClient):
            def plan(self, *args, **kwargs):
                try:
                    seen["plan"] = super().plan(*args, **kwargs)
                except IsochronError as exc:
                    seen["error"] = exc
                    raise
                return seen["plan"]

        original = cli_module.IsochronClient
        cli_module.IsochronClient = Recording
        try:
            result = CliRunner().invoke(cli_module.app, ["plan", str(path), "--address", address])
        finally:
            cli_module.IsochronClient = original
        _cache[key] = ExampleRun(path, result.exit_code, result.stdout, result.stderr,
                                 seen.get("plan"), seen.get("error"))
    return _cache[key]


def planned_or_skip(address: str, path: Path) -> ExampleRun:
    """:func:`run_example`, skipping (with the server's reason) when this build lacks a feature
    the file needs."""
    run = run_example(address, path)
    if run.error is not None and run.error.code == grpc.StatusCode.UNIMPLEMENTED:
        pytest.skip(f"{path.name}: {run.error.message}")
    assert run.exit_code == 0, run.stdout + run.stderr
    assert run.plan is not None
    return run
