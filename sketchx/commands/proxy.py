"""``sketchx proxy``: ZeroMQ's own forwarders in front of one or more posing servers.

Three ``zmq.proxy_steerable`` devices, one thread each (they share nothing of ours):

- poses: XSUB (connects to every ``--upstream`` server's pose socket) -> XPUB (binds);
  subscriptions travel upstream, so each server still filters by topic.
- commands and snapshots: ROUTER (binds) -> DEALER (connects upstream); replies find their
  way back through the envelope. A DEALER spreads requests over its peers, so the proxy
  connects it to one server only: the first ``--upstream`` or ``--commands-upstream``
  (see ``docs/deployment.md``).
- events: PULL (binds) -> PUSH (connects upstream), to the same server as commands.

The front sockets use the same base scheme as ``sketchx serve`` (events PORT, commands
PORT+1, poses PORT+2). Prints one JSON ready line; SIGINT/SIGTERM stop it cleanly.
"""
from __future__ import annotations

import json
import signal
import threading

from .keys import add_client_key_options, add_curve_server_options, client_keys, curve_server

NAME = "proxy"
HELP = "forward poses (XSUB/XPUB), commands/snapshots (ROUTER/DEALER) and events between hosts"


def add_arguments(p) -> None:
    p.add_argument("--upstream", action="append", default=[], metavar="BASE",
                   help="a posing server's base endpoint (PORT, PORT+1, PORT+2); repeat to fan in "
                        "several servers' poses")
    p.add_argument("--poses-upstream", action="append", default=[], metavar="ENDPOINT",
                   help="another upstream pose socket (repeatable)")
    p.add_argument("--commands-upstream", metavar="ENDPOINT",
                   help="the command socket that answers commands/snapshots (default: the first --upstream's)")
    p.add_argument("--events-upstream", metavar="ENDPOINT",
                   help="the events socket events go to (default: the first --upstream's)")
    p.add_argument("--bind", default="tcp://127.0.0.1:5580", metavar="BASE",
                   help="front base endpoint (default tcp://127.0.0.1:5580; tcp://HOST:* for free ports)")
    p.add_argument("--ready-file", metavar="FILE", help="write the ready JSON here too")
    add_client_key_options(p)  # upstream: the servers' CURVE key and this proxy's
    add_curve_server_options(p, "proxy")  # front: the proxy's own key, its clients' keys


def _device(ctx, front, back, control_ep, ready):
    import zmq
    control = ctx.socket(zmq.PAIR)
    control.connect(control_ep)
    ready.release()
    try:
        zmq.proxy_steerable(front, back, None, control)
    except zmq.ContextTerminated:
        pass
    finally:
        for s in (front, back, control):
            s.close(0)


def run(args) -> int:
    import zmq

    from sketchx.errors import CliError
    from service.server import Endpoints

    ups = [Endpoints.from_base(u) for u in args.upstream]
    front = Endpoints.from_base(args.bind)
    pose_ups = [ep for u in ups for ep in u.poses] + list(args.poses_upstream)
    cmd_up = args.commands_upstream or (ups[0].commands[0] if ups else None)
    ev_up = args.events_upstream or (ups[0].events[0] if ups else None)
    if not pose_ups or cmd_up is None or ev_up is None:
        raise CliError("give --upstream BASE, or --poses-upstream, --commands-upstream and --events-upstream")
    upstream_keys = client_keys(args)
    ctx = zmq.Context()
    try:
        front_curve = curve_server(args, front, ctx)
    except CliError:
        ctx.term()
        raise

    def sock(kind, binds=(), connects=()):
        s = ctx.socket(kind)
        s.setsockopt(zmq.LINGER, 0)
        if binds and front_curve is not None:
            front_curve.serve(s)
        if connects and upstream_keys is not None:
            upstream_keys.apply(s)
        try:
            for ep in binds:
                s.bind(ep)
        except zmq.ZMQError as e:
            raise CliError(f"cannot bind {ep}: {e}") from None
        for ep in connects:
            s.connect(ep)
        return s

    xpub = sock(zmq.XPUB, front.poses)
    xsub = sock(zmq.XSUB, connects=pose_ups)
    router = sock(zmq.ROUTER, front.commands)
    dealer = sock(zmq.DEALER, connects=[cmd_up])
    pull = sock(zmq.PULL, front.events)
    push = sock(zmq.PUSH, connects=[ev_up])
    bound = Endpoints(*[[s.getsockopt_string(zmq.LAST_ENDPOINT)] for s in (pull, router, xpub)])
    threads, controls = [], []
    ready = threading.Semaphore(0)
    for i, (a, b) in enumerate(((xsub, xpub), (router, dealer), (pull, push))):
        ep = f"inproc://sketchx-proxy-control-{i}"
        c = ctx.socket(zmq.PAIR)
        c.bind(ep)
        controls.append(c)
        t = threading.Thread(target=_device, args=(ctx, a, b, ep, ready), daemon=True)
        t.start()
        threads.append(t)
    for _ in threads:
        ready.acquire()
    line = json.dumps({"ready": True, "endpoints": bound.to_map(),
                       "upstream": {"poses": pose_ups, "commands": [cmd_up], "events": [ev_up]}})
    if args.ready_file:
        with open(args.ready_file, "w") as f:
            f.write(line + "\n")
    print(line, flush=True)
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *a: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop.wait(0.2):
            pass
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for c in controls:
            c.send(b"TERMINATE")
        for t in threads:
            t.join(timeout=2.0)
        for c in controls:
            c.close(0)
        if front_curve is not None:
            front_curve.close()
        ctx.term()
    return 0
