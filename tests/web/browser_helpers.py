"""The one way the browser tests start Chromium: Debian's ``chromium`` through Playwright
(``executable_path``; no Playwright browser download), headless."""
from __future__ import annotations

import contextlib

import pytest

from tests.conftest import require_tools


#: Chromium's flags for every browser test: no sandbox (containers), WebGL on SwiftShader (no GPU),
#: and ``evil.example`` resolved to this machine (a second site for the same-origin tests).
CHROMIUM_ARGS = ("--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--host-resolver-rules=MAP evil.example 127.0.0.1")


@contextlib.contextmanager
def chromium(why: str, args=("--no-sandbox",)):
    """A launched browser (closed on exit); skipped with ``why`` where chromium is missing
    (failed in CI, :func:`tests.conftest.require_tools`)."""
    playwright_api = pytest.importorskip("playwright.sync_api",
                                         reason="PyPI playwright missing: pip install -e '.[test]'")
    path, = require_tools("chromium", why=why)
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=path, args=list(args))
        try:
            yield browser
        finally:
            browser.close()
