"""Sustained input with many subscribers, and the server's memory over the run (issue
"Posing service": >= 5,000 events/s, e.g. 20 tablets at 240 Hz, with 10 subscribers, flat
memory over 10 minutes).

Processes: one ``python -m sketchx serve`` (the Lee Perry-Smith head with the 29-joint
auto face rig; the default character, with a note, when the asset is missing); one sender
process with 20 PUSH sockets, one per simulated tablet (its own ``source``, drawing canvas
strokes at 250 Hz: 5,000 events/s in all); 10 subscriber processes (the client library's
``Subscription``), each counting frames, sequence gaps and the latency from the server's
receive stamp. This process samples the server's RSS and CPU time from ``/proc`` once a
second. "accepted/s" counts until the server has handled every event sent (what was still
queued in socket buffers when the senders stopped is shown as the drain time). The baseline, in the same run, is the same load on the same server code with the
mapping replaced by a fixed pose (``bench_latency.py --serve-floor``).

Each input rate (``--rates``, Hz per tablet; default 250, 750 and 1000: 5,000, 15,000 and
20,000 events/s) is one pair of rows, floor then posing server. Targets (issue "Hardening", item
7): >= 15,000 events accepted per second (sent / (sending + drain time)) -- checked where more
than that is offered (20,000/s), since a server cannot accept more than it is sent; at 15,000/s
and 5,000/s no backlog (the queue drains within a second of the senders stopping). The server publishes
each character once per batch of queued events (``docs/protocol.md``), so subscribers get
fewer frames than events when the server is busy.

Run: ``python benchmarks/bench_throughput.py [--seconds 30 | --minutes 10] [--rates 250,750,1000]``
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from bench_latency import character_spec, find_shared, stroke_templates  # noqa: E402
from service.client import LocalServer  # noqa: E402

CLK = os.sysconf("SC_CLK_TCK")


def sender(args) -> int:
    """``--role sender``: ``--sources`` PUSH sockets, each a tablet at ``--rate`` Hz."""
    import zmq

    from characters import load_character
    from service.protocol import EventMessage
    ch = load_character(args.spec.rpartition("=")[2])
    templates = stroke_templates(ch)
    per_canvas = 24
    ctx = zmq.Context.instance()
    socks = []
    for _ in range(args.sources):
        s = ctx.socket(zmq.PUSH)
        s.setsockopt(zmq.LINGER, -1)  # deliver every event before exiting (backpressure can queue some)
        s.connect(args.events)
        socks.append(s)
    time.sleep(0.2)
    total_rate = args.sources * args.rate
    n = int(args.seconds * total_rate)
    pos = [(i * per_canvas) % len(templates) for i in range(args.sources)]  # each on its own canvas
    stroke = [0] * args.sources
    t0 = time.perf_counter()
    for k in range(n):
        target = t0 + k / total_rate
        now = time.perf_counter()
        if target - now > 0.001:
            time.sleep(target - now)
        i = k % args.sources
        canvas, phase, x, y = templates[pos[i]]
        pos[i] = (pos[i] + 1) % len(templates)
        if phase == "down":
            stroke[i] += 1
        EventMessage.send(socks[i], {"kind": "sample", "t": time.perf_counter() - t0, "stroke": stroke[i],
                                     "phase": phase, "surface": "canvas", "canvas": canvas, "x": x, "y": y,
                                     "character": args.name, "source": f"tablet-{i}"})
    elapsed = time.perf_counter() - t0
    for s in socks:
        s.close()
    ctx.term()  # blocks until every queued event is delivered (LINGER -1): none is lost at exit
    print(json.dumps({"sent": n, "seconds": elapsed}), flush=True)
    return 0


def subscriber(args) -> int:
    """``--role subscriber``: a client-library subscription; counts frames, gaps, latency."""
    from service.client import Client
    c = Client({"poses": args.poses, "commands": args.commands}, timeout=10.0)
    sub = c.subscribe(args.name)
    Path(args.ready).write_text("ready\n")
    lat, frames = [], 0
    deadline = time.monotonic() + args.seconds + 30
    idle = None
    while time.monotonic() < deadline:
        f = sub.recv(timeout=0.5)
        if f is None:
            if frames and idle is None:
                idle = time.monotonic()
            if Path(args.stop).exists() or (idle and time.monotonic() - idle > 3):
                break
            continue
        idle = None
        if f.type == "pose":
            frames += 1
            lat.append(time.time() - f.ts)
    lat = np.array(lat) if lat else np.zeros(1)
    print(json.dumps({"frames": frames, "gaps": sub.gaps, "resyncs": sub.resyncs,
                      "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
                      "max": float(lat.max())}), flush=True)
    return 0


def proc_sample(pid: int):
    """(RSS bytes, CPU seconds) of a process."""
    with open(f"/proc/{pid}/status") as f:
        rss = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:"))
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return rss, (int(parts[11]) + int(parts[12])) / CLK


def run(server: LocalServer, spec, name, args, seconds, tmp: Path, label: str, rate: float) -> dict:
    me = [sys.executable, str(Path(__file__).resolve())]
    tag = f"{label}-{rate:g}"
    stop = tmp / f"{tag}.stop"
    subs = []
    for i in range(args.subscribers):
        ready = tmp / f"{tag}.{i}.ready"
        out = open(tmp / f"{tag}.{i}.out", "w+")
        p = subprocess.Popen(me + ["--role", "subscriber", "--poses", server.endpoints.poses[0],
                                   "--commands", server.endpoints.commands[0], "--name", name,
                                   "--seconds", str(seconds), "--ready", str(ready), "--stop", str(stop)],
                             stdout=out, stderr=subprocess.DEVNULL)
        subs.append((p, out, ready))
    deadline = time.monotonic() + 60
    while not all(r.exists() for _, _, r in subs):
        if time.monotonic() > deadline:
            raise RuntimeError("subscribers did not start")
        time.sleep(0.05)
    send_out = open(tmp / f"{tag}.send.out", "w+")
    snd = subprocess.Popen(me + ["--role", "sender", "--events", server.endpoints.events[0], "--spec", spec,
                                 "--name", name, "--sources", str(args.sources), "--rate", str(rate),
                                 "--seconds", str(seconds)], stdout=send_out)
    samples = []
    t_start = time.monotonic()
    rss0, cpu0 = proc_sample(server.pid)
    while snd.poll() is None:
        time.sleep(args.sample_every)
        rss, cpu = proc_sample(server.pid)
        samples.append((time.monotonic() - t_start, rss, cpu))
    snd.wait()
    sender_done = time.monotonic()
    c = server.client(timeout=10.0)
    target = json.loads(open(send_out.name).read())["sent"]

    def handled():
        st = c.status()
        return st["counters"].get("accepted", 0) + sum(st["rejected"].values())
    t_end = time.monotonic() + max(60.0, seconds)
    while handled() < target and time.monotonic() < t_end:  # the server drains what is queued
        time.sleep(0.05)
    busy_end = time.monotonic()
    rss_end, cpu_end = proc_sample(server.pid)
    status = c.status()
    c.close()
    stop.write_text("stop\n")
    results = []
    for p, out, _ in subs:
        p.wait(timeout=60)
        out.seek(0)
        results.append(json.loads(out.read()))
    sent = json.loads(open(send_out.name).read())
    rss = np.array([s[1] for s in samples]) / 2**20
    ts = np.array([s[0] for s in samples])
    warm = ts > min(10.0, ts[-1] / 5)
    slope = np.polyfit(ts[warm], rss[warm], 1)[0] * 60 if warm.sum() >= 3 else float("nan")
    return {"label": label, "rate": rate, "sent": sent["sent"], "send_s": sent["seconds"], "status": status,
            "drain": busy_end - sender_done,
            "wall": busy_end - t_start, "cpu": (cpu_end - cpu0) / (busy_end - t_start),
            "rss0": rss0 / 2**20, "rss_max": rss.max(), "rss_end": rss_end / 2**20, "slope": slope,
            "subs": results, "samples": samples}


def report(rows, desc, args, seconds) -> None:
    print("### Sustained input, 10 subscribers, server memory\n")
    rates = " and ".join(f"{r:g} Hz = {args.sources * r:,.0f} events/s" for r in args.rate_list)
    print(f"{desc}; {args.sources} simulated tablets x {rates} offered for {seconds:g} s "
          f"(floor: {min(args.baseline_seconds, seconds):g} s); {args.subscribers} "
          f"subscriber processes; latency = subscriber receive - server receive stamp; "
          f"{os.cpu_count()} CPUs shared by all processes; load average {args.load_before} before, "
          f"{' / '.join(f'{x:.2f}' for x in os.getloadavg())} after.\n")
    print("| offered | path | events sent | sent/s | accepted | rejected | accepted/s | accepted/s / floor's "
          "| queue drained after the senders stopped (s) "
          "| frames published | frames per subscriber (min-max) | gaps (all subs) | latency p50 / p99 (ms) "
          "| server CPU | RSS start / max / end (MB) | RSS slope (MB/min) | target |")
    print("|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---|")
    floor_rate = {}
    for r in rows:
        st = r["status"]
        acc = r["accepted"]
        rej = sum(st["rejected"].values())
        fr = [s["frames"] for s in r["subs"]]
        gaps = sum(s["gaps"] for s in r["subs"])
        p50 = np.median([s["p50"] for s in r["subs"]]) * 1e3
        p99 = max(s["p99"] for s in r["subs"]) * 1e3
        offered = args.sources * r["rate"]
        per_s = acc / (r["send_s"] + r["drain"])
        if r["label"].startswith("floor"):
            floor_rate[r["rate"]] = per_s
            target = "-"
        elif offered > 15000:           # more offered than the target: what is accepted is the capacity
            target = f">= 15,000 accepted/s: {'met' if per_s >= 15000 else 'NOT met'}"
        else:
            target = f"no backlog (drained <= 1 s): {'met' if r['drain'] <= 1.0 else 'NOT met'}"
        vs = per_s / floor_rate[r["rate"]] if r["rate"] in floor_rate else 1.0
        print(f"| {offered:,.0f}/s | {r['label']} | {r['sent']:,} | {r['sent'] / r['send_s']:,.0f} | {acc:,} | {rej:,} "
              f"| {per_s:,.0f} | {vs:.2f} | {r['drain']:.1f} "
              f"| {r['published']:,} "
              f"| {min(fr):,}-{max(fr):,} | {gaps:,} | {p50:.2f} / {p99:.2f} | {r['cpu'] * 100:.0f}% "
              f"| {r['rss0']:.1f} / {r['rss_max']:.1f} / {r['rss_end']:.1f} | {r['slope']:+.2f} | {target} |")
    main_row = rows[-1]
    print("\nServer RSS over the posing run:\n")
    print("| t (s) | RSS (MB) | CPU s |")
    print("|---:|---:|---:|")
    samples = main_row["samples"]
    step = max(1, len(samples) // 12)
    for t, rss, cpu in samples[::step] + ([samples[-1]] if (len(samples) - 1) % step else []):
        print(f"| {t:.0f} | {rss / 2**20:.1f} | {cpu:.1f} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--role", choices=["sender", "subscriber"])
    p.add_argument("--seconds", type=float, default=30.0, help="posing run length (default 30)")
    p.add_argument("--minutes", type=float, default=None, help="posing run length in minutes (overrides --seconds)")
    p.add_argument("--baseline-seconds", type=float, default=10.0, help="floor run length (default 10)")
    p.add_argument("--sources", type=int, default=20)
    p.add_argument("--rate", type=float, default=250.0, help="Hz per source (--role sender)")
    p.add_argument("--rates", default="250,750,1000", help="Hz per source, one pair of runs each (default 250,750,1000)")
    p.add_argument("--subscribers", type=int, default=10)
    p.add_argument("--sample-every", type=float, default=1.0)
    p.add_argument("--shared", default=None)
    for k in ("events", "poses", "commands", "name", "spec", "ready", "stop"):
        p.add_argument(f"--{k}")
    args = p.parse_args(argv)
    if args.role == "sender":
        return sender(args)
    if args.role == "subscriber":
        return subscriber(args)
    seconds = args.minutes * 60 if args.minutes else args.seconds
    args.rate_list = [float(x) for x in args.rates.split(",")]
    args.load_before = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        spec, ch, desc = character_spec(find_shared(args.shared), tmp)
        name = spec.split("=")[0] if "=" in spec else spec
        rows = []
        floor_cmd = [sys.executable, str(HERE / "bench_latency.py"), "--serve-floor"]
        for rate, label, cmd, secs in [(rate, *run_) for rate in args.rate_list for run_ in (
                ("floor (fixed pose)", floor_cmd, min(args.baseline_seconds, seconds)),
                ("posing server", None, seconds))]:
            with LocalServer("--character", spec, command=cmd) as server:
                r = run(server, spec, name, args, secs, tmp, label, rate)
                st = r["status"]
                r["accepted"] = st["counters"].get("accepted", 0)
                r["published"] = st["counters"].get("published", 0)
                rows.append(r)
    report(rows, desc, args, seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
