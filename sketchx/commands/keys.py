"""``sketchx keys``: CurveZMQ key pairs for servers bound beyond loopback.

``sketchx keys server alice bob --dir keys/`` writes ``keys/server.key`` (public) and
``keys/server.key_secret`` (secret, mode 0600), and the same for each client name. The
server gets its secret file and a directory holding the clients' public ``.key`` files;
each client gets the server's public file and its own secret file (``docs/deployment.md``).
Existing files are never overwritten.
"""
from __future__ import annotations

NAME = "keys"
HELP = "make CurveZMQ key pairs (server and clients) for sketchx serve/watch/proxy"


def add_arguments(p) -> None:
    p.add_argument("names", nargs="+", metavar="NAME", help="one key pair per name (e.g. server alice)")
    p.add_argument("--dir", default=".", help="directory to write NAME.key and NAME.key_secret (default .)")


def add_client_key_options(p) -> None:
    """``--server-key`` / ``--client-key`` for commands that connect to a CURVE server."""
    p.add_argument("--server-key", metavar="FILE",
                   help="the server's public certificate (NAME.key), when it uses CURVE")
    p.add_argument("--client-key", metavar="FILE",
                   help="this client's secret certificate (NAME.key_secret), with --server-key")


def add_curve_server_options(p, what: str = "server") -> None:
    """``--curve-secret`` / ``--curve-clients`` / ``--insecure`` for commands that bind."""
    p.add_argument("--curve-secret", metavar="FILE",
                   help=f"the {what}'s secret certificate (sketchx keys): CURVE on every bound socket")
    p.add_argument("--curve-clients", metavar="DIR",
                   help="directory of authorised client public certificates (*.key)")
    p.add_argument("--insecure", action="store_true",
                   help="allow binding a non-loopback address without CURVE keys")


def curve_server(args, endpoints, context=None):
    """The :class:`~service.curve.CurveServer` of the options, or None; CliError when a
    non-loopback endpoint would be served without keys and without ``--insecure``."""
    import logging

    from service.curve import CurveKeyError, CurveServer, is_loopback

    from ..cli import CliError
    exposed = [ep for ep in endpoints.events + endpoints.commands + endpoints.poses if not is_loopback(ep)]
    if bool(args.curve_secret) != bool(args.curve_clients):
        raise CliError("--curve-secret and --curve-clients go together (sketchx keys makes both)")
    if not args.curve_secret:
        if exposed and not args.insecure:
            raise CliError(f"{exposed[0]} is not a loopback address: give --curve-secret and "
                           "--curve-clients (sketchx keys), or --insecure to serve it unauthenticated")
        for ep in exposed:
            logging.warning("%s is not a loopback address and --insecure: anyone who can reach it "
                            "can pose and read", ep)
        return None
    try:
        return CurveServer(args.curve_secret, args.curve_clients, context)
    except CurveKeyError as e:
        raise CliError(str(e)) from None


def client_keys(args, server_key=None, client_key=None):
    """The :class:`~service.curve.ClientKeys` of the options, or None (CliError when half given)."""
    from service.curve import ClientKeys, CurveKeyError

    from ..cli import CliError
    server_key = server_key or args.server_key
    client_key = client_key or args.client_key
    if not server_key and not client_key:
        return None
    if not (server_key and client_key):
        raise CliError("--server-key and --client-key go together")
    try:
        return ClientKeys.load(server_key, client_key)
    except CurveKeyError as e:
        raise CliError(str(e)) from None


def run(args) -> int:
    from service.curve import CurveKeyError, make_keys

    from ..cli import CliError
    for name in args.names:
        try:
            public, secret = make_keys(args.dir, name)
        except CurveKeyError as e:
            raise CliError(str(e)) from None
        print(f"{name}: public {public}, secret {secret}")
    return 0
