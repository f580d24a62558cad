"""A standard set of facial expressions, as strokes on the default setup's front canvases.

Each expression moves a few regions; each region's joints get an offset from their rest place
**in canvas units** (the canvas's [0, 1]² spans the region's deformation space B), so the same
expression retargets to every character with the default's region and canvas names (the
default head, any head rigged by :func:`characters.autorig.auto_face_rig`, the MakeHuman face).
:func:`expression_strokes` turns an expression into stroke samples for a posing session: each
region gets one stroke whose eq. 1 edit points land on the wanted canvas points, so the pose
goes through the same path as a pen's (map M, ray cast, reach limits, hinges).

Used by ``benchmarks/bench_deformation.py`` and the contact sheet ``docs/images/expressions.png``
(``python -m characters.expressions``).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from core.mapping import CanvasFrame

from .canvas_strokes import canvas_stroke

#: name -> {region: per-joint (dx, dy) canvas offsets from rest, in region order}. Region joints
#: run from the character's right to its left (increasing X: the viewer's left to right).
#: The gestures the studio teaches, drawn to the canvas's edge (an offset past it is clamped
#: there): the full range of each expression.
EXPRESSIONS = {
    "brows up": {
        "brow_r": [(0.0, 1.0), (0.0, 1.0), (0.0, 1.0)],
        "brow_l": [(0.0, 1.0), (0.0, 1.0), (0.0, 1.0)],
    },
    "brows down": {
        "brow_r": [(0.0, -0.10), (0.0, -0.20), (0.05, -0.30)],
        "brow_l": [(-0.05, -0.30), (0.0, -0.20), (0.0, -0.10)],
    },
    "smile": {
        "mouth_corners": [(-0.1, 1.0), (0.0, 0.0), (0.1, 1.0)],
        "cheek_r": [(0.0, 0.25), (0.0, 0.30)],
        "cheek_l": [(0.0, 0.30), (0.0, 0.25)],
        "lip_upper": [(0.0, 0.12), (0.0, 0.08), (0.0, 0.12)],
    },
    "frown": {
        "mouth_corners": [(0.0, -0.35), (0.0, 0.0), (0.0, -0.35)],
        "lip_lower": [(0.0, 0.05), (0.0, 0.10), (0.0, 0.05)],
        "brow_r": [(0.0, 0.0), (0.0, -0.10), (0.05, -0.25)],
        "brow_l": [(-0.05, -0.25), (0.0, -0.10), (0.0, 0.0)],
    },
    "jaw open": {
        "jaw": [(0.0, -1.0)],
    },
    "surprise": {
        "brow_r": [(0.0, 1.0), (0.0, 1.0), (0.0, 1.0)],
        "brow_l": [(0.0, 1.0), (0.0, 1.0), (0.0, 1.0)],
        "jaw": [(0.0, -1.0)],
    },
    "lids closed": {
        "lid_r": [(0.0, -1.0), (0.0, -1.0), (0.0, -1.0)],
        "lid_l": [(0.0, -1.0), (0.0, -1.0), (0.0, -1.0)],
    },
    "sneer": {
        "lip_upper": [(0.0, 0.32), (0.0, 0.15), (0.0, 0.04)],
        "nose": [(0.0, 0.20), (0.0, 0.06), (0.0, 0.02)],
        "cheek_r": [(0.0, 0.30), (0.0, 0.35)],
        "brow_r": [(0.0, -0.05), (0.0, -0.12), (0.04, -0.25)],
    },
}

#: The range each expression should reach on an adult face (mm; ``expression_range``'s keys).
RANGE_TARGETS = {
    "brows up": {"brows up": 10.0},
    "smile": {"corners up": 10.0, "corners out": 5.0},
    "frown": {"corners down": 4.0},
    "jaw open": {"lips apart": 15.0, "jaw angle": 20.0},
    "surprise": {"brows up": 10.0, "lips apart": 15.0},
    "lids closed": {"lids down": 8.0},
}
#: An adult's distance between the eyes' centres (mm): the ruler of :func:`mm_per_unit`.
EYE_TO_EYE_MM = 63.0


def rest_canvas_points(session, region: str, canvas: str | None = None) -> np.ndarray:
    """(t, 2) the canvas coordinates of a region's rest joints (M inverted)."""
    ch = session.character
    c = ch.setup.canvas(canvas or region)
    frame = CanvasFrame(c.view, c.up)
    a, f = frame.map_coefficients(session.deformation_space(c.region))
    rest = ch.rig.rest_positions[ch.region_joint_indices(c.region)]
    return (frame.to_frame(rest)[:, :2] - f) / a


def _resample(offsets, t: int) -> np.ndarray:
    """(t, 2) per-joint offsets for a region of t joints (another rig's region may have a
    different count: the offsets are read along the region, first to last)."""
    o = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
    if len(o) == t:
        return o
    if t == 1:
        return o.mean(axis=0, keepdims=True)
    src = np.linspace(0.0, 1.0, len(o))
    dst = np.linspace(0.0, 1.0, t)
    return np.column_stack([np.interp(dst, src, o[:, k]) for k in range(2)])


def region_stroke(session, region: str, offsets, stroke_id: int, t0: float = 0.0) -> list:
    """Stroke samples on the region's front canvas whose edit points drive its joints to their
    rest canvas points plus ``offsets`` (t, 2)."""
    ch = session.character
    canvas = ch.setup.canvas(region)
    t = len(ch.setup.region(region).joints)
    driven = rest_canvas_points(session, region) + _resample(offsets, t)
    ends = t == 2 and list(session.regions[region].drive) == [0, 2]
    return canvas_stroke(ch.name, canvas.name, driven, stroke_id, t0, ends)


def expression_strokes(session, expression: dict, t0: float = 0.0) -> list:
    """Every region's stroke of an expression (regions the character lacks are skipped)."""
    out = []
    for k, (region, offsets) in enumerate(expression.items(), start=1):
        if region in session.regions:
            out += region_stroke(session, region, offsets, k, t0 + k)
    return out


def pose_expression(session, expression: dict):
    """Reset ``session`` and apply an expression's strokes. Returns the final Pose."""
    session.reset()
    pose = None
    for sample in expression_strokes(session, expression):
        p = session.apply(sample)
        pose = p if p is not None else pose
    return session.pose() if pose is None else pose


def mm_per_unit(character) -> float:
    """Millimetres per unit of a face at an adult's size: the lids' centres are
    :data:`EYE_TO_EYE_MM` apart (the same ruler on every head, whatever its file's scale)."""
    rest = character.rig.rest_positions
    r = rest[character.region_joint_indices("lid_r")].mean(axis=0)
    left = rest[character.region_joint_indices("lid_l")].mean(axis=0)
    return EYE_TO_EYE_MM / float(np.linalg.norm(left - r))


def _landmarks(character, k: int = 6) -> dict:
    """{landmark: (k,) vertex indices}: the skin nearest the joints an expression moves."""
    from scipy.spatial import cKDTree

    tree = cKDTree(character.vertices)
    rest = character.rig.rest_positions

    def near(region, which=None):
        idx = character.region_joint_indices(region)
        idx = idx if which is None else idx[[which]]
        return np.concatenate([tree.query(rest[j], k=k)[1] for j in idx])

    lip_u, lip_l = character.region_joint_indices("lip_upper"), character.region_joint_indices("lip_lower")
    w = character.weights.tocsc()
    upper = np.asarray(w[:, lip_u].sum(axis=1)).reshape(-1)
    lower = np.asarray(w[:, np.concatenate([lip_l, character.region_joint_indices("jaw")])].sum(axis=1)).reshape(-1)

    def lip(joint, own, other):
        # the skin its own lip holds: where the lips meet (the MakeHuman face's lower-lip joint
        # sits on the line where they touch) the nearest vertices can be the other lip's
        idx = tree.query(rest[joint], k=4 * k)[1]
        mine = idx[own[idx] > other[idx]]
        return mine[:k] if len(mine) >= k else idx[:k]

    return {"lip upper": lip(lip_u[len(lip_u) // 2], upper, lower),
            "lip lower": lip(lip_l[len(lip_l) // 2], lower, upper),
            "corner r": near("mouth_corners", 0), "corner l": near("mouth_corners", -1),
            "brows": np.concatenate([near("brow_r"), near("brow_l")]),
            "lids": np.concatenate([near("lid_r"), near("lid_l")])}


def expression_range(character, pose) -> dict:
    """How far a pose moves the face, in mm at an adult's size (:func:`mm_per_unit`), read off
    the skinned mesh near the joints: ``lips apart`` (growth of the gap between the middle
    upper- and lower-lip skin), ``corners up`` / ``corners down`` / ``corners out`` (the mouth
    corners' mean rise, fall and outward move), ``brows up``, ``lids down``, and ``jaw angle``
    (degrees the jaw turned)."""
    from core.skinning import skin

    marks = _landmarks(character)
    rest = character.vertices
    moved = skin(character, pose.positions, pose.rotations)
    s = mm_per_unit(character)

    def mean(name, v):
        return v[marks[name]].mean(axis=0)

    gap0 = np.linalg.norm(mean("lip upper", rest) - mean("lip lower", rest))
    gap1 = np.linalg.norm(mean("lip upper", moved) - mean("lip lower", moved))
    dr = mean("corner r", moved) - mean("corner r", rest)
    dl = mean("corner l", moved) - mean("corner l", rest)
    up = 0.5 * (dr[1] + dl[1])
    out = 0.5 * (dl[0] - dr[0])                          # +X is the character's left
    jaw = character.region_joint_indices("jaw")[0]
    angle = 0.0
    if pose.rotations is not None:
        angle = float(np.degrees(2.0 * np.arccos(min(1.0, abs(float(pose.rotations[jaw][3]))))))
    return {"lips apart": float(gap1 - gap0) * s, "corners up": float(up) * s,
            "corners down": float(-up) * s, "corners out": float(out) * s,
            "brows up": float((mean("brows", moved) - mean("brows", rest))[1]) * s,
            "lids down": float(-(mean("lids", moved) - mean("lids", rest))[1]) * s,
            "jaw angle": angle}


def _face_frame(character) -> np.ndarray:
    """(n, 3) the points a face picture frames: the region joints."""
    idx = np.concatenate([character.region_joint_indices(r.name) for r in character.setup.regions])
    return character.rig.rest_positions[idx]


def contact_sheet(characters, out, size: int = 220) -> "Path":
    """Render every expression on every character (rows) into one labelled PNG."""
    from pathlib import Path

    from PIL import Image, ImageDraw

    from core import skinning
    from core.posing import PosingSession

    from .render import render_rgb

    names = ["rest"] + list(EXPRESSIONS)
    pad, label_h, left = 6, 18, 120
    sheet = Image.new("RGB", (left + len(names) * (size + pad), label_h + len(characters) * (size + pad)),
                      (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for col, name in enumerate(names):
        draw.text((left + col * (size + pad) + 4, 3), name, fill=(0, 0, 0))
    for row, (label, ch, colours) in enumerate(characters):
        session = PosingSession(ch)
        face = _face_frame(ch)
        y = label_h + row * (size + pad)
        draw.text((4, y + size // 2), label, fill=(0, 0, 0))
        for col, name in enumerate(names):
            pose = session.reset() if name == "rest" else pose_expression(session, EXPRESSIONS[name])
            verts = skinning.skin(ch, pose.positions, pose.rotations)
            rgb = render_rgb(verts, ch.faces, size=(size, size), colours=colours, frame=face,
                             margin=0.8)
            sheet.paste(Image.fromarray(rgb), (left + col * (size + pad), y))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out)
    return out


def load_heads(shared) -> list:
    """[(label, character, colours)] of the heads the benchmark and the contact sheet use:
    the default, and from ``shared/assets`` (when present) Lee Perry-Smith, MakeHuman and
    MediaPipe, each rigged by the project's importers."""
    from pathlib import Path

    from . import load_character
    from .default_head.paint import paint

    shared = Path(shared)
    out = [("default", load_character("default"), None)]
    out[0] = ("default", out[0][1], paint(out[0][1].vertices))
    assets = shared / "assets"
    lps = assets / "lee-perry-smith" / "LeePerrySmith.glb"
    if lps.exists():
        from .autorig import lee_perry_smith_character
        out.append(("Lee Perry-Smith", lee_perry_smith_character(lps), None))
    mh = assets / "makehuman"
    if (mh / "base.obj").exists():
        from .makehuman import makehuman_face
        out.append(("MakeHuman", makehuman_face(mh), None))
    mp = assets / "mediapipe" / "canonical_face_model.obj"
    if mp.exists():
        from .autorig import auto_face_rig
        from .mesh_import import read_mesh
        v, f = read_mesh(mp)
        out.append(("MediaPipe", auto_face_rig(v, f, "mediapipe"), None))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m characters.expressions",
                                     description="Render the standard expressions on every head into one contact sheet.")
    parser.add_argument("--shared", default="../shared", help="the shared folder with assets/ (default ../shared)")
    parser.add_argument("--out", default="docs/images/expressions.png")
    parser.add_argument("--size", type=int, default=220, help="pixels per picture")
    args = parser.parse_args(argv)
    print(contact_sheet(load_heads(args.shared), args.out, args.size))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
