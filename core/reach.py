"""Regions that cannot tear the mesh: how far a region's joints may go (beyond the paper).

The paper places joints wherever the stroke says (§4); a stroke that bunches a region's
joints together (the first samples of any stroke do), or throws one far from its rest, folds
or tears the skinned surface. Two load-time limits keep every joint *within reach*:

- **spacing**: the vector between two neighbouring joints of a region (consecutive in the
  region's order) changes by at most ``SPACING`` × its rest length, so neighbours never
  come closer than ``1 − SPACING`` or further than ``1 + SPACING`` times their rest distance
  and never pass each other. Where a pose breaks it, the joints' spread about their mean
  displacement is scaled down until it holds.
- **spread**: each joint's own part of the move (its displacement minus the region's mean)
  is at most ``REACH / c_j``, ``c_j`` the steepest slope of that joint's own weight: a joint
  moved alone changes an edge by at most ``c_j`` times its move. Scaled like the spacing.
- **reach**: a joint moves at most ``ρ_R`` from rest, ``ρ_R = REACH / c_R`` with ``c_R`` the
  steepest slope of the region's summed skin weight along any mesh edge (weight change per
  unit length): a region moved rigidly by ``m`` changes an edge's length by at most
  ``c_R·|m|`` times its rest length, so at ``ρ_R`` no edge stretches past ``1 + REACH``
  (nor shrinks to nothing). Where a pose breaks it, the whole displacement is scaled down.

Both limits cost a few operations on the region's t joints per pose (the slopes are computed
when the session is made; the arithmetic is compiled: ``core.kernels.reach_limit``), and a
pose within them is returned unchanged, bit for bit.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse

from . import kernels
from .deformation import mesh_edges

#: Neighbouring joints keep their rest distance within a factor 1 ± SPACING.
SPACING = 0.5
#: At its reach, a rigidly moved region stretches no edge past 1 + REACH.
REACH = 0.8


def weight_slopes(vertices, faces, weights, groups) -> np.ndarray:
    """(G,) the steepest slope along a mesh edge of each group's summed weight.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    weights : (V, J) sparse or dense skin weights
    groups : list of G index arrays (joints summed together, e.g. a region's)
    """
    v = np.asarray(vertices, dtype=np.float64)
    e = mesh_edges(faces)
    length = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    keep = length > 0
    e, length = e[keep], length[keep]
    w = scipy.sparse.csc_matrix(weights)
    out = np.zeros(len(groups))
    for k, g in enumerate(groups):
        col = np.asarray(w[:, np.asarray(g)].sum(axis=1)).reshape(-1)
        out[k] = float(np.max(np.abs(col[e[:, 1]] - col[e[:, 0]]) / length)) if len(e) else 0.0
    return out


#: The deformation targets a region's rigid move must keep (``docs/method.md``): every edge's
#: stretch max(L/L0, L0/L) at most ``MAX_STRETCH``; at most ``SHARE`` of the mesh's edges past
#: ``P_STRETCH`` (the 99.9th percentile's target, shared with the regions moving beside it);
#: no triangle flipped.
MAX_STRETCH = 3.5
P_STRETCH = 1.8
SHARE = 0.00025
#: A hinge's turn keeps the same targets with ``HINGE_SHARE`` of the edges past ``P_STRETCH``:
#: half the 99.9th percentile's budget (the jaw opens the mouth, the regions beside it -- two
#: brows at ``SHARE`` each in a surprise -- share the other half; measured on the bench:
#: the default head's lips 14.2 -> 17.5 mm apart, every target kept).
HINGE_SHARE = 0.0005


#: The directions a region's rigid move is measured along: the axes, then the cube's diagonals.
DIRECTIONS = np.concatenate([np.vstack([np.eye(3), -np.eye(3)]),
                             np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)],
                                      dtype=np.float64) / np.sqrt(3.0)])
#: Numbers of a directional reach: 6 radii (+x, +y, +z, −x, −y, −z), then one factor per
#: octant (index 4·(x > 0) + 2·(y > 0) + (z > 0), the order of ``DIRECTIONS[6:]``).
DIRECTIONAL = 14


def _edge_limits(v, a, u, k):
    """(E,) the first distance s > 0 at which an edge (rest vectors ``v`` (E, 3)) whose ends'
    weights differ by ``a`` (E,) stretches to ``k`` or shrinks to ``1/k`` when the weight moves
    by s along the unit ``u`` (inf: never): |v + s a u| = k |v| or |v| / k, solved exactly."""
    L2 = np.einsum("ij,ij->i", v, v)
    b = a * (v @ u)
    a2 = a * a
    with np.errstate(divide="ignore", invalid="ignore"):
        grow = (-b + np.sqrt(b * b + a2 * L2 * (k * k - 1.0))) / a2
        disc = b * b - a2 * L2 * (1.0 - 1.0 / (k * k))
        shrink = np.where((b < 0) & (disc >= 0), (-b - np.sqrt(np.maximum(disc, 0.0))) / a2, np.inf)
    return np.where(a2 > 0, np.minimum(grow, shrink), np.inf)


def measured_reach(vertices, faces, weights, groups, *, max_stretch: float = MAX_STRETCH,
                   p_stretch: float = P_STRETCH, share: float = SHARE) -> np.ndarray:
    """(G, 14) how far each group of joints (summed weights) may move rigidly along each of
    :data:`DIRECTIONS` before the skinned mesh breaks the targets above: an edge past
    ``max_stretch``, more than ``share`` of the edges past ``p_stretch``, a triangle flipped.
    Exact for a rigid move: an edge's vector is ``v + s·Δw·u`` and a triangle's normal changes
    linearly in s, so every threshold is a root in closed form. Parameters as
    :func:`weight_slopes`."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    e = mesh_edges(f)
    ev = v[e[:, 1]] - v[e[:, 0]]
    keep = np.einsum("ij,ij->i", ev, ev) > 0
    e, ev = e[keep], ev[keep]
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    n0 = np.cross(e1, e2)
    n2 = np.einsum("ij,ij->i", n0, n0)
    real = n2 > 1e-12 * max(float(n2.max()), 1e-300) if len(n2) else n2 > 0
    w = scipy.sparse.csc_matrix(weights)
    budget = int(share * len(e))
    out = np.full((len(groups), len(DIRECTIONS)), np.inf)
    for k, g in enumerate(groups):
        col = np.asarray(w[:, np.asarray(g)].sum(axis=1)).reshape(-1)
        a = col[e[:, 1]] - col[e[:, 0]]
        moving = a != 0
        ev_m, a_m = ev[moving], a[moving]
        a1, a2 = col[f[:, 1]] - col[f[:, 0]], col[f[:, 2]] - col[f[:, 0]]
        turned = real & ((a1 != 0) | (a2 != 0))        # only these triangles can flip
        fa1, fa2, fe1, fe2, fn0, fn2 = a1[turned], a2[turned], e1[turned], e2[turned], n0[turned], n2[turned]
        for d, u in enumerate(DIRECTIONS):
            s_max = _edge_limits(ev_m, a_m, u, max_stretch)
            s_p = _edge_limits(ev_m, a_m, u, p_stretch)
            best = float(s_max.min()) if len(s_max) else np.inf
            if len(s_p) > budget:
                best = min(best, float(np.partition(s_p, budget)[budget]))
            # n(s) . n0 = |n0|^2 + s c: a flip at s = -|n0|^2 / c where c < 0
            c = np.einsum("ij,ij->i", fa2[:, None] * np.cross(fe1, u) + fa1[:, None] * np.cross(u, fe2), fn0)
            with np.errstate(divide="ignore"):
                flip = np.where(c < 0, -fn2 / c, np.inf)
            out[k, d] = min(best, float(flip.min()) if len(flip) else np.inf)
    return out


def directional_reach(per_direction) -> np.ndarray:
    """(14,) a region's reach in every direction from a row of :func:`measured_reach`: a
    displacement m is within it when ``sqrt(sum_i (m_i / r_i)^2) <= c_o``, r_i the radius on
    m's side of axis i and c_o the factor of m's octant -- 1, or less where the octant's
    diagonal reaches less than the ellipsoid through the six radii."""
    m = np.asarray(per_direction, dtype=np.float64)
    r = np.maximum(m[:6], 1e-300)
    out = np.empty(DIRECTIONAL)
    out[:6] = r
    for o, u in enumerate(DIRECTIONS[6:]):
        radii = np.where(u > 0, r[:3], r[3:6])
        rho = 1.0 / np.sqrt(np.sum((u / radii) ** 2))
        out[6 + o] = min(1.0, m[6 + o] / rho) if np.isfinite(rho) and rho > 0 else 1.0
    return out


def radius_along(directional, u) -> float:
    """How far a :func:`directional_reach` lets a region move rigidly along ``u``."""
    u = np.asarray(u, dtype=np.float64)
    u = u / np.linalg.norm(u)
    d = np.asarray(directional, dtype=np.float64)
    radii = np.where(u > 0, d[:3], d[3:6])
    o = 4 * int(u[0] > 0) + 2 * int(u[1] > 0) + int(u[2] > 0)
    with np.errstate(divide="ignore"):                # along an axis of inf radii: inf
        return float(d[6 + o] / np.sqrt(np.sum((u / radii) ** 2)))


def arc_reach(arcs, steps: int = 64) -> np.ndarray:
    """(14,) a :func:`directional_reach` for joints that can only go along arcs: ``arcs`` a list
    of (rest (3,), pivot (3,), axis (3,), (lo, hi) radians), each joint's hinge. Per axis and
    side, the furthest any joint gets from its rest within its limits, times sqrt(3) (the
    ellipsoid through the six radii then holds the box of the arcs); inf along an axis no arc
    moves on; octant factors 1. A hinge region's stroke may aim anywhere its joints' arcs go --
    the hinge puts them on the arcs -- but a depth ray fallen into a hole of the mesh (an eye
    socket) lands past them and is put back at the rest depth (``CanvasPlacement``)."""
    from .quaternion import from_axis_angle, to_matrix

    far = np.zeros(6)
    for rest, pivot, axis, (lo, hi) in arcs:
        rest, pivot = np.asarray(rest, dtype=np.float64), np.asarray(pivot, dtype=np.float64)
        for theta in np.linspace(lo, hi, steps):
            d = to_matrix(from_axis_angle(np.asarray(axis, dtype=np.float64), theta)) @ (rest - pivot) + pivot - rest
            far = np.maximum(far, np.concatenate([np.maximum(d, 0.0), np.maximum(-d, 0.0)]))
    scale = max(float(far.max()), 1e-300)
    radii = np.where(far > 1e-9 * scale, np.sqrt(3.0) * far, np.inf)
    return np.concatenate([radii, np.ones(8)])


def hinge_reach(vertices, faces, weights, group, pivot, axis, limits, *, max_stretch: float = MAX_STRETCH,
                p_stretch: float = P_STRETCH, share: float = HINGE_SHARE, steps: int = 24,
                follows=(), follow: float = 0.0, others=()) -> tuple:
    """(lo, hi) radians: how far a hinge may turn its joints ``group`` (summed weights, turned
    together about ``pivot`` and ``axis``) each way within ``limits`` before the skinned mesh
    breaks the targets above (bisection on the skinned mesh; the limit itself when it holds).
    A turn is not a translation, so the weight slopes that bound a region's reach say little
    about it: the chin swings, the lips part, the cheeks stretch -- the mesh is measured.
    ``follows``: joints turned by ``follow`` of the angle meanwhile (the mouth corners);
    ``others``: [(joints, pivot)] turned by the same angle about their own pivots meanwhile
    (the other lid: both close together, and the skin between them feels both)."""
    from .deformation import MeshGauge
    from .quaternion import from_axis_angle, to_matrix

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    budget = int(share * len(MeshGauge(v, f).edges))
    csc = scipy.sparse.csc_matrix(weights)

    def column(joints):
        return np.asarray(csc[:, np.asarray(joints, dtype=np.int64)].sum(axis=1)).reshape(-1)

    # (summed weights, pivot, share of the angle) of every part the turn moves
    parts = [(column(group), pivot, 1.0)] + [(column(g), p, 1.0) for g, p in others]
    if len(follows):
        parts.append((column(follows), pivot, float(follow)))
    moving = np.zeros(len(v), dtype=bool)
    for w, _, _ in parts:
        moving |= w > 0
    near = f[moving[f].any(axis=1)]                 # the triangles the turn can change
    used = np.unique(near)
    gauge = MeshGauge(v[used], np.searchsorted(used, near))
    vu = v[used]
    parts = [(w[used], vu - np.asarray(p, dtype=np.float64), k) for w, p, k in parts]
    a = np.asarray(axis, dtype=np.float64)

    def holds(theta):
        moved = vu.copy()
        for w, arm, k in parts:
            m = to_matrix(from_axis_angle(a, k * theta)) - np.eye(3)
            moved += w[:, None] * (arm @ m.T)
        d = gauge.measure(moved)
        return d.flips == 0 and d.max_stretch <= max_stretch and int((d.stretch > p_stretch).sum()) <= budget

    def furthest(end):
        if end == 0 or holds(end):
            return end
        ok, bad = 0.0, end
        for _ in range(steps):
            mid = 0.5 * (ok + bad)
            ok, bad = (mid, bad) if holds(mid) else (ok, mid)
        return ok

    return furthest(float(limits[0])), furthest(float(limits[1]))


class RegionReach:
    """The spacing and reach limits of one region (see the module docstring).

    Parameters
    ----------
    rest : (t, 3) the region's rest joints, in region order
    reach : float, ρ_R (inf: no reach limit)
    spacing : float, SPACING
    joint_reach : (t,) each joint's spread limit, or None
    directional : (14,) :func:`directional_reach` or None: the region's rigid reach in each
        direction (``reach`` then bounds it too)
    """

    def __init__(self, rest, reach: float, spacing: float = SPACING, joint_reach=None, directional=None):
        self.rest = np.asarray(rest, dtype=np.float64)
        self.reach = float(reach)
        self.directional = None if directional is None else np.asarray(directional, dtype=np.float64)
        if joint_reach is None and self.directional is not None:
            joint_reach = np.full(len(self.rest), np.inf)
        self.joint_reach = None if joint_reach is None else np.asarray(joint_reach, dtype=np.float64)
        gap = np.linalg.norm(np.diff(self.rest, axis=0), axis=1)
        self.allowed = spacing * gap if len(gap) else None      # (t-1,) per neighbour pair
        if self.allowed is not None and np.any(self.allowed <= 0):
            self.allowed = np.where(self.allowed > 0, self.allowed, np.inf)
        # the same as arrays for the compiled limit (empty: no such limit)
        self.rest = np.ascontiguousarray(self.rest)
        # the directional reach rides behind the joints' spread limits (``kernels.reach_limit``)
        self.joint_reach_array = np.ascontiguousarray(
            np.zeros(0) if self.joint_reach is None else
            self.joint_reach if self.directional is None else
            np.concatenate([self.joint_reach, self.directional]), dtype=np.float64)
        self.allowed_array = np.ascontiguousarray(
            np.zeros(0) if self.allowed is None else self.allowed, dtype=np.float64)

    def limit_rows(self, rows) -> tuple:
        """(rows, factor) for joint positions as rows of 3 floats: the same object and 1.0
        when within the limits, else new rows (``core.kernels.reach_limit``)."""
        pos = np.array(rows, dtype=np.float64).reshape(-1, 3)
        out = np.empty_like(pos)
        factor = kernels.reach_limit(pos, self.rest, self.joint_reach_array, self.allowed_array,
                                     self.reach, out)
        if factor == 1.0:
            return rows, 1.0
        return out.tolist(), factor

    def limit(self, positions) -> tuple:
        """(positions, factor): ``positions`` (t, 3) within the limits, and the factor by
        which the displacement was scaled (1.0: unchanged, the same array returned)."""
        out, factor = self.limit_rows(_rows(positions))
        if factor == 1.0:
            return positions, 1.0
        return np.array(out, dtype=np.float64), factor

    def radius_along(self, u) -> float:
        """How far the region may move rigidly along ``u``."""
        if self.directional is None:
            return self.reach
        return min(self.reach, radius_along(self.directional, u))


def _rows(positions):
    return positions.tolist() if isinstance(positions, np.ndarray) else positions
