"""``sketchx demo``: the main job on the built-in default character.

Starts the posing server on 127.0.0.1, replays the bundled demo session through it (strokes on
2D canvases, on the mesh and on a billboard, a displacement change, a saved pose), subscribes to
the poses it publishes, and checks them against an offline replay of the same events. It serves
the sketching studio page too (``--http``, default 127.0.0.1:8765) and prints "open URL and
draw"; it keeps serving (Ctrl-C stops it) unless ``--headless``, which prints a summary and
exits (and serves the page only when ``--http`` is given).
"""
from __future__ import annotations

import signal
import sys
import threading
import time

import numpy as np

NAME = "demo"
HELP = "run the posing server on the default character and replay the bundled demo session"
DESCRIPTION = __doc__


def add_arguments(p):
    p.add_argument("--headless", action="store_true",
                   help="replay the session to the end, print a summary and exit")
    p.add_argument("--bind", default=None, metavar="ENDPOINT",
                   help="server base endpoint (default tcp://127.0.0.1:5570; --headless: free ports)")
    p.add_argument("--speed", type=float, default=None,
                   help="replay speed: 1 = as recorded (default without --headless), 0 = as fast as possible")
    p.add_argument("--png", default=None, metavar="PATH", help="also render the final pose to a PNG")
    p.add_argument("--http", default=None, metavar="HOST:PORT",
                   help="where to serve the studio page (default 127.0.0.1:8765; port 0: a free port; "
                        "--headless serves it only when given)")
    from .replay import add_paper_option
    add_paper_option(p)


def offline_poses(character, events, options=None):
    """The poses an in-process PosingSession gives for the events (the reference): the one
    offline replay loop, ``recordings.replay.replay``. Returns ([(J, 3) positions], session)."""
    from core.events import event_from_dict
    from core.posing import PosingSession
    from recordings.replay import replay
    session = PosingSession(character, options)
    out = []
    replay(((e["t"], event_from_dict(e)) for e in events), character, session=session,
           on_pose=lambda seq, pose: out.append(pose.positions))
    return out, session


def _start_server(bind, character, session_factory=None):
    from service.server import Endpoints, PosingServer, ServerOptions
    # one frame per event: the subscriber's stream is compared pose by pose with offline replay
    server = PosingServer(Endpoints.from_base(bind), options=ServerOptions(publish_every_event=True),
                          session_factory=session_factory)
    server.add_character("default", character, spec="default")
    thread = threading.Thread(target=server.run, name="sketchx-server", daemon=True)
    thread.start()
    ep = server.bound
    print(f"sketchx demo: posing server on events {ep.events[0]}  commands {ep.commands[0]}  "
          f"poses {ep.poses[0]}", flush=True)
    return server, thread


def _stream(endpoints, events, speed: float, expected: int):
    """Send the events (paced by their times at ``speed``; 0: at once) and take up to
    ``expected`` pose frames from a subscriber. Returns (received positions, server status)."""
    from recordings.replay import Pacer
    from service.client import Client
    received = []
    pacer = Pacer(realtime=speed > 0, speed=speed if speed > 0 else 1.0)
    with Client(endpoints, timeout=5.0) as client:
        sub = client.subscribe("default")
        for e in events:
            pacer.wait(e["t"])
            client.send_event(e)
        deadline = time.monotonic() + 10.0
        while len(received) < expected and time.monotonic() < deadline:
            frame = sub.recv(timeout=0.5)
            if frame is not None and hasattr(frame, "positions"):
                received.append(np.asarray(frame.positions, dtype=np.float64))
        status = client.status()
        sub.close()
    return received, status


def _summary(character, events, received, reference, status, session, elapsed) -> tuple:
    """Print the summary; returns (matches offline, final joint positions)."""
    rest = character.rig.rest_positions
    final = received[-1] if received else rest
    moved = np.linalg.norm(final - rest, axis=1)
    same = len(received) == len(reference) and all(
        np.allclose(a, b, rtol=0, atol=1e-6) for a, b in zip(received, reference))
    accepted = status.get("counters", {}).get("accepted", "?")
    rejected = sum(status.get("rejected", {}).values())     # rejections by code
    print("sketchx demo: summary")
    print(f"  character            default ({len(character.rig)} joints, "
          f"{len(character.setup.regions)} regions, {len(character.faces)} triangles)")
    print(f"  events in            {len(events)} (server accepted {accepted}, rejected {rejected})")
    print(f"  poses out            {len(received)} received by a subscriber (offline replay: {len(reference)})")
    print(f"  matches offline      {'yes' if same else 'NO'}")
    print(f"  joints moved         {int((moved > 1e-9).sum())} of {len(rest)}")
    print(f"  largest displacement {moved.max() * 1000:.2f} mm ({character.rig.joint_names[int(moved.argmax())]})")
    print(f"  saved poses          {', '.join(sorted(session.saved_poses)) or '-'}")
    print(f"  elapsed              {elapsed:.2f} s")
    return same, final


def _serve_until_stopped(endpoints, thread) -> None:
    print("sketchx demo: serving; connect with `sketchx watch --connect "
          f"{endpoints.commands[0].rsplit(':', 1)[0]}:{endpoints.events[0].rsplit(':', 1)[1]}` ; "
          "Ctrl-C to stop", flush=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.is_set() and thread.is_alive():
        stop.wait(0.5)


def _http(args):
    """(host, port) where the studio page is served, or None."""
    if args.headless and not args.http:
        return None                       # (the gateway and aiohttp are then not even imported)
    from service.web.gateway import DEFAULT_HTTP_PORT, parse_http
    from sketchx.errors import CliError
    http = args.http or (None if args.headless else f"127.0.0.1:{DEFAULT_HTTP_PORT}")
    try:
        return parse_http(http) if http else None
    except ValueError as e:
        raise CliError(str(e)) from None


def run(args) -> int:
    from characters import load_character
    from sketchx.demo_session import load_demo_events

    speed = args.speed if args.speed is not None else (0.0 if args.headless else 1.0)
    bind = args.bind or ("tcp://127.0.0.1:*" if args.headless else "tcp://127.0.0.1:5570")
    t_start = time.perf_counter()
    character = load_character("default")
    events = load_demo_events()
    from .replay import session_options
    from .serve import paper_session_factory
    reference, session = offline_poses(character, events, session_options(args))
    http = _http(args)
    server, thread = _start_server(bind, character, paper_session_factory(args))
    gateway = None
    try:
        if http is not None:  # the studio page, a client of the server like the subscriber below
            from service.web.gateway import Gateway
            gateway = Gateway(server.bound, *http, characters={"default": character})
            print(f"sketchx demo: open {gateway.start()} and draw", flush=True)
        received, status = _stream(server.bound, events, speed, len(reference))
        same, final = _summary(character, events, received, reference, status, session,
                               time.perf_counter() - t_start)
        if args.png:
            from core.skinning import skin
            from characters.render import render_png
            render_png(skin(character, final), character.faces, args.png, joints=final)
            print(f"  picture              {args.png}")
        if not same:
            print("sketchx demo: error: the subscriber's poses differ from the offline replay", file=sys.stderr)
            return 1
        if not args.headless:
            _serve_until_stopped(server.bound, thread)
        return 0
    finally:
        if gateway is not None:
            gateway.stop()
        server.stop()
        thread.join(timeout=5)
        server.close()
