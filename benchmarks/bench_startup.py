"""Start-up: what a user waits for before sketchx does anything (issue 25, item 1).

Each row is a fresh process; its CPU time (user + sys, of the process and its children) and
wall time are measured beside a floor from the same run, ``python -c "import numpy"``.
Targets: ``sketchx --help`` <= 3x the floor's CPU; a first ``sketchx demo --headless`` on a
fresh kernel cache <= 2x the CPU of a warm one (the ratio is what this shared machine can
check; absolute numbers move with its load).

In the source tree (``PYTHONPATH``), a fresh cache is an empty ``NUMBA_CACHE_DIR`` (numba
looks there first; without it, the kernels are cached beside ``core/kernels/*.py`` or, when
that is not writable, in numba's user cache, ``$XDG_CACHE_HOME/numba``): the kernels compile.
With ``--fresh-venv`` the rows a user meets are added: a new virtualenv, the README's
``pip install .`` (which compiles the kernels into the package it builds: ``setup.py``), then
its ``sketchx demo --headless`` -- the first run, and warm ones -- with an empty user cache
and data folder. Run:
``python benchmarks/bench_startup.py [--rounds 5] [--demo-rounds 3] [--fresh-venv]``.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HELP_TARGET = 3.0     # sketchx --help, x the floor's CPU
FIRST_DEMO_TARGET = 2.0   # first demo --headless on a fresh cache, x a warm one's CPU


def run(argv: list[str], env: dict | None = None, cwd=ROOT) -> tuple[float, float]:
    """(CPU s, wall s) of one process running ``argv`` (it must exit 0)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       text=True, timeout=1200)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {r.returncode}: {r.stderr.strip()[-400:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def median_run(argv, rounds, env=None, cwd=ROOT) -> tuple[float, float]:
    runs = [run(argv, env, cwd) for _ in range(rounds)]
    return statistics.median(c for c, _ in runs), statistics.median(w for _, w in runs)


def fresh_venv_rows(rounds: int) -> tuple[list, float]:
    """(rows, first / warm CPU) of a fresh install: ``python -m venv``, ``pip install ROOT``
    (the README's command), then its ``sketchx demo --headless`` from an empty folder with an
    empty user cache and data folder (no ``PYTHONPATH``, no ``NUMBA_CACHE_DIR``)."""
    with tempfile.TemporaryDirectory(prefix="sketchx-venv-") as tmp:
        tmp = Path(tmp)
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR", "VIRTUAL_ENV")}
        env.update(XDG_CACHE_HOME=str(tmp / "cache"), XDG_DATA_HOME=str(tmp / "data"))
        base = getattr(sys, "_base_executable", sys.executable)
        subprocess.run([base, "-m", "venv", str(tmp / "venv")], check=True, env=env)
        pip = [str(tmp / "venv" / "bin" / "python"), "-m", "pip", "install", "--quiet", str(ROOT)]
        build = ROOT / "build"
        had_build = build.exists()
        install = run(pip, env, cwd=tmp)
        if not had_build:
            shutil.rmtree(build, ignore_errors=True)        # (the in-tree build pip left)
        work = tmp / "work"
        work.mkdir()
        demo = [str(tmp / "venv" / "bin" / "sketchx"), "demo", "--headless"]
        first = run(demo, env, cwd=work)
        warm = median_run(demo, rounds, env, cwd=work)
    ratio = first[0] / warm[0]
    return [("fresh venv: pip install . (compiles the kernels)", *install, "-"),
            ("fresh venv: sketchx demo --headless, warm", *warm, "1.00x warm"),
            ("fresh venv: sketchx demo --headless, first", *first, f"{ratio:.2f}x warm")], ratio


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5, help="runs of each short row (median)")
    ap.add_argument("--demo-rounds", type=int, default=3, help="runs of the warm demo row (median)")
    ap.add_argument("--fresh-venv", action="store_true",
                    help="also install into a fresh virtualenv (pip install .) and time its first demo")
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
        rows.append(("source tree: sketchx demo --headless, warm cache", *warm, f"{warm[0] / floor[0]:.1f}x floor"))
        rows.append(("source tree: demo --headless, fresh cache (compiles)", *first, f"{first_ratio:.2f}x warm"))
    venv_ratio = None
    if a.fresh_venv:
        venv_rows, venv_ratio = fresh_venv_rows(a.demo_rounds)
        rows.extend(venv_rows)

    width = max(len(r[0]) for r in rows)
    print(f"{'process':<{width}}  {'CPU s':>7}  {'wall s':>7}  ratio")
    for name, cpu, wall, ratio in rows:
        print(f"{name:<{width}}  {cpu:7.3f}  {wall:7.3f}  {ratio}")
    print()
    print(f"target: sketchx --help <= {HELP_TARGET:.0f}x floor CPU: {help_ratio:.2f}x "
          f"({'met' if help_ratio <= HELP_TARGET else 'NOT met'})")
    if venv_ratio is not None:
        print(f"target: first demo --headless on a fresh install <= {FIRST_DEMO_TARGET:.0f}x a warm one's CPU: "
              f"{venv_ratio:.2f}x ({'met' if venv_ratio <= FIRST_DEMO_TARGET else 'NOT met'})")
    print(f"source tree, no install: first demo on an empty kernel cache: {first_ratio:.2f}x a warm one's CPU "
          f"(the kernels compile: the install compiles them ahead)")
    print(f"compiling the kernels: {cold[0] - hot[0]:.1f} s of CPU more than loading them")
    return 0


if __name__ == "__main__":
    sys.exit(main())
