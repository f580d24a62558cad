"""The default character's rig: 29 joints placed on the generated head.

The root ``head`` sits at the head centre (the origin). The 28 region joints sit *on* the surface
at the features: each has a front-view position (x, y) in metres, and a ray cast from in front of
the face along -Z puts it where that ray first meets the mesh (load time, a few milliseconds).

The ray cast is a plain numpy Moller-Trumbore over all triangles (28 rays x 20k triangles), so
the joint positions are the same bytes on every machine, whichever ray backend is installed.
"""
from __future__ import annotations

import numpy as np

from .mesh import FEATURES, QUANTUM

ROOT = "head"

#: Region joints: name -> front-view (x, y) in metres. ``_l`` = the character's left = +X.
_EX, _EY = FEATURES["eye"]
_MY = FEATURES["mouth_y"]
JOINT_FEATURES = {
    "brow_r_outer": (-0.050, 0.0305),
    "brow_r_mid": (-0.031, 0.0340),
    "brow_r_inner": (-0.013, 0.0315),
    "brow_l_inner": (0.013, 0.0315),
    "brow_l_mid": (0.031, 0.0340),
    "brow_l_outer": (0.050, 0.0305),
    "lid_r_outer": (-_EX - 0.010, _EY + 0.0060),
    "lid_r_mid": (-_EX, _EY + 0.0075),
    "lid_r_inner": (-_EX + 0.010, _EY + 0.0060),
    "lid_l_inner": (_EX - 0.010, _EY + 0.0060),
    "lid_l_mid": (_EX, _EY + 0.0075),
    "lid_l_outer": (_EX + 0.010, _EY + 0.0060),
    "nose_r": (-FEATURES["nose_wing"][0], FEATURES["nose_wing"][1]),
    "nose_tip": (FEATURES["nose_tip"][0], FEATURES["nose_tip"][1] + 0.001),
    "nose_l": FEATURES["nose_wing"],
    "cheek_r_outer": (-0.050, -0.022),
    "cheek_r_inner": (-0.033, -0.040),
    "cheek_l_inner": (0.033, -0.040),
    "cheek_l_outer": (0.050, -0.022),
    "lip_upper_r": (-0.012, _MY + 0.0050),
    "lip_upper_mid": (0.0, _MY + 0.0058),
    "lip_upper_l": (0.012, _MY + 0.0050),
    "lip_lower_r": (-0.011, _MY - 0.0060),
    "lip_lower_mid": (0.0, _MY - 0.0068),
    "lip_lower_l": (0.011, _MY - 0.0060),
    "mouth_corner_r": (-FEATURES["mouth_half_width"], _MY + 0.0012),
    "mouth_corner_l": (FEATURES["mouth_half_width"], _MY + 0.0012),
    "jaw": FEATURES["chin"],
}

#: Rig order: the root first, then the region joints in setup order.
JOINT_NAMES = (ROOT,) + tuple(JOINT_FEATURES)


def raycast_first_hit(vertices: np.ndarray, faces: np.ndarray, origins: np.ndarray,
                      direction) -> np.ndarray:
    """The first point where each ray meets the mesh (Moller-Trumbore, all triangles).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    origins : (n, 3) float, ray origins
    direction : (3,) float, shared ray direction (normalised here)

    Returns
    -------
    (n, 3) float, hit points

    Raises
    ------
    ValueError
        if a ray misses the mesh (names the ray's origin).
    """
    origins = np.asarray(origins, dtype=np.float64)
    if origins.ndim != 2 or origins.shape[1] != 3:
        raise ValueError(f"origins: expected (n, 3), got {origins.shape}")
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = e1[:, 0] * p[:, 0] + e1[:, 1] * p[:, 1] + e1[:, 2] * p[:, 2]
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    hits = np.empty_like(origins)
    for k, o in enumerate(origins):
        s = o - a
        u = (s[:, 0] * p[:, 0] + s[:, 1] * p[:, 1] + s[:, 2] * p[:, 2]) * inv
        q = np.cross(s, e1)
        v = (d[0] * q[:, 0] + d[1] * q[:, 1] + d[2] * q[:, 2]) * inv
        t = (e2[:, 0] * q[:, 0] + e2[:, 1] * q[:, 1] + e2[:, 2] * q[:, 2]) * inv
        valid = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t > 0.0)
        if not valid.any():
            raise ValueError(f"ray from {o.tolist()} along {d.tolist()} misses the mesh")
        i = np.flatnonzero(valid)[np.argmin(t[valid])]
        hits[k] = o + t[i] * d
    return hits


def joint_positions(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(29, 3) float: rest positions in ``JOINT_NAMES`` order, region joints on the surface."""
    xy = np.array(list(JOINT_FEATURES.values()), dtype=np.float64)
    start = float(np.max(vertices[:, 2])) + 0.05
    origins = np.column_stack([xy, np.full(len(xy), start)])
    on_surface = raycast_first_hit(vertices, faces, origins, (0.0, 0.0, -1.0))
    positions = np.vstack([np.zeros((1, 3)), on_surface])     # the head centre is the origin
    return np.rint(positions / QUANTUM) * QUANTUM
