"""Event -> published pose latency across processes on TCP loopback (issue "Posing service").

This process pushes canvas stroke samples at 240 Hz and 1 kHz to a real ``sketchx serve``
process (``python -m sketchx serve``) and times each pose frame that comes back on its SUB
socket: send (PUSH) -> server (PULL, validate, stamp, PosingSession.apply, encode, PUB) ->
receive (SUB, decode). The floor, measured in the same run, is the same two hops through the
same server code with the mapping replaced by a fixed pose (``--serve-floor``: a session that
returns the rest pose). Character: the Lee Perry-Smith head auto-rigged with the project's
29-joint face rig (falls back to the default character, with a note, when the asset is
missing). Targets: p50 <= 1.3x floor, p99 <= 2 ms.

Each rate is measured in rounds (``--rounds``, default 5): the floor, then the posing server, a
fifth of the seconds each, in turn, so both paths see the same minutes of a machine whose speed
drifts; a path's percentiles are over all its rounds' frames.

Run: ``python benchmarks/bench_latency.py [--seconds 10] [--rates 240,1000] [--rounds 5]``
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import zmq  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.posing import Pose  # noqa: E402
from service.client import LocalServer  # noqa: E402
from service.protocol import EventMessage, PoseFrame, decode_update  # noqa: E402


def find_shared(arg) -> Path | None:
    for c in ([Path(arg)] if arg else []) + ([Path(os.environ["SKETCHX_SHARED"])] if os.environ.get("SKETCHX_SHARED") else []) \
            + [ROOT.parent / "shared"]:
        if (c / "assets").is_dir():
            return c
    return None


def character_spec(shared, workdir: Path):
    """``(spec for --character, Character, description)``: the Lee Perry-Smith head saved as a
    character file, or the default character."""
    from characters import load_character
    path = shared / "assets" / "lee-perry-smith" / "LeePerrySmith.glb" if shared else None
    if path is not None and path.exists():
        from characters.autorig import lee_perry_smith_character
        from characters.format import save_character
        ch = lee_perry_smith_character(path)
        manifest = save_character(ch, workdir)
        return f"lps={manifest}", ch, f"Lee Perry-Smith head ({len(ch.faces):,} triangles, {len(ch.rig)}-joint auto face rig)"
    print(f"note: {path or 'shared/assets'} not found; measuring on the default character instead\n")
    ch = load_character("default")
    return "default", ch, f"default character ({len(ch.faces):,} triangles, {len(ch.rig)} joints)"


def stroke_templates(character):
    """One 24-sample arc per canvas: [(canvas, phase, x, y)]."""
    out = []
    for k, canvas in enumerate(character.setup.canvases):
        for i in range(24):
            u = i / 23
            phase = "down" if i == 0 else "up" if i == 23 else "move"
            out.append((canvas.name, phase, 0.1 + 0.8 * u, 0.5 + (0.3 if k % 2 else -0.25) * np.sin(np.pi * u)))
    return out


def run_load(endpoints, name: str, templates, rate: float, seconds: float, warmup: float = 0.5,
             source: str | None = None):
    """Push samples at ``rate`` Hz from ``source`` (its times start at 0: one source per run,
    since a source's times may not go back) and time the pose frames that come back.

    The sender is a thread of its own that sleeps to each sample's time on a fixed schedule
    (``t0 + i / rate``), as a tablet's USB reports come, and the receiver another, blocked in
    ``recv`` so each frame is stamped as it arrives. (A single loop waiting in ``poll`` cannot
    pace 1 kHz: zmq's poll timeout is whole milliseconds, so samples went late and then two at
    a time.) Returns (latencies, sender -> server-stamp parts, send lateness), in s, of the
    frames after ``warmup`` (lateness: of every sample after it)."""
    ctx = zmq.Context.instance()
    push = ctx.socket(zmq.PUSH)
    sub = ctx.socket(zmq.SUB)
    for s in (push, sub):
        s.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, f"pose/{name}".encode())
    sub.setsockopt(zmq.RCVHWM, 100000)
    sub.setsockopt(zmq.RCVTIMEO, 1000)
    sub.connect(endpoints.poses[0])
    push.connect(endpoints.events[0])
    time.sleep(0.3)  # let the subscription reach the server
    period = 1.0 / rate
    n = int((seconds + warmup) * rate)
    pc = time.perf_counter
    t0 = pc() + 0.01
    wall0 = time.time() + (t0 - pc())  # wall clock at t0: splits latency at the server's stamp
    source = source or f"bench-{rate:g}"
    late = []

    def send():
        stroke = 0
        for i in range(n):
            due = t0 + i * period
            wait = due - pc()
            if wait > 0:
                time.sleep(wait)
            now = pc()
            canvas, phase, x, y = templates[i % len(templates)]
            if phase == "down":
                stroke += 1
            EventMessage.send(push, {"kind": "sample", "t": now - t0, "stroke": stroke, "phase": phase,
                                     "surface": "canvas", "canvas": canvas, "x": x, "y": y,
                                     "character": name, "source": source})
            if now - t0 >= warmup:
                late.append(now - due)

    sender = threading.Thread(target=send, name="bench-sender")
    sender.start()
    lat, hop1 = [], []
    while True:
        try:
            frames = sub.recv_multipart()
        except zmq.Again:                 # a second without frames: the sender is done
            if not sender.is_alive():
                break
            continue
        got = pc()
        f = decode_update(frames)
        if isinstance(f, PoseFrame) and f.t >= warmup:
            lat.append(got - (t0 + f.t))
            hop1.append(f.ts - (wall0 + f.t))
    sender.join()
    push.close()
    sub.close()
    return np.array(lat), np.array(hop1), np.array(late)


class FixedPoseSession:
    """The floor: no mapping; a pose (the rest pose) for every sample but the first of a stroke."""

    def __init__(self, character):
        self.character = character
        self.regions = {r.name: r for r in character.setup.regions}
        self.saved_poses, self.keys = {}, {}
        self._rest = np.array(character.rig.rest_positions)
        self._changed = (character.setup.regions[0].name,)

    def apply(self, event):
        if getattr(event, "phase", None) == "down":
            return None
        return Pose(self.character.name, event.t, self._rest, self._changed)

    def pose(self, t=0.0):
        return Pose(self.character.name, t, self._rest, ())

    def state(self, regions=None):
        return {"version": 1, "regions": {}}

    def load_state(self, state):
        return self.pose()


def serve_floor(argv) -> int:
    """``--serve-floor --bind BASE --character NAME=SPEC``: the floor server process."""
    from characters import load_character
    from service.server import Endpoints, PosingServer
    p = argparse.ArgumentParser()
    p.add_argument("--serve-floor", action="store_true")
    p.add_argument("--bind", required=True)
    p.add_argument("--character", required=True)
    a = p.parse_args(argv)
    name, _, spec = a.character.rpartition("=")
    ch = load_character(spec)
    server = PosingServer(Endpoints.from_base(a.bind), session_factory=FixedPoseSession)
    server.add_character(name or ch.name, ch)
    print(json.dumps({"ready": True, "epoch": server.epoch, "endpoints": server.bound.to_map()}), flush=True)
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: server.stop())
    try:
        server.run()
    finally:
        server.close()
    return 0


def us(x) -> str:
    return f"{x * 1e6:,.0f}"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--serve-floor" in argv:
        return serve_floor(argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="measured seconds per rate and path (default 10)")
    p.add_argument("--rates", default="240,1000", help="input rates in Hz (default 240,1000)")
    p.add_argument("--rounds", type=int, default=5,
                   help="rounds per rate, floor and posing server in turn (default 5): the machine's "
                        "speed drifts, so both paths are sampled across the same minutes")
    p.add_argument("--shared", default=None, help="the shared/ folder (default ../shared)")
    args = p.parse_args(argv)
    rates = [float(r) for r in args.rates.split(",")]
    load_before = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    with tempfile.TemporaryDirectory() as tmp:
        spec, ch, desc = character_spec(find_shared(args.shared), Path(tmp))
        name = spec.split("=")[0] if "=" in spec else spec
        templates = stroke_templates(ch)
        floor = LocalServer("--character", spec, command=[sys.executable, str(Path(__file__).resolve()), "--serve-floor"])
        server = LocalServer("--character", spec)
        rows = []
        try:
            for rate in rates:
                paths = (("floor (same hops, fixed pose)", floor), ("posing server", server))
                got = {label: ([], [], []) for label, _ in paths}
                for k in range(args.rounds):
                    for label, srv in paths:
                        parts = run_load(srv.endpoints, name, templates, rate, args.seconds / args.rounds,
                                         source=f"bench-{rate:g}-{k}")
                        for into, part in zip(got[label], parts):
                            into.append(part)
                res = {}
                for label, srv in paths:
                    c = srv.client(timeout=10.0)
                    proc = c.status()["processing_us"]
                    c.close()
                    res[label] = (*(np.concatenate(x) for x in got[label]), proc)
                rows.append((rate, res))
        finally:
            floor.stop()
            server.stop()
    print("### Event -> published pose latency (TCP loopback, 3 processes' worth of hops)\n")
    print(f"{desc}; canvas strokes (24 samples each, all 11 canvases in turn); {args.seconds:g} s "
          f"measured per row, in {args.rounds} rounds of floor and posing server in turn, each after 0.5 s warm-up; "
          f"sender and receiver threads in one process (the sender on a fixed schedule), server in another; "
          f"one frame per sample but a stroke's first (frames fewer than that: samples queued and published "
          f"together); {os.cpu_count()} CPUs; load average {load_before} before, "
          f"{' / '.join(f'{x:.2f}' for x in os.getloadavg())} after (other processes share the machine).\n")
    print("| input | path | samples / frames | sent late p50 / p99 (us) | p50 (us) | p99 (us) | max (us) | p50 / floor "
          "| p50 to server stamp (us) | p50 stamp to subscriber (us) | server work p50 / p99 (us) | targets |")
    print("|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---|")
    for rate, res in rows:
        fl = res["floor (same hops, fixed pose)"][0]
        for label, (lat, hop1, late, proc) in res.items():
            p50, p99, mx = np.percentile(lat, 50), np.percentile(lat, 99), lat.max()
            ratio = p50 / np.percentile(fl, 50)
            if label == "posing server":
                ok = [f"p50 <= 1.3x floor: {'met' if ratio <= 1.3 else 'NOT met'}",
                      f"p99 <= 2 ms: {'met' if p99 <= 2e-3 else 'NOT met'}"]
                target = "; ".join(ok)
            else:
                target = "-"
            h1 = np.percentile(hop1, 50)
            h2 = np.percentile(lat - hop1, 50)
            print(f"| {rate:g} Hz | {label} | {len(late):,} / {len(lat):,} | {us(np.percentile(late, 50))} / "
                  f"{us(np.percentile(late, 99))} | {us(p50)} | {us(p99)} | {us(mx)} | {ratio:.2f} "
                  f"| {us(h1)} | {us(h2)} | {proc.get('p50', 0):,.0f} / {proc.get('p99', 0):,.0f} | {target} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
