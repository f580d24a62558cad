"""``sketchx watch``: a terminal subscriber -- live rate, latency, changed regions.

What ``mosquitto_sub`` is to MQTT: point it at a server (or a proxy) and see what is being
published. One line per character per ``--interval``::

    default   240.0 Hz  latency p50 0.21 ms  max 0.48 ms  seq 1234  gaps 0  changed brow_l, jaw

Latency is the pose's arrival here minus the server's receive stamp (``ts``) of the event
that made it -- meaningful on one host, or with synchronised clocks.
"""
from __future__ import annotations

import json
import signal
import time

from .keys import add_client_key_options, client_keys

NAME = "watch"
HELP = "subscribe to a posing server and print live rate, latency and changed regions"


def add_arguments(p) -> None:
    p.add_argument("--connect", default=None, metavar="BASE",
                   help="server or proxy base endpoint (default tcp://127.0.0.1:5570)")
    p.add_argument("--poses", metavar="ENDPOINT", help="pose socket endpoint (overrides --connect)")
    p.add_argument("--commands", metavar="ENDPOINT", help="command socket endpoint (overrides --connect)")
    p.add_argument("--character", "-c", action="append", help="only this character (repeatable; default all)")
    p.add_argument("--interval", type=float, default=1.0, help="seconds between report lines (default 1)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--count", type=int, default=None, help="stop after this many pose frames")
    p.add_argument("--latest-only", action="store_true", help="conflate: only the newest pose per read")
    p.add_argument("--json", action="store_true", help="one JSON object per report line")
    p.add_argument("--timeout", type=float, default=2.0, help="snapshot request timeout, seconds")
    add_client_key_options(p)


class _Stats:
    def __init__(self):
        self.n, self.lat, self.changed, self.seq = 0, [], set(), 0

    def line(self, name, dt, sub, as_json):
        lat = sorted(self.lat)
        p50 = lat[len(lat) // 2] * 1e3 if lat else float("nan")
        mx = lat[-1] * 1e3 if lat else float("nan")
        rate = self.n / dt if dt > 0 else 0.0
        if as_json:
            return json.dumps({"character": name, "rate_hz": round(rate, 2), "latency_p50_ms": round(p50, 4) if lat else None,
                               "latency_max_ms": round(mx, 4) if lat else None, "seq": self.seq,
                               "frames": self.n, "gaps": sub.gaps, "changed": sorted(self.changed)})
        return (f"{name:<12} {rate:7.1f} Hz  latency p50 {p50:6.2f} ms  max {mx:6.2f} ms  "
                f"seq {self.seq:<8} gaps {sub.gaps:<4} changed {', '.join(sorted(self.changed)) or '-'}")


def run(args) -> int:
    from sketchx.errors import CliError
    from service.client import Client, ServiceError
    from service.server import DEFAULT_BASE, Endpoints

    eps = Endpoints.from_base(args.connect or DEFAULT_BASE)
    if args.poses:
        eps.poses = [args.poses]
    if args.commands:
        eps.commands = [args.commands]
    keys = client_keys(args)
    stop = []
    old = {s: signal.signal(s, lambda *a: stop.append(1)) for s in (signal.SIGINT, signal.SIGTERM)}
    client = Client(eps, timeout=args.timeout, curve=keys)
    try:
        try:
            sub = client.subscribe(args.character, latest_only=args.latest_only)
            if not args.character:  # all: start from every character loaded now
                for name in client.status()["characters"]:
                    sub.resync(name)
        except (TimeoutError, ServiceError) as e:
            raise CliError(f"snapshot from {eps.commands}: {e}") from None
        for name in sorted(sub.tracks):
            snap = sub.snapshot(name)
            print(f"# {name}: {len(snap.rig.joint_names)} joints, rig {snap.rig.rig}, seq {snap.seq}", flush=True)
        stats, total = {}, 0
        start = last = time.monotonic()
        while not stop:
            now = time.monotonic()
            if args.duration is not None and now - start >= args.duration:
                break
            msg = sub.recv(timeout=max(0.0, min(args.interval - (now - last), 0.2)))
            now = time.monotonic()
            if msg is not None:
                st = stats.setdefault(msg.character, _Stats())
                if msg.type == "rig":
                    print(f"# {msg.character}: rig changed -> {msg.rig}, {msg.joints} joints", flush=True)
                else:
                    st.n += 1
                    st.lat.append(time.time() - msg.ts)
                    st.changed.update(msg.changed)
                    st.seq = msg.seq
                    total += 1
            if now - last >= args.interval or (args.count is not None and total >= args.count):
                for name, st in sorted(stats.items()):
                    if st.n:
                        print(st.line(name, now - last, sub, args.json), flush=True)
                stats, last = {}, now
            if args.count is not None and total >= args.count:
                break
        sub.close()
    finally:
        client.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0
