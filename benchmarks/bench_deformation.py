"""How well the faces deform (issue "Faces that deform well"): per-edge stretch and folds.

For each head -- the default, and from ``../shared/assets`` Lee Perry-Smith, MakeHuman and
MediaPipe, rigged by the project's importers -- and for the standard expressions
(``characters/expressions.py``) and the bundled demo session's canvas strokes (every live
pose, sample by sample; the worst is reported), the skinned mesh is measured with
``core.deformation.MeshGauge``: edge stretch max(L/L0, L0/L) -- its maximum and 99.9th
percentile -- and the number of flipped triangles. Side by side:

- **before**: the earlier weights (default head: the distance falloffs of generator
  version 1; other heads: geodesic automatic weights) and the paper's method as written (no
  reach limits, the jaw translates);
- **weights**: the new weights (biharmonic, libigl) with the paper's method;
- **after**: the new weights, the reach limits and the hinged jaw (what the project runs).
- with ``--bbw``: libigl's bounded biharmonic weights on Lee Perry-Smith too (slow, ~20 s).

Targets (default, Lee Perry-Smith and MakeHuman): 0 flipped triangles, max stretch <= 4, 99.9th
percentile <= 1.8. Then the **range** table: each expression drawn to its canvas's edge
(``characters.expressions.EXPRESSIONS``), how far it moves the face in mm at an adult's size
(``expression_range``: lips apart, mouth corners up / out / down, brows up, lids down, the jaw's
angle) beside that pose's stretch and flips, against ``RANGE_TARGETS`` (issue 24). Geometry,
not timing: the numbers do not depend on the machine.
Run: ``python benchmarks/bench_deformation.py [--shared ../shared] [--bbw] [--range-only]``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from characters.autoweights import auto_weights  # noqa: E402
from characters.expressions import (EXPRESSIONS, RANGE_TARGETS, expression_range, load_heads,  # noqa: E402
                                    pose_expression)
from core.character import Character  # noqa: E402
from core.deformation import MeshGauge  # noqa: E402
from core.events import event_from_dict  # noqa: E402
from core.posing import PosingSession, SessionOptions  # noqa: E402
from core.skinning import skin  # noqa: E402

PAPER = SessionOptions(reach=False, hinges=False)
TARGET_MAX, TARGET_P999 = 4.0, 1.8
TARGET_HEADS = ("default", "Lee Perry-Smith", "MakeHuman")


def with_weights(ch: Character, weights) -> Character:
    return Character(ch.name, ch.vertices, ch.faces, ch.rig, weights, ch.setup, ch.metadata)


def earlier_weights(label: str, ch: Character, method: str = "geodesic"):
    if label == "default":
        from characters.default_head.weights import falloff_weights
        return falloff_weights(ch.vertices, ch.rig.rest_positions)
    radii = {}
    box = ch.metadata.get("face_box")
    if box is not None:                                  # the auto-rig's jaw radius
        from characters.autorig import JAW_RADIUS
        radii = {"jaw": JAW_RADIUS * box["height"]}
    return auto_weights(ch.vertices, ch.faces, ch.rig.rest_positions, ch.rig.parents,
                        names=ch.rig.joint_names, radii=radii, method=method)


def session_events():
    from sketchx.demo_session import load_demo_events
    return [d for d in load_demo_events() if d["kind"] == "command" or d.get("surface") == "canvas"]


def measure_session(ch, gauge, options, events):
    """Worst (max stretch, 99.9th percentile, flips) over every live pose of the canvas strokes."""
    s = PosingSession(ch, options)
    worst = np.zeros(3)
    for d in events:
        d = dict(d, character=ch.name)
        pose = s.apply(event_from_dict(d))
        if pose is not None:
            m = gauge.measure(skin(ch, pose.positions, pose.rotations))
            worst = np.maximum(worst, [m.max_stretch, m.stretch_percentile(99.9), m.flips])
    return worst


def measure_expression(ch, gauge, options, expression):
    pose = pose_expression(PosingSession(ch, options), expression)
    m = gauge.measure(skin(ch, pose.positions, pose.rotations))
    return np.array([m.max_stretch, m.stretch_percentile(99.9), m.flips])


def range_table(heads, options=None) -> list:
    """Print the range table; returns the range targets not met ([(head, expression, what)])."""
    print("# range: each expression drawn to the canvas's edge, mm at an adult's size (target in brackets)")
    print("| head | expression | reached (target) | max / p99.9 / flips | limited |")
    print("|---|---|---|---|---|")
    missed = []
    for label, ch, _ in heads:
        gauge = MeshGauge(ch.vertices, ch.faces)
        session = PosingSession(ch, options or SessionOptions())
        for name, want in RANGE_TARGETS.items():
            pose = pose_expression(session, EXPRESSIONS[name])
            got = expression_range(ch, pose)
            m = gauge.measure(skin(ch, pose.positions, pose.rotations))
            cells = []
            for what, target in want.items():
                unit = "deg" if what == "jaw angle" else "mm"
                ok = got[what] >= target
                cells.append(f"{what} {got[what]:.1f} ({target:g} {unit}){'' if ok else ' short'}")
                if not ok:
                    missed.append((label, name, what))
            limited = ", ".join(f"{k} {v:.2f}" for k, v in sorted(session.limited.items())) or "-"
            print(f"| {label} | {name} | {'; '.join(cells)} | {m.max_stretch:5.2f} / "
                  f"{m.stretch_percentile(99.9):4.2f} / {m.flips:3d} | {limited} |")
    print()
    return missed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--shared", default=str(ROOT.parent / "shared"))
    parser.add_argument("--bbw", action="store_true", help="also bounded biharmonic weights on Lee Perry-Smith")
    parser.add_argument("--range-only", action="store_true", help="only the range table and the 'after' targets")
    args = parser.parse_args(argv)
    heads = load_heads(args.shared)
    missed = range_table(heads)
    events = session_events()
    configs = (["after"] if args.range_only else ["before", "weights", "after"]) + (["bbw"] if args.bbw else [])
    head = "| head | case | " + " | ".join(f"{c}: max / p99.9 / flips" for c in configs) + " |"
    print("# edge stretch max(L/L0, L0/L) (max, 99.9th percentile) and flipped triangles")
    print(head)
    print("|" + "---|" * (2 + len(configs)))
    failures = []
    for label, ch, _ in heads:
        gauge = MeshGauge(ch.vertices, ch.faces)
        chars = {"before": (None if args.range_only else with_weights(ch, earlier_weights(label, ch)), PAPER),
                 "weights": (ch, PAPER), "after": (ch, SessionOptions())}
        if args.bbw:
            chars["bbw"] = ((with_weights(ch, earlier_weights(label, ch, "bbw")) if label == "Lee Perry-Smith"
                             else ch), SessionOptions())
        cases = [("demo canvas strokes (worst live pose)", lambda c, o: measure_session(c, gauge, o, events))]
        cases += [(name, lambda c, o, e=e: measure_expression(c, gauge, o, e)) for name, e in EXPRESSIONS.items()]
        for case, run in cases:
            cells = []
            for cfg in configs:
                c, o = chars[cfg]
                mx, p, flips = run(c, o)
                cells.append(f"{mx:5.2f} / {p:4.2f} / {int(flips):3d}")
                if cfg == "after" and label in TARGET_HEADS and (
                        flips > 0 or mx > TARGET_MAX or p > TARGET_P999):
                    failures.append(f"{label}: {case}")
            print(f"| {label} | {case} | " + " | ".join(cells) + " |")
    print()
    print(f"targets ({', '.join(TARGET_HEADS)}; 'after'): 0 flips, max <= {TARGET_MAX}, p99.9 <= {TARGET_P999}: "
          + ("met" if not failures else "NOT met for " + "; ".join(failures)))
    print("range targets: " + ("met" if not missed else
                               f"{len(missed)} not met: " + "; ".join(f"{h} {e} ({w})" for h, e, w in missed)))
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
