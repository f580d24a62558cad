"""Start-up: what a user waits for before sketchx does anything (issue 25, item 1).

Each row is a fresh process; its CPU time (user + sys, of the process and its children) and
wall time are measured beside a floor from the same run, ``python -c "import numpy"``.
Targets: ``sketchx --help`` <= 3x the floor's CPU; a first ``sketchx demo --headless`` on a
fresh kernel cache <= 2x the CPU of a warm one (the ratio is what this shared machine can
check; absolute numbers move with its load).

A fresh cache is an empty ``NUMBA_CACHE_DIR`` (numba looks there first; without it, the
kernels are cached beside ``core/kernels.py`` or, when that is not writable, in numba's user
cache, ``$XDG_CACHE_HOME/numba``). Run:
``python benchmarks/bench_startup.py [--rounds 5] [--demo-rounds 3]``.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HELP_TARGET = 3.0     # sketchx --help, x the floor's CPU
FIRST_DEMO_TARGET = 2.0   # first demo --headless on a fresh cache, x a warm one's CPU


def run(argv: list[str], env: dict | None = None) -> tuple[float, float]:
    """(CPU s, wall s) of one process running ``argv`` (it must exit 0)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       text=True, timeout=600)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {r.returncode}: {r.stderr.strip()[-400:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def median_run(argv, rounds, env=None) -> tuple[float, float]:
    runs = [run(argv, env) for _ in range(rounds)]
    return statistics.median(c for c, _ in runs), statistics.median(w for _, w in runs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5, help="runs of each short row (median)")
    ap.add_argument("--demo-rounds", type=int, default=3, help="runs of the warm demo row (median)")
    a = ap.parse_args(argv)

    py = sys.executable
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    sketchx = [py, "-m", "sketchx"]
    warm_kernels = [py, "-c", "from core.kernels import warm; warm()"]
    demo = [*sketchx, "demo", "--headless"]
    rows = []                         # (name, cpu, wall, ratio text)

    floor = median_run([py, "-c", "import numpy"], a.rounds, env)
    rows.append(('floor: python -c "import numpy"', *floor, "1.00x floor"))
    for name, cmd in (("sketchx --help", [*sketchx, "--help"]),
                      ("sketchx --version", [*sketchx, "--version"]),
                      ("sketchx demo --help", [*sketchx, "demo", "--help"]),
                      ("import core.posing (nothing compiled)", [py, "-c", "import core.posing"])):
        cpu, wall = median_run(cmd, a.rounds, env)
        rows.append((name, cpu, wall, f"{cpu / floor[0]:.2f}x floor"))
    help_ratio = rows[1][1] / floor[0]

    with tempfile.TemporaryDirectory(prefix="sketchx-numba-") as kcache, \
            tempfile.TemporaryDirectory(prefix="sketchx-numba-") as dcache:
        kenv = dict(env, NUMBA_CACHE_DIR=kcache)
        cold = run(warm_kernels, kenv)
        hot = median_run(warm_kernels, a.rounds, kenv)
        rows.append(("kernels.warm(), fresh cache (compiles)", *cold, f"{cold[0] / floor[0]:.1f}x floor"))
        rows.append(("kernels.warm(), cached (loads)", *hot, f"{hot[0] / floor[0]:.1f}x floor"))
        denv = dict(env, NUMBA_CACHE_DIR=dcache)
        first = run(demo, denv)
        warm = median_run(demo, a.demo_rounds, denv)
        first_ratio = first[0] / warm[0]
        rows.append(("sketchx demo --headless, warm cache", *warm, f"{warm[0] / floor[0]:.1f}x floor"))
        rows.append(("sketchx demo --headless, fresh cache", *first, f"{first_ratio:.2f}x warm"))

    width = max(len(r[0]) for r in rows)
    print(f"{'process':<{width}}  {'CPU s':>7}  {'wall s':>7}  ratio")
    for name, cpu, wall, ratio in rows:
        print(f"{name:<{width}}  {cpu:7.3f}  {wall:7.3f}  {ratio}")
    print()
    print(f"target: sketchx --help <= {HELP_TARGET:.0f}x floor CPU: {help_ratio:.2f}x "
          f"({'met' if help_ratio <= HELP_TARGET else 'NOT met'})")
    print(f"target: first demo --headless <= {FIRST_DEMO_TARGET:.0f}x a warm one's CPU: {first_ratio:.2f}x "
          f"({'met' if first_ratio <= FIRST_DEMO_TARGET else 'NOT met'})")
    print(f"compiling the kernels: {cold[0] - hot[0]:.1f} s of CPU more than loading them")
    return 0


if __name__ == "__main__":
    sys.exit(main())
