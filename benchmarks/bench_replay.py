"""Replay speed (issue "Input"): a synthetic 10-minute, 240 Hz pen session replayed onto the
default character, against real time. Target: >= 150x real time on one core (issue
"Hardening", item 7; it was 100x).

Rows: a floor (the bare loop over the events, same run), the posing core alone
(``PosingSession.apply``), and the full replay writing the JSON-lines and msgpack pose
streams to a file. Run: ``python benchmarks/bench_replay.py [--minutes 10] [--rate 240]``.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.errors import CoreError  # noqa: E402
from core.events import Command, StrokeSample  # noqa: E402
from core.posing import PosingSession  # noqa: E402
from recordings.replay import replay  # noqa: E402
from characters import load_character  # noqa: E402

TARGET = 150.0
STROKE_SECONDS = 0.5


def session(character, minutes: float, rate: float) -> list:
    """[(rt, event)]: back-to-back strokes over every canvas in turn, a displacement change
    every 10 s."""
    canvases = [c.name for c in character.setup.canvases]
    regions = [r.name for r in character.setup.regions]
    n = int(minutes * 60 * rate)
    per = int(STROKE_SECONDS * rate)
    out = []
    for k in range(n):
        t = k / rate
        s, i = divmod(k, per)
        phase = "down" if i == 0 else "up" if i == per - 1 else "move"
        u = i / (per - 1)
        out.append((t, StrokeSample(t=t, stroke=s + 1, phase=phase, surface="canvas",
                                    canvas=canvases[s % len(canvases)], x=0.05 + 0.9 * u,
                                    y=0.5 + 0.3 * math.sin(2 * math.pi * u + s), pressure=0.6)))
        if k % int(10 * rate) == int(10 * rate) - 1:
            d = 0.005 + 0.005 * ((k // int(10 * rate)) % 3)
            out.append((t, Command(t=t, command="set_displacement",
                                   args={"region": regions[s % len(regions)], "d": (d, d, 0.0)})))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=240.0)
    args = ap.parse_args(argv)
    character = load_character("default")
    events = session(character, args.minutes, args.rate)
    span = events[-1][0] + 1 / args.rate
    rows = []

    t0 = time.perf_counter()
    for _rt, _ev in events:
        pass
    rows.append(("floor: loop over the events", time.perf_counter() - t0, None))

    s = PosingSession(character)
    rejected = 0
    t0 = time.perf_counter()
    for _rt, ev in events:
        try:
            s.apply(ev)
        except CoreError:
            rejected += 1
    rows.append(("core: PosingSession.apply", time.perf_counter() - t0, None))

    with tempfile.TemporaryDirectory() as tmp:
        for fmt in ("jsonl", "msgpack"):
            path = Path(tmp) / f"poses.{fmt}"
            with open(path, "wb") as f:
                t0 = time.perf_counter()
                res = replay(events, character, f, fmt=fmt)
                dt = time.perf_counter() - t0
            rows.append((f"replay -> {fmt} file", dt, f"{res.poses} poses, {path.stat().st_size / 1e6:.0f} MB"))

    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{len(events)} events ({args.minutes:g} min at {args.rate:g} Hz, {span:.0f} s), default character, "
          f"{rejected} rejected by the core; target >= {TARGET:g}x real time; load average {load}")
    print(f"{'stage':<32} {'wall s':>8} {'us/event':>9} {'x real time':>12}")
    ok = True
    for name, dt, note in rows:
        x = span / dt if dt > 0 else float("inf")
        mark = ""
        if name.startswith("replay"):
            mark = "ok" if x >= TARGET else "SLOW"
            ok &= x >= TARGET
        print(f"{name:<32} {dt:>8.3f} {dt / len(events) * 1e6:>9.2f} {x:>12.0f}  {mark} {note or ''}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
