"""Automatic skin weights: bounded Gaussian falloff of geodesic distance, with a root remainder.

For a mesh and a set of joint positions (e.g. joints given in a manifest for an OBJ, or the
face rig that :mod:`~characters.autorig` places on a scan), each vertex v gets

    raw_j(v) = exp(-(g_j(v) / sigma_j)^2 / 2)        for g_j(v) <= cutoff * sigma_j, else 0
    rest(v)  = prod_{j not a root} (1 - raw_j(v))    the share no joint claims
    raw_r(v) = raw_r(v) as above + rest(v) / R       for each of the R root joints (parent -1)
    w_j(v)   = raw_j(v) / sum_k raw_k(v)

- ``g_j(v)`` is a geodesic-like distance: the length of the shortest path along mesh edges
  from the vertex nearest the joint, plus that vertex's straight-line distance to the joint.
  Following the surface (instead of straight lines) keeps the upper lip from pulling the lower
  lip when the mouth is a slit, and keeps separate pieces of a mesh (eyeballs, teeth)
  unaffected by joints on other pieces.
- ``sigma_j`` is the joint's radius: ``radius_scale`` times the distance to the nearest other
  non-root joint (so dense joint clusters get tight falloffs and lone joints wide ones),
  unless a radius is given explicitly for that joint.
- ``rest`` goes to the roots: far from every joint the root takes everything (the head stays
  rigid), on a joint that joint takes everything, in between the weights blend smoothly.

Every weight is a smooth (C-infinity inside the cutoff, continuous at it because the Gaussian
is ~1e-3 there) function of distance, the rows sum to 1 exactly, and weights below
``min_weight`` are dropped (then rows are renormalised) to keep the matrix sparse.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

#: Multiple of the nearest-joint spacing used as a joint's Gaussian radius.
RADIUS_SCALE = 0.55
#: Gaussians are cut at this many radii (exp(-cutoff^2 / 2) ~ 1e-3 at 3.7).
CUTOFF = 3.7
MIN_WEIGHT = 1e-4


def edge_graph(vertices: np.ndarray, faces: np.ndarray) -> scipy.sparse.csr_matrix:
    """(V, V) symmetric sparse matrix of mesh edge lengths."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    e = e[e[:, 0] != e[:, 1]]
    length = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    length = np.maximum(length, 1e-12)  # zero-length edges would vanish from a sparse matrix
    n = len(vertices)
    g = scipy.sparse.coo_matrix((length, (e[:, 0], e[:, 1])), shape=(n, n))
    return (g + g.T).tocsr()


def joint_radii(positions: np.ndarray, parents: np.ndarray, radius_scale: float = RADIUS_SCALE,
                radii: dict | None = None, names=None) -> np.ndarray:
    """(J,) Gaussian radius per joint: ``radius_scale`` x distance to the nearest other
    non-root joint (roots use the median of the others); ``radii`` {name: radius} overrides."""
    positions = np.asarray(positions, dtype=np.float64)
    J = len(positions)
    leaf = np.flatnonzero(np.asarray(parents) >= 0)
    if len(leaf) < 2:
        leaf = np.arange(J)
    r = np.zeros(J)
    if len(leaf) >= 2:
        d, _ = cKDTree(positions[leaf]).query(positions, k=2)
        nearest = np.where(np.isin(np.arange(J), leaf), d[:, 1], d[:, 0])
        span = np.ptp(positions, axis=0).max() or 1.0
        r = radius_scale * np.maximum(nearest, 1e-3 * span)
    else:
        r[:] = 1.0
    given = np.zeros(J, dtype=bool)
    for name, value in (radii or {}).items():
        k = list(names).index(name)
        r[k], given[k] = float(value), True
    roots = (np.asarray(parents) < 0) & ~given
    others = np.asarray(parents) >= 0
    if np.any(others):
        r[roots] = np.median(r[others])
    return r


def auto_weights(vertices, faces, positions, parents, *, names=None, radii: dict | None = None,
                 radius_scale: float = RADIUS_SCALE, cutoff: float = CUTOFF, min_weight: float = MIN_WEIGHT) -> scipy.sparse.csr_matrix:
    """Skin weights for a mesh and joint positions (method in the module docstring).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    positions : (J, 3) float, joint rest positions
    parents : (J,) int, -1 marks a root (roots take the remainder)
    names : (J,) str, needed only when ``radii`` names joints
    radii : {joint name: radius} overriding the automatic radius

    Returns
    -------
    (V, J) scipy.sparse.csr_matrix, rows sum to 1
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p = np.asarray(positions, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"vertices (V, 3) and positions (J, 3) expected, got {v.shape}, {p.shape}")
    if parents.shape != (len(p),):
        raise ValueError(f"parents: expected ({len(p)},), got {parents.shape}")
    V, J = len(v), len(p)
    sigma = joint_radii(p, parents, radius_scale, radii, names)
    graph = edge_graph(v, f)
    near_d, near_i = cKDTree(v).query(p)
    roots = np.flatnonzero(parents < 0)
    if len(roots) == 0:
        roots = np.array([0])
    rows, cols, vals = [], [], []
    log_rest = np.zeros(V)
    is_root = np.zeros(J, dtype=bool)
    is_root[roots] = True
    for j in range(J):
        limit = cutoff * sigma[j]
        if near_d[j] > limit:
            continue
        g = scipy.sparse.csgraph.dijkstra(graph, indices=int(near_i[j]), limit=limit - near_d[j])
        g = g + near_d[j]
        hit = np.flatnonzero(g <= limit)
        raw = np.exp(-0.5 * (g[hit] / sigma[j]) ** 2)
        rows.append(hit), cols.append(np.full(len(hit), j)), vals.append(raw)
        if not is_root[j]:
            log_rest[hit] += np.log1p(-np.minimum(raw, 1.0 - 1e-15))
    rest = np.exp(log_rest) / len(roots)
    for r in roots:
        rows.append(np.arange(V)), cols.append(np.full(V, r)), vals.append(rest)
    raw = scipy.sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                  shape=(V, J))
    raw.sum_duplicates()
    raw.data = np.maximum(raw.data, 0.0)
    sums = np.asarray(raw.sum(axis=1)).reshape(-1)
    if np.any(sums <= 0):  # only if the roots are joints whose raw is 0 and rest is 0: impossible
        raise ValueError("auto_weights: a vertex got no weight")
    w = _normalise(raw)
    w.data[w.data < min_weight] = 0.0
    w.eliminate_zeros()
    return _normalise(w)


def _normalise(w: scipy.sparse.csr_matrix) -> scipy.sparse.csr_matrix:
    sums = np.asarray(w.sum(axis=1)).reshape(-1)
    return scipy.sparse.csr_matrix(scipy.sparse.diags(1.0 / sums) @ w)
