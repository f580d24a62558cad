"""Same-origin only, in a real browser (Debian's chromium via Playwright): a web site open in
the same browser cannot use the studio -- its fetches, images and WebSockets aimed at the
studio are refused before any work is done -- and a DNS name that resolves to the studio
(``--host-resolver-rules``, as DNS rebinding does) gets 403 for every request."""
from __future__ import annotations

import http.server
import threading

import pytest


pytest.importorskip("playwright.sync_api", reason="PyPI playwright missing: pip install -e '.[test]'")

EVIL = """<!doctype html><html><body><script>
window.result = (async () => {
  const studio = STUDIO, r = {};
  try { const a = await fetch(studio + "api/session"); r.cors = "read " + a.status; }
  catch (e) { r.cors = "blocked"; }
  try { await fetch(studio + "api/export.glb?character=default", {mode: "no-cors"}); r.nocors = "sent"; }
  catch (e) { r.nocors = "failed"; }
  r.img = await new Promise((ok) => { const i = new Image(); i.onload = () => ok("loaded");
    i.onerror = () => ok("error"); i.src = studio + "api/animation/default?fps=30"; });
  r.ws = await new Promise((ok) => { const w = new WebSocket(studio.replace("http", "ws") + "ws");
    w.onopen = () => ok("open"); w.onclose = (e) => ok("closed " + e.code); });
  return r;
})();
</script></body></html>"""


@pytest.fixture(scope="module")
def studio():
    from service.client import LocalServer
    from service.web.gateway import Gateway
    with LocalServer("--character", "default") as server:
        with server.client(timeout=10) as c:
            c.command("set_key", time=0.0)
            c.command("set_key", time=2.0)
        gw = Gateway(server.endpoints, port=0)
        url = gw.start()
        try:
            yield gw, url
        finally:
            gw.stop()


def _evil_site(studio_url: str):
    body = EVIL.replace("STUDIO", repr(studio_url)).encode()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *a):
            pass
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


def test_another_web_site_cannot_use_the_studio(studio, browser):
    gw, url = studio
    evil = _evil_site(url)
    try:
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{evil.server_address[1]}/")
        r = page.evaluate("window.result")
        page.close()
    finally:
        evil.shutdown()
    assert r["cors"] == "blocked" and r["img"] == "error" and r["ws"] == "closed 1006", r
    assert gw.exports == 0 and not gw._pages           # no export begun, no page connected
    # the studio's own page, same browser: served
    page = browser.new_page()
    resp = page.goto(url + "api/session")
    assert resp.status == 200 and "default" in page.content()
    page.close()


def test_a_name_that_resolves_to_the_studio_is_refused(studio, browser):
    gw, url = studio
    port = gw.port
    page = browser.new_page()
    for path in ("", "api/session", "api/poses", "static/main.js"):
        resp = page.goto(f"http://evil.example:{port}/{path}")
        assert resp.status == 403, path
    assert page.goto(f"http://localhost:{port}/api/session").status == 200
    page.close()
