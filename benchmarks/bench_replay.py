"""Replay speed (issue "Input"): a synthetic 10-minute, 240 Hz pen session replayed onto the
default character, against real time. Target: >= 150x real time on one core (issue
"Hardening", item 7; it was 100x).

Rows: the posing core alone (``PosingSession.apply``) and the full replay writing the
JSON-lines and msgpack pose streams to a file, in rounds (``--rounds``, default 3), each stage
beside the floor of ``bench_core.py`` (an embreex 1-ray query + a numpy no-op, 1.5 us on the
quiet machine: ``FLOOR_US``): the mean of the floor measured just before and just after it.
The machine's speed drifts by up to 1.5x, so the target is judged as the issue's other core
targets are, against that floor: 150x real time is ``600 s / (150 x 144,060 events)`` =
27.8 us an event at the 1.5 us floor, i.e. at most 18.5x the floor measured beside it. The raw
x real time is printed too.

Run: ``python benchmarks/bench_replay.py [--minutes 10] [--rate 240] [--rounds 3]``.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from core import kernels  # noqa: E402
from core.errors import CoreError  # noqa: E402
from core.events import Command, StrokeSample  # noqa: E402
from core.posing import PosingSession  # noqa: E402
from recordings.replay import replay  # noqa: E402
from characters import load_character  # noqa: E402
from bench_core import FLOOR_US, floor_us  # noqa: E402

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
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the three stages (default 3)")
    args = ap.parse_args(argv)
    character = load_character("default")
    events = session(character, args.minutes, args.rate)
    kernels.warm()            # compiled or loaded before the timed stages (as a server does at start)
    span = events[-1][0] + 1 / args.rate
    caster = PosingSession(character).caster              # the floor's scene: the default character's
    stages = ("core: PosingSession.apply", "replay -> jsonl file", "replay -> msgpack file")
    us = {k: [] for k in stages}
    floors = {k: [] for k in stages}
    notes, rejected = {}, 0

    def core():
        nonlocal rejected
        s, rejected = PosingSession(character), 0
        t0 = time.perf_counter()
        for _rt, ev in events:
            try:
                s.apply(ev)
            except CoreError:
                rejected += 1
        return time.perf_counter() - t0

    def to_file(fmt):
        def run():
            path = Path(tmp) / f"poses.{fmt}"
            with open(path, "wb") as f:
                t0 = time.perf_counter()
                res = replay(events, character, f, fmt=fmt)
                dt = time.perf_counter() - t0
            notes[f"replay -> {fmt} file"] = f"{res.poses} poses, {path.stat().st_size / 1e6:.0f} MB"
            return dt
        return run

    with tempfile.TemporaryDirectory() as tmp:
        runs = dict(zip(stages, (core, to_file("jsonl"), to_file("msgpack"))))
        for _ in range(args.rounds):
            for name in stages:
                before = sum(floor_us(caster))
                us[name].append(runs[name]() / len(events) * 1e6)
                floors[name].append((before + sum(floor_us(caster))) / 2)   # (the speed drifts meanwhile)

    med = statistics.median
    limit = span / (TARGET * len(events)) * 1e6 / FLOOR_US    # x floor = TARGET x real time at FLOOR_US
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{len(events)} events ({args.minutes:g} min at {args.rate:g} Hz, {span:.0f} s), default character, "
          f"{rejected} rejected by the core; {args.rounds} rounds, medians; target >= {TARGET:g}x real time "
          f"= <= {limit:.1f}x the floor (ray + no-op, {FLOOR_US} us on the quiet machine); load average {load}")
    print(f"| {'stage':<26} | {'floor us':>8} | {'us/event':>8} | {'x floor':>7} | {'x real time':>11} | "
          f"{'target':<34} | note")
    print(f"|{'-' * 28}|{'-' * 10}|{'-' * 10}|{'-' * 9}|{'-' * 13}|{'-' * 36}|------")
    ok = True
    for name in stages:
        ratio = med([u / f for u, f in zip(us[name], floors[name])])
        x = span / (med(us[name]) * 1e-6 * len(events))
        mark = ""
        if name.startswith("replay"):
            met = ratio <= limit
            ok &= met
            mark = f"<= {limit:.1f}x floor: {'met' if met else 'NOT met'} (raw: {'met' if x >= TARGET else 'not'})"
        print(f"| {name:<26} | {med(floors[name]):>8.2f} | {med(us[name]):>8.2f} | {ratio:>7.1f} | {x:>11.0f} | "
              f"{mark:<34} | {notes.get(name, '')}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
