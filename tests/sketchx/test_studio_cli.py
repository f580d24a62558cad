"""``sketchx serve --http`` and ``sketchx studio``: the ready line names the page; the page and
its API answer; a bad --http is one clear error."""
from __future__ import annotations

import json
import sys
import urllib.request

from service.client import LocalServer
from sketchx.cli import main


def _get_json(url):
    with urllib.request.urlopen(url, timeout=20) as r:
        return json.loads(r.read())


def test_serve_http_ready_line_and_page():
    with LocalServer("--character", "default", "--http", "127.0.0.1:0") as server:
        url = server.ready["http"]
        assert url.startswith("http://127.0.0.1:") and url.endswith("/") and not url.endswith(":0/")
        assert _get_json(url + "api/session")["characters"] == ["default"]
        with urllib.request.urlopen(url, timeout=20) as r:
            assert r.status == 200 and r.headers["Content-Type"].startswith("text/html")
    assert f"sketchx serve: open {url} and draw" in server.log()


def test_studio_subprocess_serves_the_page():
    cmd = [sys.executable, "-m", "sketchx.cli", "studio"]
    with LocalServer("--character", "twin=default", "--http", "127.0.0.1:0", command=cmd) as server:
        url = server.ready["http"]
        assert _get_json(url + "api/session")["characters"] == ["twin"]
        assert len(_get_json(url + "api/character/twin")["joints"]) == 29
    assert f"sketchx studio: open {url} and draw" in server.log()


def test_bad_http_is_one_clear_error(capsys):
    assert main(["serve", "--bind", "tcp://127.0.0.1:*", "--http", "localhost:web"]) == 2
    err = capsys.readouterr().err
    assert "--http 'localhost:web'" in err and err.count("\n") == 1


def test_http_beyond_loopback_needs_insecure(capsys):
    """The page has no authentication: like a ZeroMQ socket without keys, it is served beyond
    loopback only with --insecure."""
    assert main(["serve", "--bind", "tcp://127.0.0.1:*", "--http", "0.0.0.0:0"]) == 2
    err = capsys.readouterr().err
    assert "--http 0.0.0.0:0: not a loopback address" in err and "--insecure" in err and err.count("\n") == 1
