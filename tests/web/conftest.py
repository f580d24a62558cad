"""Fixtures of the browser tests: one Chromium for the whole run (launching it costs seconds);
each test module opens its own contexts and pages in it."""
from __future__ import annotations

import pytest

from tests.web.browser_helpers import CHROMIUM_ARGS, chromium


@pytest.fixture(scope="session")
def browser():
    """Debian's chromium, launched once (``browser_helpers.CHROMIUM_ARGS``)."""
    with chromium("the browser tests run in a real browser (Debian package chromium)", CHROMIUM_ARGS) as b:
        yield b
