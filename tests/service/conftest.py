"""Fixtures of the server tests: ``client`` talks to the module's ``server`` fixture."""
from __future__ import annotations

import pytest


@pytest.fixture
def client(server):
    """A Client of the module's ``server`` (a LocalServer), closed after the test."""
    c = server.client(timeout=10.0)
    yield c
    c.close()
