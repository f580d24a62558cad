"""``sketchx serve``: the posing server (events in, commands with replies, poses out).

Binds to loopback by default. Prints one JSON line on stdout when ready
(``{"ready": true, "endpoints": {...}, ...}``), so scripts and tests that bind port ``*`` can
read the endpoints back; ``--ready-file`` writes the same JSON to a file.
"""
from __future__ import annotations

import gc
import json
import logging
import os
import signal
import sys

from .keys import add_curve_server_options, curve_server
from .replay import add_paper_option, session_options

NAME = "serve"
HELP = "run the posing server (ZeroMQ: events in, commands, poses out)"
DESCRIPTION = (HELP + ". Sockets: events PULL on PORT, commands ROUTER on PORT+1, poses PUB on "
               "PORT+2 of each --bind base (tcp://HOST:* picks free ports). See docs/protocol.md.")


def add_arguments(p) -> None:
    p.add_argument("--character", "-c", action="append", metavar="[NAME=]SPEC",
                   help="a character to pose: 'default' or a character file; repeat for several "
                        "(NAME= sets the name on the wire; default: the character's own name)")
    p.add_argument("--follow", action="store_true",
                   help="every character after the first follows the first: events for the "
                        "first are retargeted onto the others, each published on its own topic")
    p.add_argument("--bind", action="append", metavar="BASE",
                   help="base endpoint, repeatable (default tcp://127.0.0.1:5570)")
    for sock in ("events", "commands", "poses"):
        p.add_argument(f"--{sock}-bind", action="append", default=[], metavar="ENDPOINT",
                       help=f"an extra endpoint for the {sock} socket")
    p.add_argument("--record", metavar="FILE", help="record every accepted event to FILE")
    p.add_argument("--library", metavar="DIR",
                   help="pose library: every save_pose and set_key is written here and loaded at start "
                        "(default: REC.library/ beside --record REC, else $XDG_DATA_HOME/sketchx/library)")
    p.add_argument("--no-library", action="store_true", help="keep saved poses and keys in memory only")
    p.add_argument("--takes", metavar="DIR", default=None,
                   help="where take_start / take_stop record named takes (default $SKETCHX_TAKES_DIR "
                        "or ~/.local/share/sketchx/takes; recordings/takes.py)")
    p.add_argument("--ready-file", metavar="FILE", help="write the ready JSON (endpoints) here")
    p.add_argument("--max-message", type=int, default=None, metavar="BYTES",
                   help="largest accepted event/request (default 65536)")
    p.add_argument("--pub-hwm", type=int, default=None, metavar="N",
                   help="messages queued per subscriber before the server drops for it (default 1000)")
    p.add_argument("--pub-sndbuf", type=int, default=None, metavar="BYTES",
                   help="kernel send buffer per subscriber (default: the OS's); smaller keeps a "
                        "slow subscriber's backlog short")
    p.add_argument("--heartbeat", type=float, default=None, metavar="SECONDS",
                   help="seconds between heartbeats per character (default 1; 0: none)")
    p.add_argument("--stroke-timeout", type=float, default=None, metavar="SECONDS",
                   help="cancel a stroke whose source sent nothing for this long (default 5)")
    p.add_argument("--command-rate", type=float, default=None, metavar="N",
                   help="requests per second per connection before 'rate_limited' (default 500)")
    p.add_argument("--command-burst", type=float, default=None, metavar="N",
                   help="requests a connection may send at once above the rate (default 1000)")
    p.add_argument("--http", metavar="HOST:PORT", default=None,
                   help="also serve the sketching studio page on HOST:PORT (port 0: a free port; "
                        "docs/studio.md); the ready line gains \"http\"")
    p.add_argument("--publish-every-event", action="store_true",
                   help="publish one pose frame per event (default: when events queue up, each "
                        "character once per batch, with its latest pose)")
    p.add_argument("--allow-load", action="append", default=[], metavar="DIR",
                   help="let clients load_character files inside DIR (repeatable; default: only 'default')")
    p.add_argument("--allow-record", action="append", default=[], metavar="DIR",
                   help="let clients start recordings (new files) inside DIR (repeatable; default: off)")
    p.add_argument("--max-load-bytes", type=int, default=None, metavar="BYTES",
                   help="largest file a client may make the server load (default 256 MiB)")
    p.add_argument("--max-record-bytes", type=int, default=None, metavar="BYTES",
                   help="largest recording a client may start (default 4 GiB; then it stops)")
    add_curve_server_options(p)
    add_paper_option(p)
    p.add_argument("--log-level", default="INFO", help="logging level on stderr (default INFO)")


def _parse_character(spec: str):
    name, sep, path = spec.partition("=")
    if sep and name and "/" not in name and "\\" not in name:
        return name, path
    return None, spec


def http_address(args):
    """``--http`` as (host, port), or None; CliError for a bad one, or for a host beyond
    loopback without ``--insecure`` (the page has no authentication: whoever reaches it poses)."""
    import logging

    from service.curve import is_loopback
    from service.web.gateway import parse_http
    from sketchx.errors import CliError
    if not getattr(args, "http", None):
        return None
    try:
        host, port = parse_http(args.http)
    except ValueError as e:
        raise CliError(str(e)) from None
    if not is_loopback(f"tcp://{host}:{port}"):
        if not args.insecure:
            raise CliError(f"--http {args.http}: not a loopback address, and the studio page has no "
                           "authentication (whoever reaches it poses); give --insecure to serve it anyway")
        logging.warning("--http %s is not a loopback address and --insecure: anyone who can reach it "
                        "can pose", args.http)
    return host, port


def run(args) -> int:
    from characters import load_character
    from sketchx.errors import CliError
    from service.errors import Rejected
    from service.server import DEFAULT_BASE, Endpoints, PosingServer, ServerOptions

    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.INFO),
                        stream=sys.stderr,
                        format=f"sketchx {getattr(args, 'command', None) or 'serve'}: %(levelname)s %(message)s")
    eps = Endpoints()
    for base in args.bind or ([] if (args.events_bind and args.commands_bind and args.poses_bind)
                              else [DEFAULT_BASE]):
        eps = eps.merge(Endpoints.from_base(base))
    eps = eps.merge(Endpoints(args.events_bind, args.commands_bind, args.poses_bind))

    characters, specs = [], []
    for spec in args.character or ["default"]:
        name, path = _parse_character(spec)
        specs.append(path if path == "default" else os.path.abspath(path))
        ch = load_character(path)
        characters.append((name or ch.name, ch))
    names = [n for n, _ in characters]
    if len(set(names)) != len(names):
        raise CliError(f"--character: two characters named {sorted({n for n in names if names.count(n) > 1})}; "
                       "use NAME=SPEC")

    http = http_address(args)

    from service.files import MAX_LOAD_BYTES, MAX_RECORD_BYTES, FileAccess
    for d in args.allow_load + args.allow_record:
        if not os.path.isdir(d):
            raise CliError(f"--allow-load/--allow-record {d}: not a directory")
    access = FileAccess(args.allow_load, args.allow_record,
                        max_load_bytes=args.max_load_bytes or MAX_LOAD_BYTES,
                        max_record_bytes=args.max_record_bytes or MAX_RECORD_BYTES)
    opts = ServerOptions()
    for attr in ("max_message", "pub_hwm", "pub_sndbuf", "heartbeat", "stroke_timeout", "command_rate",
                 "command_burst"):
        if getattr(args, attr) is not None:
            setattr(opts, attr, getattr(args, attr))
    opts.publish_every_event = args.publish_every_event
    curve = curve_server(args, eps)   # refuses a non-loopback bind without keys (or --insecure)
    try:
        server = PosingServer(eps, options=opts, access=access, curve=curve,
                              session_factory=paper_session_factory(args))
    except OSError:
        if curve is not None:
            curve.close()
        raise
    gateway = None
    from recordings.takes import default_takes_dir
    server.takes_dir = args.takes or default_takes_dir()
    if not args.no_library:
        from characters.library import default_library, open_library
        server.library = open_library(args.library or default_library(args.record))
    try:
        try:
            for i, (name, ch) in enumerate(characters):
                server.add_character(name, ch, leader=names[0] if (args.follow and i) else None,
                                     spec=specs[i])
            if args.record:
                server.start_recording(args.record)
        except Rejected as r:
            raise CliError(r.message) from None
        gc.freeze()  # the loaded characters are permanent: keep them out of GC passes (tail latency)
        ready = {"ready": True, "epoch": server.epoch, "endpoints": server.bound.to_map(),
                 "characters": names, "recording": server.recording_path,
                 "library": None if server.library is None else str(server.library.folder)}
        if http is not None:  # the studio: a client of this server's sockets, in this process
            from service.web.gateway import Gateway
            # with CURVE: a key pair made in memory and authorised for this server only
            keys = curve.own_client() if curve is not None else None
            gateway = Gateway(server.bound, *http, characters=dict(characters), curve=keys)
            ready["http"] = gateway.start()
            print(f"sketchx {getattr(args, 'command', None) or 'serve'}: open {ready['http']} and draw",
                  file=sys.stderr, flush=True)
        line = json.dumps(ready)
        if args.ready_file:
            with open(args.ready_file, "w") as f:
                f.write(line + "\n")
        print(line, flush=True)

        def _stop(signum, frame):
            server.stop()
        old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            server.run()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        logging.info("stopped: %s", json.dumps({**server.counters, "rejected": dict(server.rejections)}))
    finally:
        if gateway is not None:
            gateway.stop()
        server.close()
        if curve is not None:
            curve.close()
    return 0


def paper_session_factory(args):
    """The server's ``session_factory`` for ``--paper`` (None: the default sessions)."""
    options = session_options(args)
    if options is None:
        return None
    from core.posing import PosingSession
    return lambda character: PosingSession(character, options)
