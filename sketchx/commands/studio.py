"""``sketchx studio``: the sketching studio -- the posing server plus its page, in one process.

The same server as ``sketchx serve`` (same options, same ready line) with the studio gateway
on ``--http`` (default ``127.0.0.1:8765``): open the printed URL in a browser and draw. The
gateway is a client of the server's own ZeroMQ sockets, so every stroke made on the page is
recorded and published like any other source's (``docs/studio.md``).
"""
from __future__ import annotations

from . import serve

NAME = "studio"
HELP = "the sketching studio: the posing server and its web page (open the URL and draw)"
DESCRIPTION = __doc__.split("\n\n")[0] + " See docs/studio.md."


def add_arguments(p) -> None:
    from service.web.gateway import DEFAULT_HTTP_PORT
    serve.add_arguments(p)
    p.set_defaults(http=f"127.0.0.1:{DEFAULT_HTTP_PORT}")


def run(args) -> int:
    return serve.run(args)
