"""Cost of ARKit's 52 blendshape curves of one pose (``core.blendshapes.BlendRig.curves``).

The server computes them for every pose frame while someone subscribes to ``blend/`` (the VMC
bridge does by default), so they ride on the per-sample path: this prints their median cost on
the default head beside, in the same rounds, a canvas stroke sample -> pose
(``PosingSession.apply``, the work they follow) and a numpy no-op floor. Target: the curves
cost at most a quarter of a canvas sample's apply (measured ratio, same run). Run:
``python benchmarks/bench_blendshapes.py [--rounds 7]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_core import canvas_events, timed  # noqa: E402
from core.blendshapes import BlendRig  # noqa: E402
from core.posing import PosingSession  # noqa: E402

#: The curves' cost as a fraction of one canvas sample -> pose, at most.
TARGET_FRACTION = 0.25


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args(argv)
    from characters import load_character
    character = load_character("default")
    session = PosingSession(character)
    events = canvas_events(character, strokes=20, samples=60)
    poses = []
    for ev in events:
        pose = session.apply(ev)
        if pose is not None:
            poses.append(np.asarray(pose.positions, dtype=np.float64))
    blend = BlendRig(character)
    x = np.zeros(3)
    rows = {"noop": [], "apply": [], "curves": []}
    for _ in range(args.rounds):
        rows["noop"].append(timed(lambda _: x + 0.0, range(20000)))
        session.reset()
        rows["apply"].append(timed(session.apply, events))
        rows["curves"].append(timed(blend.curves, poses))
    med = statistics.median
    fraction = med([c / a for c, a in zip(rows["curves"], rows["apply"])])
    load = " / ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"# ARKit curves of one pose, default head ({len(character.rig)} joints), one thread; "
          f"{args.rounds} rounds; load average {load}")
    print(f"| {'measure':<36} | {'median us':>9} | {'ratio':>22} |")
    print(f"|{'-' * 38}|{'-' * 11}|{'-' * 24}|")
    print(f"| {'floor: numpy no-op':<36} | {med(rows['noop']):9.2f} | {'':>22} |")
    print(f"| {'canvas stroke sample -> pose':<36} | {med(rows['apply']):9.2f} | {'':>22} |")
    verdict = "ok" if fraction <= TARGET_FRACTION else "OVER"
    print(f"| {'52 curves of the pose':<36} | {med(rows['curves']):9.2f} | "
          f"{f'{fraction:.2f} x apply (<= {TARGET_FRACTION}) {verdict}':>22} |")
    return 0 if fraction <= TARGET_FRACTION else 1


if __name__ == "__main__":
    raise SystemExit(main())
