"""Fixtures of the browser tests: Chromium, one per test module (launching it costs seconds).

Not one per session: Playwright's sync API keeps an asyncio loop running in the main thread
while it is open, and the gateway tests' ``asyncio.run`` cannot start beside it.
"""
from __future__ import annotations

import pytest

from tests.web.browser_helpers import CHROMIUM_ARGS, chromium


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium (``browser_helpers.CHROMIUM_ARGS``), for the module's pages."""
    with chromium("the browser tests run in a real browser (Debian package chromium)", CHROMIUM_ARGS) as b:
        yield b
