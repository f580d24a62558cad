"""Reduced levels of detail of a character's mesh for the studio page's 3D view.

A software rasteriser (SwiftShader, as in CI's Chromium) pays per triangle, so while a stroke
is drawn the page may draw a reduced level (``Renderer.calibrate`` chooses from timings); at
rest it draws the whole mesh. Each level is a quadric simplification of the mesh
(``fast_simplification``: Fast Quadric Mesh Simplification, edge collapses to the point of least
quadric error, with its fold-over checks), its open borders (a lip seam, the neck) kept where
they are and none added: no cracks (``core.deformation.border_edges`` of a level equals the full mesh's,
tested); the BORDER_RINGS rings of triangles along a border (the lips at a lip seam) are kept
whole, and the rest is reduced to the fraction (so a level has a little more than it). The skin weights and normals are carried to the reduced vertices: each reduced vertex
takes the mean of the weight rows (renormalised) and of the normals (made unit) of the full
mesh's vertices collapsed into it, so a level deforms as the full mesh does around it and is
lit as the full mesh is (normals of the coarse triangles themselves would show facets at the
lips and lids).

Built once per character, with its ``/api/character`` document (``character_json.describe``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse

from characters.gltf_build import vertex_normals
from core.deformation import border_edges

#: Triangle fractions of the reduced levels, coarsest last (below ~30 % the default head's
#: brows and lips show facets: out/screenshots/01b-levels-of-detail.png).
FRACTIONS = (0.5, 0.3)

#: Triangle fraction of the level the inside of an open mesh is drawn from while things move
#: (flat and dark, seen only through the openings: its shape hardly shows).
INSIDE_FRACTION = 0.06

#: Rings of triangles around the open border kept whole in every level.
BORDER_RINGS = 6

#: A level with fewer triangles than this is not worth one (tiny meshes are drawn whole).
MIN_TRIANGLES = 300


@dataclass(frozen=True)
class Level:
    """One reduced level: ``vertices`` (n, 3) float32, ``faces`` (m, 3) uint32 into them,
    ``weights`` (n, J) sparse CSR skin weights (rows sum to 1), ``normals`` (n, 3) float32 unit."""
    vertices: np.ndarray
    faces: np.ndarray
    weights: scipy.sparse.csr_matrix
    normals: np.ndarray


def reduced_level(vertices, faces, weights, fraction: float) -> Level:
    """About ``fraction`` of the triangles of ``faces``, with skin weights.

    vertices : (V, 3) float
    faces : (F, 3) int, indices into vertices
    weights : (V, J) sparse or dense float skin weights, rows sum to 1
    fraction : float in (0, 1)
    """
    import fast_simplification

    v = np.ascontiguousarray(vertices, dtype=np.float32)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    w = scipy.sparse.csr_matrix(weights, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"expected (V, 3) vertices and (F, 3) faces, got {v.shape} and {f.shape}")
    if w.shape[0] != len(v):
        raise ValueError(f"weights have {w.shape[0]} rows for {len(v)} vertices")
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie in (0, 1), got {fraction}")
    # The triangles within BORDER_RINGS rings of the open border (the lips along a lip seam,
    # the eyelids along an eye's opening) stay whole: simplified, their slivers between the
    # kept border and the collapsed rows show as a saw-tooth of facets. The rest is simplified
    # with its own border (the cut) kept, vertex for vertex: the two parts join without a crack.
    near = np.zeros(len(v), dtype=bool)
    near[border_edges(f).ravel()] = True
    for _ in range(BORDER_RINGS):
        near[f[near[f].any(axis=1)].ravel()] = True
    whole = near[f].all(axis=1)
    rest = f[~whole]
    used = np.unique(rest)
    local = np.full(len(v), -1, dtype=np.int64)
    local[used] = np.arange(len(used))
    # The rest is reduced to the fraction itself (a mesh with long borders, the Lee Perry-Smith
    # head's eyes and mouth, keeps more than the fraction in all: its face is never starved).
    _, _, collapses = fast_simplification.simplify(v[used], local[rest].astype(np.int32),
                                                   target_reduction=1.0 - fraction,
                                                   preserve_border=True, return_collapses=True)
    points, tris, merged = fast_simplification.replay_simplification(v[used], local[rest].astype(np.int32), collapses)
    # `into[i]`: the reduced vertex full vertex i became (-1: in no triangle); the whole part's
    # vertices off the cut are appended as they are.
    into = np.full(len(v), -1, dtype=np.int64)
    into[used] = np.asarray(merged)
    extra = np.setdiff1d(np.unique(f[whole]), used)
    into[extra] = len(points) + np.arange(len(extra))
    points = np.concatenate([np.asarray(points, dtype=np.float32), v[extra]])
    t = np.concatenate([np.asarray(tris, dtype=np.int64), into[f[whole]]])
    # A triangle twice (the same corners, either winding) is a sliver folded flat by the
    # collapses: both copies go, closing the surface over it.
    _, inverse, counts = np.unique(np.sort(t, axis=1), axis=0, return_inverse=True, return_counts=True)
    t = t[counts[inverse.ravel()] == 1]
    # Skin weights and normals: the means over the full vertices merged into each reduced one.
    keep = np.flatnonzero(into >= 0)
    merge = scipy.sparse.csr_matrix((np.ones(len(keep)), (into[keep], keep)), shape=(len(points), len(v)))
    lw = scipy.sparse.csr_matrix(merge @ w)
    sums = np.asarray(lw.sum(axis=1)).ravel()
    lw = scipy.sparse.csr_matrix(scipy.sparse.diags(1.0 / np.where(sums > 0, sums, 1.0)) @ lw)
    n = merge @ vertex_normals(v, f).astype(np.float64)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 1e-12, n / np.where(length > 1e-12, length, 1.0), [0.0, 0.0, 1.0])
    return Level(np.ascontiguousarray(points, dtype=np.float32), np.ascontiguousarray(t, dtype=np.uint32), lw,
                 np.ascontiguousarray(n, dtype=np.float32))


def reduced_levels(vertices, faces, weights, fractions=FRACTIONS) -> list[Level]:
    """The :func:`reduced_level` of each fraction, finest first; levels below
    ``MIN_TRIANGLES`` triangles are left out."""
    out = []
    for fraction in fractions:
        if fraction * len(faces) < MIN_TRIANGLES:
            break
        out.append(reduced_level(vertices, faces, weights, fraction))
    return out
