"""Pointer event -> pose on the page's WebSocket, through the studio gateway (issue 10).

A real ``sketchx serve`` process, the gateway (``service.web.gateway.Gateway``) in this
process, and aiohttp's WebSocket client playing the page: each canvas pointer message is sent
on ``/ws`` and timed until the ``pose`` message it produced comes back (page -> gateway ->
PUSH -> server -> XPUB -> gateway SUB -> page). One message in flight at a time, paced at
``--rate`` Hz. The floor, in the same run and on the same server: the same samples pushed
straight on ZeroMQ and their pose frames read on a SUB socket (what any ZeroMQ viewer sees),
so the gateway's own share is the difference. Target: p99 well inside one 60 Hz display frame
(16.7 ms) -- the page's end of the budget (pointer event -> drawn frame) is measured in the
page by the studio's browser benchmark.

Run: ``python benchmarks/bench_gateway.py [--seconds 5] [--rate 120]``
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from service.client import Client, LocalServer  # noqa: E402
from service.web.gateway import Gateway  # noqa: E402

CANVASES = ("brow_l", "brow_r", "lip_upper", "lip_lower", "jaw", "nose")
SAMPLES = 24


def strokes(count: int):
    """``count`` pointer samples: canvas strokes of 24 samples across the canvases in turn."""
    out = []
    for i in range(count):
        k, j = divmod(i, SAMPLES)
        u = j / (SAMPLES - 1)
        event = "pointerdown" if j == 0 else "pointerup" if j == SAMPLES - 1 else "pointermove"
        out.append({"event": event, "canvas": CANVASES[k % len(CANVASES)], "x": 0.1 + 0.8 * u,
                    "y": 0.5 + 0.3 * np.sin(np.pi * u) * (1 if k % 2 else -1), "stroke": k + 1})
    return out


def percentiles(xs) -> dict:
    a = np.sort(np.asarray(xs)) * 1e6
    return {"n": len(a), "p50": a[len(a) // 2], "p99": a[min(len(a) - 1, int(0.99 * len(a)))], "max": a[-1]}


def floor_run(server, samples, rate, source) -> list:
    out = []
    with Client(server.endpoints, timeout=10.0) as c:
        sub = c.subscribe("default")
        t0 = time.perf_counter()
        for i, s in enumerate(samples):
            ev = {"kind": "sample", "t": 1000.0 + i / rate, "stroke": 100000 + s["stroke"],
                  "phase": {"pointerdown": "down", "pointermove": "move", "pointerup": "up"}[s["event"]],
                  "surface": "canvas", "canvas": s["canvas"], "x": s["x"], "y": s["y"], "source": source}
            ahead = t0 + i / rate - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
            sent = time.perf_counter()
            c.send_event(ev)
            if ev["phase"] == "down":
                continue
            frame = sub.recv(timeout=5.0)
            if frame is None:
                raise RuntimeError("no pose frame within 5 s")
            out.append(time.perf_counter() - sent)
        sub.close()
    return out


async def gateway_run(url, samples, rate) -> list:
    import aiohttp
    out = []
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url + "ws") as ws:
            while json.loads((await ws.receive()).data)["type"] != "hello":
                pass
            await asyncio.sleep(0.2)
            while True:  # drain the greeting poses
                try:
                    await ws.receive(timeout=0.2)
                except asyncio.TimeoutError:
                    break
            loop = asyncio.get_running_loop()
            t0 = loop.time()
            for i, s in enumerate(samples):
                ahead = t0 + i / rate - loop.time()
                if ahead > 0:
                    await asyncio.sleep(ahead)
                sent = time.perf_counter()
                await ws.send_str(json.dumps({"type": "pointer", "event": s["event"], "pointerId": 1,
                                              "pointerType": "pen", "timeStamp": 1000.0 * i / rate,
                                              "surface": "canvas", "canvas": s["canvas"], "x": s["x"],
                                              "y": s["y"], "pressure": 0.5, "character": "default"}))
                if s["event"] == "pointerdown":
                    continue
                while True:
                    m = await ws.receive(timeout=5.0)
                    if json.loads(m.data)["type"] == "pose":
                        break
                out.append(time.perf_counter() - sent)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rate", type=float, default=120.0, help="pointer messages per second")
    args = ap.parse_args(argv)
    samples = strokes(int(args.seconds * args.rate))
    load0 = os.getloadavg()
    with LocalServer("--character", "default", "--heartbeat", "0") as server:
        gw = Gateway(server.endpoints, port=0)
        url = gw.start()
        try:
            floor_run(server, samples[:SAMPLES * 2], args.rate, "warm-up")      # warm-up
            floor = floor_run(server, samples, args.rate, "floor")
            asyncio.run(gateway_run(url, samples[:SAMPLES * 2], args.rate))  # warm-up
            through = asyncio.run(gateway_run(url, samples, args.rate))
        finally:
            gw.stop()
    load1 = os.getloadavg()
    f, g = percentiles(floor), percentiles(through)
    print(f"default character; {len(samples)} canvas samples at {args.rate:g} Hz per row, one in flight; "
          f"server in another process, gateway and client in this one; {os.cpu_count()} CPUs; "
          f"load average {load0[0]:.2f} before, {load1[0]:.2f} after.\n")
    print("| path | poses | p50 (us) | p99 (us) | max (us) | p50 / floor | target |")
    print("|:---|---:|---:|---:|---:|---:|:---|")
    print(f"| floor: ZeroMQ PUSH -> server -> SUB | {f['n']:,} | {f['p50']:,.0f} | {f['p99']:,.0f} | "
          f"{f['max']:,.0f} | 1.00 | - |")
    ok = "met" if g["p99"] < 16_667 else "NOT met"
    print(f"| page: WebSocket -> gateway -> server -> gateway -> WebSocket | {g['n']:,} | {g['p50']:,.0f} | "
          f"{g['p99']:,.0f} | {g['max']:,.0f} | {g['p50'] / f['p50']:.2f} | p99 < 16.7 ms (one 60 Hz frame): {ok} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
