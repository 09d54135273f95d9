"""Helpers of the client tests: the example files and planning them against the server."""

from __future__ import annotations

from pathlib import Path

import grpc
import pytest
from isochron_client import IsochronClient, IsochronError, load_request

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.yaml"))


def plan_or_skip(client: IsochronClient, path: Path):
    """Plan an example file; skip (with the server's reason) when this build lacks a feature
    the file needs (e.g. Cartesian planning not wired in yet)."""
    try:
        return client.plan(load_request(path))
    except IsochronError as exc:
        if exc.code == grpc.StatusCode.UNIMPLEMENTED:
            pytest.skip(f"{path.name}: {exc.message}")
        raise
