"""Vertex colours of the default head (for pictures and previews; the character itself has none).

Evaluated on the *rest* vertices, so the paint travels with the skin when the head is posed:
skin, eyebrows, eye whites with iris and pupil, lips, and a dark mouth line that opens into a
dark mouth when the jaw drops (the triangles across the mouth line stretch).
"""
from __future__ import annotations

import numpy as np

from .mesh import FEATURES

SKIN = np.array([0.86, 0.68, 0.58])
BROW = np.array([0.33, 0.22, 0.16])
EYE_WHITE = np.array([0.96, 0.95, 0.93])
IRIS = np.array([0.30, 0.42, 0.55])
PUPIL = np.array([0.06, 0.06, 0.08])
LIPS = np.array([0.76, 0.42, 0.42])
MOUTH = np.array([0.32, 0.08, 0.09])


def _step(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _mix(colour, base, mask):
    return base + (colour - base) * mask[:, None]


def paint(vertices: np.ndarray) -> np.ndarray:
    """Colours of the default head's rest vertices.

    Parameters
    ----------
    vertices : (V, 3) float, the rest mesh of :func:`~.mesh.build_head_mesh`

    Returns
    -------
    (V, 3) float in [0, 1]
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices: expected (V, 3), got {v.shape}")
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    ax = np.abs(x)
    front = _step(0.02, 0.05, z)
    out = np.tile(SKIN, (len(v), 1))

    # Eyebrows: a band along the upper part of each brow ridge.
    yb = FEATURES["brow_y"] + 0.004 * np.exp(-0.5 * ((ax - 0.028) / 0.016) ** 2) + 0.001
    brow = np.exp(-0.5 * ((y - yb) / 0.0032) ** 2) * np.exp(-(((ax - 0.031) / 0.020) ** 4))
    out = _mix(BROW, out, _step(0.35, 0.6, brow) * front)

    # Eyes: the white between the lids, an iris and a pupil.
    ex, ey = FEATURES["eye"]
    dx = ax - ex
    upper = ey + 0.0025 + 0.0035 * np.exp(-0.5 * (dx / 0.008) ** 2)
    lower = ey - 0.0075 + 0.0030 * (dx / 0.012) ** 2 + 0.0018
    inside = (_step(-0.0004, 0.0008, upper - y) * _step(-0.0004, 0.0008, y - lower)
              * _step(0.0115, 0.0095, np.abs(dx)))
    out = _mix(EYE_WHITE, out, inside * front)
    r = np.hypot(dx, y - (ey + 0.0005))
    out = _mix(IRIS, out, inside * _step(0.0056, 0.0046, r) * front)
    out = _mix(PUPIL, out, inside * _step(0.0026, 0.0018, r) * front)

    # Lips and the mouth line.
    my, mw = FEATURES["mouth_y"], FEATURES["mouth_half_width"]
    span = np.exp(-((x / (1.02 * mw)) ** 4))
    mouth_line = my + 0.0012 * (x / mw) ** 2
    lips = span * _step(0.0090, 0.0065, np.abs(y - (mouth_line - 0.0005)))
    out = _mix(LIPS, out, lips * front)
    out = _mix(MOUTH, out, span * _step(0.0024, 0.0012, np.abs(y - mouth_line)) * front)
    return np.clip(out, 0.0, 1.0)
