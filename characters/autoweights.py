"""Automatic skin weights: smooth functions on the surface, one per joint, the root taking the rest.

Two methods, compared side by side by ``benchmarks/bench_deformation.py`` (docs/method.md):

- ``"biharmonic"`` (the default) -- the weights minimise the Laplacian energy of the surface
  (libigl's ``harmonic`` with k = 2, cotangent Laplacian): w_j = 1 on joint j's **handle
  patch** -- the vertex nearest the joint and the surface within ``HANDLE_SCALE`` (0.14) of
  the median joint spacing of it, the skin that moves with the joint -- and 0 on the other
  joints' patches, and every vertex *outside* the joints' supports (below) is held by the
  root(s). The patch makes the weights depend on distances, not on the tessellation: where the
  mesh near a joint is finer than the patch (Lee Perry-Smith's mouth corners, lip line,
  nostrils and inner lid corners: 2-21 vertices within its 2.6 mm), a one-vertex constraint
  spikes the weight over edges a fraction of a millimetre long -- the edges that bound a
  region's reach -- while the patch moves them together (measured, ``docs/method.md``: every
  range of the Lee Perry-Smith head grows, 0.1-0.9 mm); on a coarser mesh it is the joint's
  vertex alone. The result is clamped to [0, 1], small weights dropped and rows normalised.
  Being intrinsic to the surface, the weights follow it: across an open mouth slit or between
  the lids of an open eye they meet only around the corners, and separate pieces (eyeballs,
  teeth) are out of every support, so they stay with the root. Measured: the smoothest weights
  of the three (fewest stretched edges, no folds), computed in a fraction of a second;
  ``"bbw"`` (libigl's bounded biharmonic weights, Jacobson et al. 2011: the same energy with 0
  <= w <= 1 as constraints) deforms about the same and takes ~100x longer.
- ``"geodesic"`` -- a bounded Gaussian falloff of the geodesic distance (below).

The **support** of joint j: the vertices whose geodesic distance g_j(v) (Dijkstra along mesh
edges from the vertex nearest the joint, plus that vertex's distance to the joint) is at most
``cutoff * sigma_j``; ``sigma_j`` is ``radius_scale`` times the distance to the nearest other
non-root joint (dense clusters get tight supports, lone joints wide ones) unless a radius is
given for that joint.

The geodesic method: each vertex v gets

    raw_j(v) = exp(-(g_j(v) / sigma_j)^2 / 2)        for g_j(v) <= cutoff * sigma_j, else 0
    rest(v)  = prod_{j not a root} (1 - raw_j(v))    the share no joint claims
    raw_r(v) = raw_r(v) as above + rest(v) / R       for each of the R root joints (parent -1)
    w_j(v)   = raw_j(v) / sum_k raw_k(v)

Either way the rows sum to 1 and weights below ``min_weight`` are dropped (then rows are
renormalised) to keep the matrix sparse; then each vertex keeps its ``MAX_INFLUENCES`` (4)
largest weights, renormalised (:func:`limit_influences`): the one set of weights the studio,
``render``, the benchmarks and the glTF export (whose ``JOINTS_0``/``WEIGHTS_0`` hold 4) all use.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

from .errors import RigError

#: Multiple of the nearest-joint spacing used as a joint's Gaussian radius.
RADIUS_SCALE = 0.55
#: Gaussians are cut at this many radii (exp(-cutoff^2 / 2) ~ 1e-3 at 3.7).
CUTOFF = 3.7
MIN_WEIGHT = 1e-4
#: Radius of each joint's handle patch (the skin around the joint that moves with it: weight 1),
#: as a fraction of the median distance between neighbouring joints (biharmonic and bbw
#: methods; ``benchmarks/bench_deformation.py``, docs/method.md: 0.14 of Lee Perry-Smith's
#: 18 mm, 2.6 mm, lifts its brows 8.9 -> 9.5 mm and parts its lips 14.3 -> 15.1 mm).
HANDLE_SCALE = 0.14
#: Joints per vertex: glTF's one JOINTS_0/WEIGHTS_0 set carries 4.
MAX_INFLUENCES = 4
METHODS = ("biharmonic", "bbw", "geodesic")
DEFAULT_METHOD = "biharmonic"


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
                 radius_scale: float = RADIUS_SCALE, cutoff: float = CUTOFF, min_weight: float = MIN_WEIGHT,
                 method: str = DEFAULT_METHOD, max_influences: int | None = MAX_INFLUENCES,
                 handle_scale: float = HANDLE_SCALE) -> scipy.sparse.csr_matrix:
    """Skin weights for a mesh and joint positions (methods in the module docstring).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    positions : (J, 3) float, joint rest positions
    parents : (J,) int, -1 marks a root (roots take the remainder)
    names : (J,) str, needed only when ``radii`` names joints
    radii : {joint name: radius} overriding the automatic radius
    method : ``"biharmonic"`` (default), ``"bbw"`` or ``"geodesic"``
    max_influences : joints kept per vertex (None: all; a caller that prunes itself)
    handle_scale : radius of each joint's handle patch (weight 1 on the surface around the
        joint), a fraction of the median distance between neighbouring non-root joints
        (biharmonic and bbw; 0: the joint's nearest vertex alone)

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
    if method not in METHODS:
        raise RigError(f"method: expected one of {list(METHODS)}, got {method!r}")
    V, J = len(v), len(p)
    sigma = joint_radii(p, parents, radius_scale, radii, names)
    graph = edge_graph(v, f)
    near_d, near_i = cKDTree(v).query(p)
    roots = np.flatnonzero(parents < 0)
    if len(roots) == 0:
        roots = np.array([0])
    if method != "geodesic":
        w = _smooth_weights(v, f, graph, near_d, near_i, sigma * cutoff, roots, min_weight,
                            bounded=method == "bbw", patch=handle_scale * joint_spacing(p, parents))
        return w if max_influences is None else limit_influences(w, max_influences)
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
        raise RigError("auto_weights: a vertex got no weight")
    w = _normalise(raw)
    w.data[w.data < min_weight] = 0.0
    w.eliminate_zeros()
    w = _normalise(w)
    return w if max_influences is None else limit_influences(w, max_influences)


def joint_spacing(positions, parents) -> float:
    """The median distance from a non-root joint to its nearest other non-root joint."""
    leaf = np.asarray(positions, dtype=np.float64)[np.asarray(parents) >= 0]
    if len(leaf) < 2:
        return 0.0
    d, _ = cKDTree(leaf).query(leaf, k=2)
    return float(np.median(d[:, 1]))


def _smooth_weights(v, f, graph, near_d, near_i, limit, roots, min_weight, bounded, patch=0.0):
    """Biharmonic (or bounded biharmonic) weights: each joint's handle patch (its nearest
    vertex and the surface within ``patch`` of it along the edges) holds 1 for it, every
    vertex outside all supports holds the root(s); libigl solves for the rest."""
    import igl

    V, J = len(v), len(limit)
    is_root = np.zeros(J, dtype=bool)
    is_root[roots] = True
    inside = np.zeros(V, dtype=bool)
    handles = [j for j in range(J) if not is_root[j] and near_d[j] <= limit[j]]
    for j in handles:
        g = scipy.sparse.csgraph.dijkstra(graph, indices=int(near_i[j]), limit=limit[j] - near_d[j])
        inside |= g + near_d[j] <= limit[j]
    used = np.zeros(V, dtype=bool)
    used[f.reshape(-1)] = True
    far = np.flatnonzero(~inside | ~used)          # unreferenced vertices go to the root too
    hv = near_i[handles]
    if len(np.unique(hv)) != len(hv):
        raise RigError("auto_weights: two joints share their nearest vertex; move them apart "
                         "or use method 'geodesic'")
    held, owner = [hv], [np.asarray(handles, dtype=np.int64)]
    if patch > 0:
        for j in handles:
            r = min(patch, limit[j] - near_d[j])           # within the joint's support
            g = scipy.sparse.csgraph.dijkstra(graph, indices=int(near_i[j]), limit=r)
            around = np.setdiff1d(np.flatnonzero(g <= r), hv)
            held.append(around), owner.append(np.full(len(around), j))
    held, owner = np.concatenate(held), np.concatenate(owner)
    held, first = np.unique(held, return_index=True)    # a vertex in two patches: the first
    owner = owner[first]
    far = np.setdiff1d(far, held)
    b = np.concatenate([held, far]).astype(np.int64)
    bc = np.zeros((len(b), J))
    bc[np.arange(len(held)), owner] = 1.0
    bc[len(held):, roots] = 1.0 / len(roots)
    if bounded:
        w = igl.bbw(v, f, b, bc, partition_unity=False, max_iter=20)
    else:
        w = igl.harmonic(v, f, b, bc, 2)
    if not np.all(np.isfinite(w)):
        raise RigError("auto_weights: the surface's Laplacian is degenerate (zero-area triangles?); "
                         "use method 'geodesic'")
    w = np.clip(w, 0.0, 1.0)
    w[w < min_weight] = 0.0
    sums = w.sum(axis=1)
    empty = sums <= 0
    w[empty, roots[0]] = 1.0                       # cannot happen with a root held far away
    return _normalise(scipy.sparse.csr_matrix(w))


def limit_influences(weights, max_influences: int = MAX_INFLUENCES) -> scipy.sparse.csr_matrix:
    """(V, J) csr: each row's ``max_influences`` largest weights (ties: the lower joint index),
    renormalised to sum to 1; a row already within the count keeps its values."""
    w = scipy.sparse.csr_matrix(weights, dtype=np.float64)
    w.sum_duplicates()
    w.eliminate_zeros()
    counts = np.diff(w.indptr)
    if len(counts) == 0 or counts.max() <= max_influences:
        return w
    for r in np.flatnonzero(counts > max_influences):
        lo, hi = w.indptr[r], w.indptr[r + 1]
        order = np.lexsort((w.indices[lo:hi], -w.data[lo:hi]))[max_influences:]
        w.data[lo + order] = 0.0
    w.eliminate_zeros()
    return _normalise(w)


def _normalise(w: scipy.sparse.csr_matrix) -> scipy.sparse.csr_matrix:
    sums = np.asarray(w.sum(axis=1)).reshape(-1)
    return scipy.sparse.csr_matrix(scipy.sparse.diags(1.0 / sums) @ w)
