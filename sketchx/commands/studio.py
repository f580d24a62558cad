"""``sketchx studio``: the sketching studio -- the posing server plus its page, in one process.

The same server as ``sketchx serve`` (same options, same ready line) with the studio gateway
on ``--http`` (default ``127.0.0.1:8765``): open the printed URL in a browser and draw. The
gateway is a client of the server's own ZeroMQ sockets, so every stroke made on the page is
recorded and published like any other source's (``docs/studio.md``).

Two studios at once: without ``--bind`` (or ``--events-bind``, ...), the studio binds the
server's default ports (``tcp://127.0.0.1:5570``..5572) when they are free and free ports
(``tcp://127.0.0.1:*``) when another server holds them, saying so on stderr; the ports it
bound are in its ready line (``endpoints``), as ever.

``--server ENDPOINT_OR_READY_FILE`` runs the gateway alone, as a client of a server that is
already running (another process or host); ``--server-key`` / ``--client-key`` are its CURVE
keys when that server uses CURVE (the same options as ``sketchx watch``).
"""
from __future__ import annotations

from . import serve
from .keys import add_client_key_options, client_keys

NAME = "studio"
HELP = "the sketching studio: the posing server and its web page (open the URL and draw)"
DESCRIPTION = __doc__.split("\n\n")[0] + " See docs/studio.md."

#: ``sketchx serve`` options that belong to the server, not to a gateway in front of one.
_SERVER_ONLY = ("character", "follow", "bind", "events_bind", "commands_bind", "poses_bind", "record",
                "library", "allow_load", "allow_record", "curve_secret", "curve_clients")


def add_arguments(p) -> None:
    from service.web.gateway import DEFAULT_HTTP_PORT
    serve.add_arguments(p)
    p.add_argument("--server", metavar="ENDPOINT_OR_READY_FILE",
                   help="serve the page for a server that is already running (its base endpoint, or "
                        "the ready file 'sketchx serve --ready-file' wrote) instead of starting one")
    p.add_argument("--timeout", type=float, default=5.0, metavar="SECONDS",
                   help="with --server: seconds to wait for the server's reply to a request (default 5)")
    add_client_key_options(p)   # with --server: that server's CURVE key and this client's
    p.set_defaults(http=f"127.0.0.1:{DEFAULT_HTTP_PORT}")


def run(args) -> int:
    from sketchx.errors import CliError
    if args.server is None:
        if args.server_key or args.client_key:
            raise CliError("--server-key/--client-key go with --server (the studio's own server "
                           "authorises its gateway itself)")
        _free_ports_when_taken(args)
        return serve.run(args)
    given = [f"--{k.replace('_', '-')}" for k in _SERVER_ONLY if getattr(args, k, None)]
    if given:
        raise CliError(f"{given[0]} is an option of the server; with --server the studio is a client "
                       "of a server that is already running")
    return _gateway_only(args)


def _free_ports_when_taken(args) -> None:
    """No bind option given and a default port held by another process (another studio or
    server): bind free ports instead (``tcp://127.0.0.1:*``)."""
    import socket
    import sys
    from urllib.parse import urlsplit

    from service.server import DEFAULT_BASE, Endpoints
    if args.bind or args.events_bind or args.commands_bind or args.poses_bind:
        return
    defaults = Endpoints.from_base(DEFAULT_BASE)
    taken = []
    for ep in [*defaults.events, *defaults.commands, *defaults.poses]:
        u = urlsplit(ep)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as ZeroMQ binds
            try:
                s.bind((u.hostname, u.port))
            except OSError:
                taken.append(ep)
    if taken:
        args.bind = ["tcp://127.0.0.1:*"]
        print(f"sketchx studio: {', '.join(taken)} {'is' if len(taken) == 1 else 'are'} taken (another studio "
              "or server?): binding free ports instead (the ready line names them)", file=sys.stderr, flush=True)


def _gateway_only(args) -> int:
    """The gateway alone, in front of the server at ``--server``, until SIGINT/SIGTERM."""
    import json
    import logging
    import signal
    import sys
    import threading

    from service.client import Client, ServiceError, endpoints_of
    from service.web.gateway import Gateway
    from sketchx.errors import CliError

    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.INFO), stream=sys.stderr,
                        format="sketchx studio: %(levelname)s %(message)s")
    eps = endpoints_of(args.server)
    keys = client_keys(args)
    http = serve.http_address(args)
    with Client(eps, timeout=args.timeout, curve=keys) as c:
        try:           # a wrong endpoint or an unauthorised key: one clear line, not a page that never works
            characters = list(c.status()["characters"])
        except (TimeoutError, ServiceError) as e:
            raise CliError(f"the posing server at {eps.commands[0]} does not answer: {e}") from None
    gateway = Gateway(eps, *http, timeout=args.timeout, curve=keys)
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *a: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        url = gateway.start()
        ready = {"ready": True, "http": url, "server": eps.to_map(), "characters": characters,
                 "curve": keys is not None}
        line = json.dumps(ready)
        if args.ready_file:
            with open(args.ready_file, "w") as f:
                f.write(line + "\n")
        print(f"sketchx studio: open {url} and draw", file=sys.stderr, flush=True)
        print(line, flush=True)
        while not stop.wait(0.2):
            pass
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        gateway.stop()
    return 0
