"""Reduced levels of detail of a character's mesh for the studio page's 3D view.

A software rasteriser (SwiftShader, as in CI's Chromium) pays per triangle, so while a stroke
is drawn the page may draw a reduced level (``Renderer.calibrate`` chooses from timings); at
rest it draws the whole mesh. Each level is an *index list into the full mesh's vertices*: the
edge collapses of a quadric simplification (``fast_simplification``, Fast Quadric Mesh
Simplification) replayed as half-edge collapses, every removed vertex merged into the vertex
that survives it, at that vertex's own position. So a level needs no vertex data of its own:
the page draws it from the full mesh's buffers (positions, normals, skin joints and weights
uploaded once), and every kept vertex keeps its own normal and skin weights exactly. The
simplification keeps the mesh's open borders (a lip seam, the neck) where they are and adds
none: no cracks (``boundary_edges`` of a level equals the full mesh's, tested).

Built once per character, with its ``/api/character`` document (``character_json.describe``).
"""
from __future__ import annotations

import numpy as np

#: Triangle fractions of the reduced levels, coarsest last.
FRACTIONS = (0.5, 0.25, 0.125)

#: A level with fewer triangles than this is not worth one (tiny meshes are drawn whole).
MIN_TRIANGLES = 300


def _roots(parent: np.ndarray) -> np.ndarray:
    """The surviving vertex of each vertex, following ``parent`` chains to their ends."""
    root = parent.copy()
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            return root
        root = nxt


def reduced_level(vertices, faces, fraction: float) -> np.ndarray:
    """One reduced level: ``(m, 3) uint32`` indices into ``vertices``, about ``fraction`` of the
    triangles of ``faces``.

    vertices : (n, 3) float
    faces : (f, 3) int, indices into vertices
    fraction : float in (0, 1)
    """
    import fast_simplification

    v = np.ascontiguousarray(vertices, dtype=np.float32)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"expected (n, 3) vertices and (f, 3) faces, got {v.shape} and {f.shape}")
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie in (0, 1), got {fraction}")
    _, _, collapses = fast_simplification.simplify(v, f, target_reduction=1.0 - fraction,
                                                   preserve_border=True, return_collapses=True)
    parent = np.arange(len(v))
    for kept, removed in np.asarray(collapses, dtype=np.int64).reshape(-1, 2):
        parent[removed] = kept                      # `removed` was collapsed into `kept`
    t = _roots(parent)[f.astype(np.int64)]
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    # A triangle twice (the same corners, either winding) is a sliver folded flat by the
    # collapses: both copies go, closing the surface over it.
    _, inverse, counts = np.unique(np.sort(t, axis=1), axis=0, return_inverse=True, return_counts=True)
    return np.ascontiguousarray(t[counts[inverse.ravel()] == 1], dtype=np.uint32)


def reduced_levels(vertices, faces, fractions=FRACTIONS) -> list[np.ndarray]:
    """The reduced levels of :func:`reduced_level` for each fraction, finest first; levels
    below ``MIN_TRIANGLES`` triangles are left out."""
    out = []
    for fraction in fractions:
        if fraction * len(faces) < MIN_TRIANGLES:
            break
        out.append(reduced_level(vertices, faces, fraction))
    return out


def boundary_edges(faces) -> int:
    """How many edges of ``faces`` (f, 3) belong to one triangle only (the mesh's open border)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return int((counts == 1).sum())
