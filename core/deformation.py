"""How well a mesh deforms: per-edge stretch and flipped triangles (pure numpy).

- :class:`MeshGauge` -- the rest mesh's edges, edge lengths and face normals, computed once
  (load time); :meth:`MeshGauge.measure` compares a deformed copy of the mesh with them.
- stretch of an edge: ``max(L / L0, L0 / L)`` (1 = unchanged; 2 = twice or half as long);
- a triangle is **flipped** when its deformed normal points against its rest normal (the
  surface folded over itself there).

The benchmark (``benchmarks/bench_deformation.py``) and the session's fold guard
(``core/reach.py``) both measure with this one class.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def mesh_edges(faces) -> np.ndarray:
    """(E, 2) int64: the unique undirected edges of a triangle list, each (low, high)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    n = int(e.max()) + 1 if len(e) else 1
    key = np.unique(e[:, 0] * n + e[:, 1])          # (low, high) in lexicographic order
    e = np.column_stack([key // n, key % n])
    return e[e[:, 0] != e[:, 1]]


def border_edges(faces) -> np.ndarray:
    """(B, 2) int64: the edges of a triangle list that belong to one triangle only (its open
    border: a lip seam, an eye's opening, a cut neck), each (low, high)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges[counts == 1]


@dataclass(frozen=True)
class Deformation:
    """What :meth:`MeshGauge.measure` found.

    ``stretch`` : (E,) float, max(L/L0, L0/L) per edge.
    ``flipped`` : (F,) bool, triangles whose normal turned against the rest normal.
    """

    stretch: np.ndarray
    flipped: np.ndarray

    @property
    def max_stretch(self) -> float:
        return float(self.stretch.max()) if len(self.stretch) else 1.0

    def stretch_percentile(self, q: float = 99.9) -> float:
        return float(np.percentile(self.stretch, q)) if len(self.stretch) else 1.0

    @property
    def flips(self) -> int:
        return int(self.flipped.sum())

    def summary(self) -> dict:
        return {"max": self.max_stretch, "p999": self.stretch_percentile(99.9), "flips": self.flips}


class MeshGauge:
    """A rest mesh's edges and normals, to measure deformed copies of it.

    Parameters
    ----------
    vertices : (V, 3) float, rest mesh
    faces : (F, 3) int
    """

    def __init__(self, vertices, faces):
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"vertices (V, 3) and faces (F, 3) expected, got {v.shape}, {f.shape}")
        self.faces = f
        self.edges = mesh_edges(f)
        length = np.linalg.norm(v[self.edges[:, 1]] - v[self.edges[:, 0]], axis=1)
        keep = length > 0                       # zero-length edges have no stretch to speak of
        self.edges, self.rest_length = self.edges[keep], length[keep]
        n = self._normals(v)
        area2 = np.linalg.norm(n, axis=1)
        self.real = area2 > 1e-12 * max(float(area2.max()), 1e-300)   # degenerate faces: skipped
        self.rest_normals = n

    def _normals(self, v):
        a, b, c = v[self.faces[:, 0]], v[self.faces[:, 1]], v[self.faces[:, 2]]
        return np.cross(b - a, c - a)

    def measure(self, deformed) -> Deformation:
        """Stretch per edge and flipped triangles of ``deformed`` (V, 3), same topology."""
        d = np.asarray(deformed, dtype=np.float64)
        length = np.linalg.norm(d[self.edges[:, 1]] - d[self.edges[:, 0]], axis=1)
        ratio = length / self.rest_length
        with np.errstate(divide="ignore"):
            stretch = np.maximum(ratio, np.where(ratio > 0, 1.0 / ratio, np.inf))
        dots = np.einsum("ij,ij->i", self._normals(d), self.rest_normals)
        return Deformation(stretch, self.real & (dots <= 0))
