"""The demo session bundled with ``sketchx demo``: a few seconds of sketching on the default
character, written as our own JSON-lines events (``docs/events.md``).

It exercises every surface: strokes on several 2D canvases (brows, lids, lips, jaw, the nose's
side canvas), on the mesh (a camera in front of the face, upper lip and a cheek), on a billboard
(the nose pulled out of the face by a further curve), a displacement change and a saved pose.

The bundled file ``sketchx/data/demo_session.jsonl`` is what this module writes
(``python -m sketchx.demo_session``); a test checks the two stay the same byte for byte.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
DEMO_SESSION = DATA / "demo_session.jsonl"
RATE = 240.0                         # samples per second, like a pen tablet


class _Clock:
    def __init__(self):
        self.t = 0.0

    def tick(self, dt=1.0 / RATE) -> float:
        self.t = round(self.t + dt, 6)
        return self.t


def _phases(n):
    return ["down"] + ["move"] * (n - 2) + ["up"]


def _canvas_stroke(clock, stroke, canvas, xs, ys, pressure=0.6):
    out = []
    for phase, x, y in zip(_phases(len(xs)), xs, ys):
        out.append({"t": clock.tick(), "kind": "sample", "stroke": stroke, "phase": phase,
                    "surface": "canvas", "canvas": canvas, "x": round(float(x), 6),
                    "y": round(float(y), 6), "pressure": pressure, "source": "demo-pen"})
    clock.tick(0.25)
    return out


def _ray_stroke(clock, stroke, points, surface="mesh", view=(0.0, 0.0, -1.0), **extra):
    v = np.asarray(view, dtype=float)
    out = []
    for phase, p in zip(_phases(len(points)), points):
        o = np.asarray(p) - v * 0.5                        # a camera half a metre away
        ev = {"t": clock.tick(), "kind": "sample", "stroke": stroke, "phase": phase,
              "surface": surface, "origin": [round(float(c), 6) for c in o],
              "direction": [float(c) for c in v], "pressure": 0.6, "source": "demo-mouse"}
        ev.update(extra)
        out.append(ev)
    clock.tick(0.25)
    return out


def _command(clock, command, **args):
    return {"t": clock.tick(0.1), "kind": "command", "command": command, "source": "demo-ui", **args}


def build_demo_events(character) -> list:
    """The demo session's events for the default character (deterministic)."""
    clock = _Clock()
    rest = character.rig.rest_positions
    joint = {n: rest[i] for i, n in enumerate(character.rig.joint_names)}
    ev = []
    n = 48
    x = np.linspace(0.04, 0.96, n)
    arch = 0.55 + 0.4 * np.sin(x * math.pi)                 # raised, arched brows
    ev += _canvas_stroke(clock, 1, "brow_l", x, arch)
    ev += _canvas_stroke(clock, 2, "brow_r", x, arch)
    ev += _canvas_stroke(clock, 3, "lid_l", x, 0.35 + 0.1 * np.sin(x * math.pi))
    ev += _canvas_stroke(clock, 4, "lid_r", x, 0.35 + 0.1 * np.sin(x * math.pi))
    ev += _canvas_stroke(clock, 5, "lip_lower", x, 0.25 - 0.15 * np.sin(x * math.pi))
    ev += _canvas_stroke(clock, 6, "jaw", np.full(n, 0.5), np.linspace(0.55, 0.05, n))
    d = [0.012, 0.03, 0.012]                                # let the jaw drop further
    ev.append(_command(clock, "set_displacement", region="jaw", d=d))
    # On the mesh: the upper lip lifted a little at its middle, seen from the front.
    lip = np.array([joint["lip_upper_r"], joint["lip_upper_mid"], joint["lip_upper_l"]])
    t = np.linspace(0, 2, 40)
    pts = np.array([np.interp(t, [0, 1, 2], lip[:, k]) for k in range(3)]).T
    pts[:, 1] += 0.004 * np.sin(t / 2 * math.pi)
    ev += _ray_stroke(clock, 7, pts)
    cheek = np.array([joint["cheek_l_inner"], joint["cheek_l_outer"]])
    pts = cheek[0] + np.linspace(0, 1, 30)[:, None] * (cheek[1] - cheek[0]) + [0, 0.006, 0]
    ev += _ray_stroke(clock, 8, pts)
    # The jaw's side canvas, seen from the character's left: the chin pushed a little forward.
    ev += _canvas_stroke(clock, 9, "jaw_side", np.full(n, 0.35), np.linspace(0.6, 0.3, n))
    # A billboard facing the left side; a first curve shapes the nose, a further one pulls it out.
    nose = np.array([joint["nose_r"], joint["nose_tip"], joint["nose_l"]])
    centre = nose.mean(axis=0)
    side = (-1.0, 0.0, 0.0)
    bb = {"point": [round(float(c), 6) for c in centre], "normal": [1.0, 0.0, 0.0]}
    prof = centre + np.linspace(-1, 1, 30)[:, None] * np.array([0.0, 0.012, 0.004])
    ev += _ray_stroke(clock, 10, prof, surface="billboard", view=side, billboard=bb, region="nose")
    ev += _ray_stroke(clock, 11, prof + [0.0, 0.0, 0.006], surface="billboard", view=side, region="nose")
    ev.append(_command(clock, "save_pose", name="demo-surprise"))
    return ev


def write_demo_session(path: Path = DEMO_SESSION, character=None) -> Path:
    if character is None:
        from characters import load_character
        character = load_character("default")
    path.parent.mkdir(parents=True, exist_ok=True)
    from files.atomic import write_bytes_atomic
    lines = [json.dumps(e, sort_keys=True, separators=(",", ":")) for e in build_demo_events(character)]
    write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())
    return path


def load_demo_events() -> list:
    """The bundled demo session as event dicts."""
    with open(DEMO_SESSION) as f:
        return [json.loads(line) for line in f if line.strip()]


if __name__ == "__main__":  # pragma: no cover
    print(write_demo_session(Path(sys.argv[1]) if len(sys.argv) > 1 else DEMO_SESSION))
