"""Ray casting and nearest-point queries on the reference mesh R_m.

One embreex scene per mesh, built once at load (paper §4.1 casts every sample onto R_m).
Embree works in float32; every hit is refined in float64 by intersecting the ray with the
hit triangle's plane, so hit points lie on R_m to float64 precision.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import kernels

_NAN = float("nan")


class RayCaster:
    """Ray and nearest-point queries on a fixed triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    """

    def __init__(self, vertices, faces):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.vertices = np.array(vertices, dtype=np.float64)      # own, writable copies
        self.faces = np.array(faces, dtype=np.int64)
        tri = self.vertices[self.faces]                    # (F, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(n, axis=1)
        self.face_normals = n / np.where(area2 > 0, area2, 1.0)[:, None]
        self._scene = rtcore_scene.EmbreeScene()
        # Keep a reference: embree reads the vertex buffer for the scene's lifetime.
        self._tri32 = np.ascontiguousarray(tri, dtype=np.float32)
        TriangleMesh(self._scene, self._tri32)
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        self.bounds = np.stack([lo, hi])
        self.scale = float(np.linalg.norm(hi - lo))
        # Nearest-point support: vertex KD-tree + vertex -> incident faces.
        self._tree = cKDTree(self.vertices)
        order = np.argsort(self.faces.reshape(-1), kind="stable")
        self._vf_faces = (order // 3).astype(np.int64)
        self._vf_start = np.searchsorted(self.faces.reshape(-1)[order], np.arange(len(self.vertices) + 1))
        edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
        self._max_edge = float(edges.max())
        self._tri = tri
        self._plane = np.einsum("ij,ij->i", self.face_normals, tri[:, 0])   # n_f . v0_f
        self._along = {}
        self._normals_py = [tuple(n) for n in self.face_normals.tolist()]
        self._one = (np.empty((1, 3), dtype=np.float32), np.empty((1, 3), dtype=np.float32))
        self._scratch = {}        # ray count -> float64 / float32 ray buffers (reused per call)
        self._plane_py = self._plane.tolist()

    def along(self, direction) -> "RaysAlong":
        """The per-direction data of rays sharing one unit ``direction`` (made once per
        direction and kept: a canvas's view)."""
        d = np.asarray(direction, dtype=np.float64)
        key = d.tobytes()
        hit = self._along.get(key)
        if hit is None:
            hit = self._along[key] = RaysAlong(self, d)
        return hit

    def cast(self, origins, directions):
        """First hits of rays on the mesh.

        Parameters
        ----------
        origins, directions : (n, 3) float

        Returns
        -------
        points : (n, 3) float64, NaN where the ray misses
        faces : (n,) int64, -1 where the ray misses
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        prim = self._scene.run(o.astype(np.float32), d.astype(np.float32)).astype(np.int64)
        if prim.min() >= 0:
            nrm = self.face_normals[prim]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (self._plane[prim] - (nrm * o).sum(axis=1)) / (nrm * d).sum(axis=1)
            points = o + t[:, None] * d
            if np.isfinite(t).all():
                return points, prim
        else:
            points = np.full(o.shape, np.nan)
            hit = prim >= 0
            f = prim[hit]
            nrm = self.face_normals[f]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (self._plane[f] - (nrm * o[hit]).sum(axis=1)) / (nrm * d[hit]).sum(axis=1)
            points[hit] = o[hit] + t[:, None] * d[hit]
        bad = ~np.isfinite(points).all(axis=1)      # a miss, or a ray grazing its triangle
        points[bad] = np.nan
        return points, np.where(bad, -1, prim)

    def cast_between(self, rays, samples, n: int, idx) -> np.ndarray:
        """(k, 3) points on the mesh at fractional sample indices ``idx`` (k,) of a stroke:
        the rays of the two neighbouring samples (``rays`` (N, 6) origin + direction, the first
        ``n`` rows) interpolated and cast (one embree call), each hit refined in float64 as
        :meth:`cast` does; where an interpolated ray misses, the nearer sample's own hit
        (``samples`` (N, 3)). Compiled (``core.kernels.lerp_rays`` / ``refine_hits``)."""
        idx = np.ascontiguousarray(idx, dtype=np.float64)
        o64, d64, o32, d32, fallback = self.ray_buffers(len(idx))
        kernels.lerp_rays(rays, samples, n, idx, o64, d64, o32, d32, fallback)
        return self.cast_buffers(o64, d64, o32, d32, fallback)

    def cast_buffers(self, o64, d64, o32, d32, fallback) -> np.ndarray:
        """(k, 3) the hits of rays already in :meth:`ray_buffers` (one embree call on the
        float32 copies), refined in float64 (``core.kernels.refine_hits``); ``fallback``'s row
        where a ray misses."""
        out = np.empty((len(o64), 3))
        kernels.refine_hits(self._scene.run(o32, d32), o64, d64, self.face_normals, self._plane, fallback, out)
        return out

    def cast_buffers_hinged(self, o64, d64, o32, d32, fallback, rows, table) -> tuple:
        """(:meth:`cast_buffers`, with a region's hinge joints -- ``rows``, ``table``:
        ``core.hinge.region_table`` -- put on their arcs; their held factor, NaN: none held
        back) in one compiled call (``core.kernels.refine_hits_hinged``)."""
        out = np.empty((len(o64), 3))
        held = kernels.refine_hits_hinged(self._scene.run(o32, d32), o64, d64, self.face_normals, self._plane,
                                          fallback, out, rows, table)
        return out, held

    def cast_back(self, points, normals, offset: float) -> np.ndarray:
        """(t, 3) points put back on the mesh: a ray from ``offset`` outside each point along
        minus its ``normals`` row (one embree call); where it misses the point stays."""
        points = np.ascontiguousarray(points, dtype=np.float64)
        o64, d64, o32, d32, _ = self.ray_buffers(len(points))
        kernels.offset_rays(points, normals, float(offset), o64, d64, o32, d32)
        return self.cast_buffers(o64, d64, o32, d32, points)

    def faces_hit(self, o32, d32) -> np.ndarray:
        """(n,) int32: the face each ray (origins ``o32``, directions ``d32``: (n, 3) float32)
        hits first, -1 on a miss (one embree call)."""
        return self._scene.run(o32, d32)

    @property
    def planes(self) -> np.ndarray:
        """(F,) n_f . v0_f of each face (its plane: n_f . x = planes[f])."""
        return self._plane

    def ray_buffers(self, k: int, which: int = 0):
        """(o64, d64, o32, d32, fallback) scratch rays for ``k`` rays (overwritten by each call;
        ``which`` picks a second set, for a second cast in the same call)."""
        b = self._scratch.get((k, which))
        if b is None:
            b = self._scratch[(k, which)] = (np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3), dtype=np.float32),
                                             np.empty((k, 3), dtype=np.float32), np.empty((k, 3)))
        return b

    def cast_floats(self, origin: tuple, direction: tuple):
        """One ray whose origin and direction are tuples of three Python floats (a validated
        stroke sample's): (point (x, y, z) as Python floats, or None; face or -1). The
        per-sample path of mesh strokes: the float64 refinement is done in Python floats (a
        numpy call costs more than the arithmetic on three numbers), as :meth:`cast` does it."""
        ox, oy, oz = origin
        dx, dy, dz = direction
        o32, d32 = self._one
        o32[0, 0] = ox                      # (element by element: a tuple costs more)
        o32[0, 1] = oy
        o32[0, 2] = oz
        d32[0, 0] = dx
        d32[0, 1] = dy
        d32[0, 2] = dz
        f = int(self._scene.run(o32, d32)[0])
        if f < 0:
            return None, -1
        nx, ny, nz = self._normals_py[f]
        den = nx * dx + ny * dy + nz * dz
        if den == 0.0:
            return None, -1
        t = (self._plane_py[f] - (nx * ox + ny * oy + nz * oz)) / den
        return (ox + t * dx, oy + t * dy, oz + t * dz), f

    def nearest(self, points):
        """Closest points on the mesh (exact).

        The closest point of a query q lies on a triangle with a vertex within
        ``|q - nearest vertex| + longest edge`` of q, so only those triangles are tested.

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        closest : (n, 3) float64
        faces : (n,) int64
        normals : (n, 3) float64, unit face normals at the closest points
        """
        from trimesh.triangles import closest_point

        q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        dist, _ = self._tree.query(q)
        out = np.empty_like(q)
        out_f = np.empty(len(q), dtype=np.int64)
        for i, (qi, r) in enumerate(zip(q, dist)):
            verts = self._tree.query_ball_point(qi, r + self._max_edge + 1e-12)
            cand = np.unique(np.concatenate(
                [self._vf_faces[self._vf_start[v]:self._vf_start[v + 1]] for v in verts]))
            cp = closest_point(self._tri[cand], np.broadcast_to(qi, (len(cand), 3)))
            k = int(np.argmin(np.einsum("ij,ij->i", cp - qi, cp - qi)))
            out[i], out_f[i] = cp[k], cand[k]
        return out, out_f, self.face_normals[out_f]


class RaysAlong:
    """Rays of one shared unit direction on a :class:`RayCaster`'s mesh: the fast path of 2D
    canvases (one embree call per batch of origins; each distance refined in float64 on the
    hit triangle's plane, on Python floats: faster than numpy on a handful of rays).

    A ray from o meets face f's plane at t = (n_f . v0_f - n_f . o) / (n_f . d) = B_f - A_f . o,
    with A_f = n_f / (n_f . d) and B_f = n_f . v0_f / (n_f . d) computed once per direction
    (faces seen edge-on: NaN).
    """

    def __init__(self, caster: RayCaster, direction: np.ndarray):
        self._run = caster._scene.run
        with np.errstate(divide="ignore", invalid="ignore"):
            nd = caster.face_normals @ direction
            #: (F, 3) A_f and (F,) B_f (not to be written)
            self.coeff_a = np.ascontiguousarray(np.where(nd[:, None] != 0, caster.face_normals / nd[:, None], np.nan))
            self.coeff_b = np.ascontiguousarray(np.where(nd != 0, caster._plane / nd, np.nan))
        self._d32 = direction.astype(np.float32)
        self._dirs = {}            # n -> (n, 3) float32 copies of the direction
        self._faces = {}           # face -> (A_f, B_f) as Python floats

    def faces(self, origins32) -> np.ndarray:
        """(n,) int32: the face each ray from ``origins32`` ((n, 3) float32) hits first, -1
        on a miss (one embree call)."""
        n = len(origins32)
        d32 = self._dirs.get(n)
        if d32 is None:
            d32 = self._dirs[n] = np.ascontiguousarray(np.tile(self._d32, (n, 1)))
        return self._run(origins32, d32)

    def distances(self, origins) -> list:
        """Distances from each origin (rows of 3 floats) to the first hit, NaN on a miss."""
        n = len(origins)
        if not n:
            return []
        d32 = self._dirs.get(n)
        if d32 is None:
            d32 = self._dirs[n] = np.ascontiguousarray(np.tile(self._d32, (n, 1)))
        faces = self._faces
        out = []
        for (ox, oy, oz), f in zip(origins, self._run(np.array(origins, dtype=np.float32), d32).tolist()):
            if f < 0:
                out.append(_NAN)
                continue
            row = faces.get(f)
            if row is None:
                row = faces[f] = (*self.coeff_a[f].tolist(), float(self.coeff_b[f]))
            ax, ay, az, b = row
            out.append(b - (ax * ox + ay * oy + az * oz))
        return out
