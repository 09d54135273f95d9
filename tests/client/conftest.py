"""Client-test fixtures on top of the shared real-server fixture (``isochron_address``)."""

from __future__ import annotations

import pytest
from isochron_client import IsochronClient


@pytest.fixture(scope="session")
def client(isochron_address):
    with IsochronClient(isochron_address, timeout=60.0) as c:
        yield c
