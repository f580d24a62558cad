"""The default character's mesh: a stylised head made by code, no third-party asset.

How it is made (deterministic: plain IEEE arithmetic, quantised at the end):

1. :func:`icosphere` -- a unit icosahedron, subdivided ``SUBDIVISIONS`` times (20,480 triangles),
   with our own midpoint subdivision so the vertex order never depends on a library version.
2. :func:`front_warp` -- the unit directions are slid towards the middle of the face along great
   circles (``theta -> theta - k sin(theta)``, a diffeomorphism of the sphere), so the face gets
   about 9x the vertex density of the back of the head (edges ~2 mm on the face, ~6 mm behind).
3. :func:`head_radius` -- every direction ``u`` gets a radius: a superellipsoid skull (narrower at
   the jaw, deeper at the back) plus smooth analytic relief fields evaluated on the front of that
   skull: brow ridges, eye sockets with eyeballs and lids, nose ridge, tip and wings, cheekbones,
   muzzle, lips with a mouth line, chin, ears. ``vertex = radius(u) * u``.

Because each vertex only moves along its own direction and radii stay positive, the surface is a
star-shaped image of the sphere: closed, manifold, consistently wound outwards, with Euler
number 2 -- whatever the relief.

4. :func:`cut_mouth` -- the **lip seam**: the mesh is cut along the mouth line between the
   corners (``MOUTH_SLIT`` of the mouth's half width each side), an edge path found on the
   mesh (:func:`mouth_path`). Each of the path's interior vertices is copied (the copies come
   after the sphere's vertices, in path order) and the faces below the path take the copies,
   so the lips are one surface apart: the jaw opens the mouth instead of stretching a band of
   skin across it. The finished mesh is manifold with one boundary loop (the slit; Euler
   number 1), outward-wound.

Units are metres; Y up; the face looks along +Z; ``_l`` features are at +X (the character's
left). The head is about 0.16 m wide and 0.24 m tall, centred on the origin.
"""
from __future__ import annotations

import numpy as np

from ..errors import RigError

#: Icosahedron subdivisions: 20 * 4**5 = 20,480 triangles, 10,242 vertices (and the lip seam's copies).
SUBDIVISIONS = 5
#: Strength of the slide of directions towards +Z (0 = uniform sphere; must be < 1).
FRONT_WARP = 0.72
#: The direction the warp makes densest: the middle of the face (between nose and mouth).
WARP_AXIS = (0.0, -0.3, 1.0)
#: Vertex coordinates are rounded to multiples of 2**-24 m (~0.06 micrometre) so the bytes
#: do not depend on the last bits of a platform's exp/sin implementation.
QUANTUM = 2.0 ** -24

# Skull (metres).
HALF_WIDTH = 0.079      # x semi-axis at the temples
HALF_HEIGHT = 0.12      # y semi-axis
DEPTH_FRONT = 0.092     # z semi-axis towards the face
DEPTH_BACK = 0.096      # z semi-axis towards the back of the head
SUPER_EXPONENT = 2.5    # > 2 flattens the face a little (superellipsoid)
JAW_TAPER = 0.22        # fraction of the width lost from cheekbones to chin

#: Feature centres on the front (x, y) in metres; mirrored features are given at +X.
FEATURES = {
    "eye": (0.032, 0.004),
    "brow_y": 0.030,
    "nose_tip": (0.0, -0.034),
    "nose_wing": (0.0145, -0.038),
    "cheekbone": (0.047, -0.020),
    "mouth_y": -0.062,
    "mouth_half_width": 0.025,
    "chin": (0.0, -0.100),
}


def icosphere(subdivisions: int = SUBDIVISIONS):
    """A unit icosphere.

    Returns
    -------
    vertices : (V, 3) float64, unit vectors
    faces : (F, 3) int64, counter-clockwise seen from outside
    """
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
                  [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(int(subdivisions)):
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        key = np.sort(edges, axis=1)
        unique, inverse = np.unique(key, axis=0, return_inverse=True)
        mid = v[unique[:, 0]] + v[unique[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inverse.reshape(3, -1) + len(v)          # (3, F): midpoints of edges 01, 12, 20
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        m01, m12, m20 = m
        f = np.concatenate([np.stack([a, m01, m20], 1), np.stack([b, m12, m01], 1),
                            np.stack([c, m20, m12], 1), np.stack([m01, m12, m20], 1)])
        v = np.concatenate([v, mid])
    return v, f


def front_warp(directions: np.ndarray, k: float = FRONT_WARP, axis=WARP_AXIS) -> np.ndarray:
    """Slide unit directions towards ``axis`` along great circles:
    angle to the axis ``theta -> theta - k sin(theta)``.

    Parameters
    ----------
    directions : (n, 3) float, unit vectors
    k : float in [0, 1)
    axis : (3,) float, the direction that gets denser (normalised here)

    Returns
    -------
    (n, 3) float, unit vectors, same order
    """
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions: expected (n, 3), got {d.shape}")
    if not 0.0 <= k < 1.0:
        raise ValueError(f"k: expected 0 <= k < 1, got {k}")
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    along = d @ a
    perp = d - along[:, None] * a
    rho = np.linalg.norm(perp, axis=1)
    theta = np.arctan2(rho, along)
    new = theta - k * np.sin(theta)
    scale = np.where(rho > 1e-12, np.sin(new) / np.maximum(rho, 1e-12), 0.0)
    out = np.cos(new)[:, None] * a + perp * scale[:, None]
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _smoothstep(e0, e1, x):
    """C2 (quintic) step from 0 at ``e0`` to 1 at ``e1``: no shading creases at its ends."""
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def _gauss(x, y, cx, cy, sx, sy):
    return np.exp(-0.5 * (((x - cx) / sx) ** 2 + ((y - cy) / sy) ** 2))


def _bar(x, cx, half):
    """A flat-topped smooth window along one axis (super-Gaussian of order 4)."""
    return np.exp(-(((x - cx) / half) ** 4))


def _mirrored(fn, x, y):
    """``fn`` evaluated for the +X feature plus its mirror image (smooth across x = 0)."""
    return fn(x, y) + fn(-x, y)


def skull_radius(u: np.ndarray) -> np.ndarray:
    """Radius of the bare skull along unit directions ``u`` (n, 3) -> (n,)."""
    ux, uy, uz = np.abs(u[:, 0]), u[:, 1], u[:, 2]
    below = _smoothstep(-0.25, -0.9, uy)             # 0 above the cheekbones, 1 at the chin
    a = HALF_WIDTH * (1.0 - JAW_TAPER * below)
    front = 0.5 + 0.5 * np.tanh(4.0 * uz)
    c = DEPTH_BACK + (DEPTH_FRONT - DEPTH_BACK) * front
    c = c * (1.0 - 0.15 * below * (1.0 - front))     # under the jaw the back recedes (no neck)
    p = SUPER_EXPONENT
    s = (ux / a) ** p + (np.abs(uy) / HALF_HEIGHT) ** p + (np.abs(uz) / c) ** p
    return s ** (-1.0 / p)


def _brow(x, y):
    yb = FEATURES["brow_y"] + 0.004 * np.exp(-0.5 * ((x - 0.028) / 0.016) ** 2)
    return _bar(x, 0.032, 0.024) * np.exp(-0.5 * ((y - yb) / 0.0055) ** 2)


def _socket(x, y):
    ex, ey = FEATURES["eye"]
    return _gauss(x, y, ex, ey + 0.0015, 0.0165, 0.013)


def _eyeball(x, y):
    ex, ey = FEATURES["eye"]
    return _gauss(x, y, ex, ey, 0.0110, 0.0092)


def _upper_lid(x, y):
    ex, ey = FEATURES["eye"]
    lid_line = ey + 0.0025 + 0.0035 * np.exp(-0.5 * ((x - ex) / 0.008) ** 2)
    return _smoothstep(lid_line - 0.002, lid_line + 0.002, y) * _gauss(x, y, ex, ey + 0.003, 0.0125, 0.011)


def _lower_lid(x, y):
    ex, ey = FEATURES["eye"]
    line = ey - 0.0075 + 0.0030 * ((x - ex) / 0.012) ** 2
    return np.exp(-0.5 * ((y - line) / 0.0020) ** 2) * _bar(x, ex, 0.011)


def face_relief(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Outward relief (metres) of the face features at front points (x, y) of the skull.

    Parameters
    ----------
    x, y : (n,) float, metres

    Returns
    -------
    (n,) float, metres (positive: out of the face)
    """
    h = 0.0055 * _mirrored(_brow, x, y)

    # Eye sockets with eyeballs in them, upper lids over the eyeballs, lower lids.
    h = h - 0.0175 * _mirrored(_socket, x, y)
    h = h + 0.0120 * _mirrored(_eyeball, x, y)
    h = h + 0.0032 * _mirrored(_upper_lid, x, y)
    h = h + 0.0014 * _mirrored(_lower_lid, x, y)

    # Nose: a ridge growing from the bridge to the tip, a bulb, two wings and nostrils.
    tx, ty = FEATURES["nose_tip"]
    t = _smoothstep(0.010, ty, y)
    width = 0.0055 + 0.0035 * t
    below_tip = np.exp(-0.5 * (np.minimum(y - ty, 0.0) / 0.0045) ** 2)
    h = h + 0.020 * t ** 1.6 * np.exp(-0.5 * (x / width) ** 2) * below_tip
    h = h + 0.0045 * _gauss(x, y, tx, ty + 0.001, 0.0075, 0.0065)
    wx, wy = FEATURES["nose_wing"]
    h = h + 0.0065 * _mirrored(lambda x, y: _gauss(x, y, wx, wy, 0.0055, 0.0050), x, y)
    h = h - 0.0030 * _mirrored(lambda x, y: _gauss(x, y, 0.0065, wy - 0.0035, 0.0032, 0.0022), x, y)

    # Cheekbones and the fuller cheeks below them.
    cx, cy = FEATURES["cheekbone"]
    h = h + 0.0070 * _mirrored(lambda x, y: _gauss(x, y, cx, cy, 0.016, 0.012), x, y)
    h = h + 0.0040 * _mirrored(lambda x, y: _gauss(x, y, 0.037, -0.047, 0.015, 0.014), x, y)

    # Muzzle, upper lip (with a cupid's bow), lower lip, the mouth line, the groove under the
    # lower lip, chin.
    my, mw = FEATURES["mouth_y"], FEATURES["mouth_half_width"]
    h = h + 0.0090 * _gauss(x, y, 0.0, my + 0.004, 0.030, 0.026)
    bow = 0.0012 * np.exp(-0.5 * ((np.abs(x) - 0.0045) / 0.003) ** 2)
    h = h + 0.0045 * _bar(x, 0.0, mw) * np.exp(-0.5 * ((y - (my + 0.0055 + bow)) / 0.0040) ** 2)
    h = h + 0.0052 * _bar(x, 0.0, 0.88 * mw) * np.exp(-0.5 * ((y - (my - 0.0065)) / 0.0045) ** 2)
    mouth_line = my + 0.0012 * (x / mw) ** 2
    h = h - 0.0032 * _bar(x, 0.0, 1.02 * mw) * np.exp(-0.5 * ((y - mouth_line) / 0.0014) ** 2)
    h = h - 0.0020 * _gauss(x, y, 0.0, my - 0.0155, 0.013, 0.0035)
    chx, chy = FEATURES["chin"]
    h = h + 0.0095 * _gauss(x, y, chx, chy, 0.017, 0.013)
    h = h + 0.0060 * _gauss(x, y, 0.0, -0.085, 0.035, 0.022)     # the front of the jaw
    return h


def head_radius(u: np.ndarray) -> np.ndarray:
    """Radius of the finished head along unit directions ``u`` (n, 3) -> (n,), all > 0."""
    r0 = skull_radius(u)
    p = r0[:, None] * u
    front = _smoothstep(0.15, 0.45, u[:, 2])
    r = r0 + front * face_relief(p[:, 0], p[:, 1])
    # Ears: a bump on each side, a little behind the middle.
    side = _smoothstep(0.55, 0.85, np.abs(u[:, 0]))
    r += 0.014 * side * _gauss(p[:, 1], p[:, 2], -0.004, -0.010, 0.019, 0.009)
    return r


#: The lip seam runs along the mouth line to this fraction of the mouth's half width each side.
MOUTH_SLIT = 0.97
#: Vertices of the sphere (10 * 4**SUBDIVISIONS + 2); the lip seam's copies come after them.
SPHERE_VERTICES = 10 * 4 ** SUBDIVISIONS + 2


def _mouth_line(x):
    return FEATURES["mouth_y"] + 0.0012 * (x / FEATURES["mouth_half_width"]) ** 2


def mouth_path(vertices: np.ndarray, faces: np.ndarray, slit: float = MOUTH_SLIT) -> np.ndarray:
    """(n,) vertex indices of an edge path along the mouth line, corner to corner: the cheapest
    path on the front (edge length times ``1 + (distance from the line / 0.4 mm)**2``) between
    the front vertices nearest the line's ends at ``+-slit`` of the mouth's half width."""
    import scipy.sparse
    import scipy.sparse.csgraph

    v = vertices
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    mid = 0.5 * (v[e[:, 0]] + v[e[:, 1]])
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    cost = length * (1.0 + ((mid[:, 1] - _mouth_line(mid[:, 0])) / 0.0004) ** 2)
    cost[(v[e[:, 0], 2] <= 0) | (v[e[:, 1], 2] <= 0)] = 1e3       # never round the back
    n = len(v)
    g = scipy.sparse.coo_matrix((cost, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    g = g + g.T
    front = np.flatnonzero(v[:, 2] > 0)
    ends = []
    for x in (-slit * FEATURES["mouth_half_width"], slit * FEATURES["mouth_half_width"]):
        d = np.linalg.norm(v[front, :2] - np.array([x, _mouth_line(x)]), axis=1)
        ends.append(int(front[np.argmin(d)]))
    _, pred = scipy.sparse.csgraph.dijkstra(g, indices=ends[0], return_predecessors=True)
    path = [ends[1]]
    while path[-1] != ends[0]:
        if pred[path[-1]] < 0:
            raise RigError("default head: no edge path along the mouth line")
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], dtype=np.int64)


def cut_mouth(vertices: np.ndarray, faces: np.ndarray, path: np.ndarray):
    """(vertices, faces) cut along ``path`` (:func:`mouth_path`): its interior vertices copied
    (appended in path order), the faces below the path moved onto the copies. The faces
    around the path's interior fall into two fans joined across non-path edges; the fan
    whose centres lie below the mouth line on average is the lower lip's."""
    interior = path[1:-1]
    on_path = {tuple(sorted(ab)) for ab in zip(path[:-1].tolist(), path[1:].tolist())}
    touching = np.flatnonzero(np.isin(faces, interior).any(axis=1))
    root = {int(t): int(t) for t in touching}

    def find(x):
        while root[x] != x:
            root[x] = root[root[x]]
            x = root[x]
        return x

    by_edge = {}
    for t in touching.tolist():
        a, b, c = faces[t].tolist()
        for ab in ((a, b), (b, c), (c, a)):
            ab = tuple(sorted(ab))
            if ab not in on_path:
                by_edge.setdefault(ab, []).append(t)
    for ts in by_edge.values():
        if len(ts) == 2:
            ra, rb = find(ts[0]), find(ts[1])
            if ra != rb:
                root[ra] = rb
    centres = vertices[faces[touching]].mean(axis=1)
    below_line = centres[:, 1] - _mouth_line(centres[:, 0])
    fans = {}
    for t, d in zip(touching.tolist(), below_line.tolist()):
        fans.setdefault(find(t), []).append(d)
    if len(fans) != 2:
        raise RigError(f"default head: the mouth path splits its faces into {len(fans)} fans, not 2")
    lower = min(fans, key=lambda k: float(np.mean(fans[k])))
    copy = np.full(len(vertices), -1, dtype=np.int64)
    copy[interior] = len(vertices) + np.arange(len(interior))
    out = faces.copy()
    for t in touching.tolist():
        if find(t) == lower:
            row = out[t]
            out[t] = np.where(copy[row] >= 0, copy[row], row)
    return np.concatenate([vertices, vertices[interior]]), out


def lip_sides(vertices: np.ndarray) -> np.ndarray:
    """(V,) +1 on the upper rim of the lip seam, -1 on its lower rim (the copies), 0 elsewhere."""
    side = np.zeros(len(vertices))
    copies = vertices[SPHERE_VERTICES:]
    side[SPHERE_VERTICES:] = -1.0
    if len(copies):
        from scipy.spatial import cKDTree
        d, i = cKDTree(vertices[:SPHERE_VERTICES]).query(copies)
        side[i[d == 0]] = 1.0
    return side


def build_head_mesh():
    """The default head mesh.

    Returns
    -------
    vertices : (V, 3) float64, metres, quantised to ``QUANTUM``
    faces : (F, 3) int64, outward (counter-clockwise) winding
    """
    directions, faces = icosphere(SUBDIVISIONS)
    u = front_warp(directions, FRONT_WARP)
    r = head_radius(u)
    if not np.all(r > 0):  # cannot happen with the constants above; guards edits to them
        raise RigError("default head: a radius is not positive; the surface would fold")
    vertices = np.rint(u * r[:, None] / QUANTUM) * QUANTUM
    return cut_mouth(vertices, faces, mouth_path(vertices, faces))
