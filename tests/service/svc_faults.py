"""Faults the lifecycle tests inject into a server process they start themselves."""

from __future__ import annotations

import os


def worker_that_cannot_start(*_args) -> None:
    """Stands in for ``service.workers._worker_main``: exits before reporting ready."""
    os._exit(5)
