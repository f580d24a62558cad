"""Cost of one stroke sample -> updated pose in the mapping core (issue "Mapping core").

On the Lee Perry-Smith head (17,684 triangles) with the project's 29-joint rig: the median
time of ``PosingSession.apply`` for mesh and canvas stroke samples, beside a floor measured
in the same run (one direct embreex ray query and one numpy no-op). Targets (issue
"Hardening", item 7): canvas <= 12 us and mesh <= 20 us against a 1.5 us floor, i.e. at most
8x and 13.3x the floor measured in the same run (the ratio is what this shared machine can
check; absolute numbers move with its load). Run:
``python benchmarks/bench_core.py [--shared ../shared] [--rounds 7]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.events import StrokeSample  # noqa: E402
from core.posing import PosingSession  # noqa: E402


#: The floor the targets were set against (us): 12 us canvas, 20 us mesh at this floor.
FLOOR_US = 1.5


def load_head(shared: Path):
    path = shared / "assets" / "lee-perry-smith" / "LeePerrySmith.glb"
    if path.exists():
        from characters.autorig import lee_perry_smith_character
        return lee_perry_smith_character(path), "Lee Perry-Smith (17,684 triangles)"
    from characters import load_character
    print(f"note: {path} not found; measuring on the default character instead")
    c = load_character("default")
    return c, f"default character ({len(c.faces)} triangles)"


def timed(fn, items, repeat=1):
    """Median us of fn(item) over items."""
    out = []
    pc = time.perf_counter_ns
    for _ in range(repeat):
        for it in items:
            t0 = pc()
            fn(it)
            out.append(pc() - t0)
    return statistics.median(out) / 1000.0


def floor_us(caster, calls: int = 20000) -> tuple:
    """(ray, no-op) median us: one embreex 1-ray query on ``caster``'s scene and a numpy
    no-op -- the floor the issue's targets are stated against (``FLOOR_US`` on a quiet
    machine); measured beside every path, since the machine's speed drifts."""
    scene = caster._scene
    o = np.array([[0.0, 0.0, 10.0]], dtype=np.float32)
    d = np.array([[0.0, 0.0, -1.0]], dtype=np.float32)
    x = np.zeros(3)
    items = range(calls)
    return timed(lambda _: scene.run(o, d), items), timed(lambda _: x + 0.0, items)


def canvas_events(character, strokes=40, samples=120):
    evs = []
    canvases = [c for c in character.setup.canvases]
    for s in range(strokes):
        c = canvases[s % len(canvases)]
        x = np.linspace(0.05, 0.95, samples)
        y = 0.5 + 0.3 * np.sin(x * np.pi + s)
        for i in range(samples):
            evs.append(StrokeSample(t=s + i / 240, stroke=s, surface="canvas", canvas=c.name,
                                    phase="down" if i == 0 else "up" if i == samples - 1 else "move",
                                    x=float(x[i]), y=float(y[i])))
    return evs


def mesh_events(character, strokes=40, samples=120):
    evs = []
    names = [r.name for r in character.setup.regions]
    rest = character.rig.rest_positions
    for s in range(strokes):
        idx = character.region_joint_indices(names[s % len(names)])
        a, b = rest[idx[0]], rest[idx[-1]]
        if len(idx) == 1:
            a, b = a - [0.02 * character.scale, 0, 0], a + [0.02 * character.scale, 0, 0]
        for i in range(samples):
            p = a + (b - a) * i / (samples - 1) + np.array([0, 0.01 * character.scale * np.sin(i / 9), 0])
            evs.append(StrokeSample(t=s + i / 240, stroke=1000 + s, surface="mesh",
                                    phase="down" if i == 0 else "up" if i == samples - 1 else "move",
                                    origin=(float(p[0]), float(p[1]), float(p[2]) + 10 * character.scale),
                                    direction=(0.0, 0.0, -1.0)))
    return evs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--rounds", type=int, default=7,
                    help="rounds of floor, canvas and mesh measured in turn (default 7)")
    args = ap.parse_args(argv)
    character, label = load_head(args.shared)
    session = PosingSession(character)
    canvas_ev, mesh_ev = canvas_events(character), mesh_events(character)
    rows = {k: [] for k in ("ray", "noop", "canvas", "mesh")}
    # The machine's speed drifts (shared VM): each round measures the floor and both paths
    # back to back, and a path's ratio is taken to the floor of its own round.
    for _ in range(args.rounds):
        ray, noop = floor_us(session.caster)
        rows["ray"].append(ray)
        rows["noop"].append(noop)
        session.reset()
        rows["canvas"].append(timed(session.apply, canvas_ev))
        session.reset()
        rows["mesh"].append(timed(session.apply, mesh_ev))
    floors = [a + b for a, b in zip(rows["ray"], rows["noop"])]
    med = statistics.median

    load = " / ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"# one stroke sample -> updated pose, {label}, {len(character.rig)} joints, one thread; "
          f"{args.rounds} rounds (floor, canvas, mesh in turn; medians over rounds); load average {load}")
    print(f"| {'measure':<38} | {'median us':>9} | {'x floor':>7} | {'target':>22} |")
    print(f"|{'-' * 40}|{'-' * 11}|{'-' * 9}|{'-' * 24}|")
    table = [("floor: embreex 1-ray query", med(rows["ray"]), None, None),
             ("floor: numpy no-op", med(rows["noop"]), None, None),
             ("floor: ray + no-op", med(floors), None, None),
             ("canvas stroke sample -> pose", med(rows["canvas"]),
              med([c / f for c, f in zip(rows["canvas"], floors)]), 12.0),
             ("mesh stroke sample -> pose", med(rows["mesh"]),
              med([m / f for m, f in zip(rows["mesh"], floors)]), 20.0)]
    for name, us, ratio, target in table:
        tgt = ""
        if target:
            limit = target / FLOOR_US
            tgt = f"<= {limit:.1f}x: {'met' if ratio <= limit else 'NOT met'}"
        print(f"| {name:<38} | {us:>9.2f} | {'' if ratio is None else f'{ratio:.1f}':>7} | {tgt:>22} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
