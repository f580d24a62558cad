"""A mesh sample's rays, compiled (paper §4.1): eq. 1 on the samples' rays, their hits
refined on the hit faces, the reach limits, and the rays back onto R_m where the limits moved
a joint (held to the array path: ``tests/core/test_per_sample_paths.py``)."""
from __future__ import annotations

import math

import numpy as np

from .edit_points import eq1_index
from .hinge import hinged_rows
from .jit import kernel
from .reach import reach_limit


@kernel
def _round_half_even(v):
    """Python's ``round`` of a non-negative float (ties to even), as an int."""
    r = math.floor(v)
    diff = v - r
    if diff > 0.5 or (diff == 0.5 and r % 2 == 1):
        r += 1
    return int(r)


@kernel
def lerp_rays(rays, samples, n, idx, o64, d64, o32, d32, fallback):
    """Rays between a mesh stroke's samples at fractional sample indices ``idx`` (k,): each
    ray (origin, direction) interpolated between the two neighbouring samples' rays
    (``rays`` (N, 6), the first ``n`` rows), into ``o64``/``d64`` (k, 3) and their float32
    copies ``o32``/``d32`` for embree; ``fallback`` (k, 3) gets the nearer sample's hit
    (``samples`` (N, 3)), used where the interpolated ray misses."""
    for i in range(idx.shape[0]):
        v = idx[i]
        lo = min(int(v), n - 2)
        f = v - lo
        for c in range(3):
            a = rays[lo, c]
            o64[i, c] = a + (rays[lo + 1, c] - a) * f
            a = rays[lo, 3 + c]
            d64[i, c] = a + (rays[lo + 1, 3 + c] - a) * f
            o32[i, c] = o64[i, c]
            d32[i, c] = d64[i, c]
        j = min(_round_half_even(v), n - 1)
        for c in range(3):
            fallback[i, c] = samples[j, c]


@kernel
def eq1_rays(rays, samples, n, count, reverse, o64, d64, o32, d32, fallback):
    """:func:`lerp_rays` at eq. 1's indices (:func:`eq1_index`) of a mesh stroke's ``n``
    samples: the rays of its ``count`` edit points."""
    idx = np.empty(count)
    for i in range(count):
        idx[i] = eq1_index(i, n, count, reverse)
    lerp_rays(rays, samples, n, idx, o64, d64, o32, d32, fallback)


@kernel
def offset_rays(points, normals, offset, o64, d64, o32, d32):
    """Rays back onto the mesh along minus each point's normal, from ``offset`` outside
    (p + n * offset, -n) into ``o64``/``d64`` (t, 3) and their float32 copies."""
    for i in range(points.shape[0]):
        for c in range(3):
            nc = normals[i, c]
            o64[i, c] = points[i, c] + nc * offset
            d64[i, c] = -nc
            o32[i, c] = o64[i, c]
            d32[i, c] = d64[i, c]


@kernel
def refine_hits(prim, o64, d64, face_normals, plane, fallback, out):
    """Each ray's first hit (``prim``: embree's face, -1 on a miss) refined in float64 on
    the face's plane -- t = (n_f . v0_f - n_f . o) / (n_f . d), p = o + t d
    (``core.raycast.RayCaster.cast``) -- into ``out`` (k, 3); where the ray misses, grazes
    its face or the point is not finite, ``fallback``'s row. Returns how many rays hit."""
    hits = 0
    for i in range(prim.shape[0]):
        f = prim[i]
        ok = False
        if f >= 0:
            nx, ny, nz = face_normals[f, 0], face_normals[f, 1], face_normals[f, 2]
            ox, oy, oz = o64[i, 0], o64[i, 1], o64[i, 2]
            dx, dy, dz = d64[i, 0], d64[i, 1], d64[i, 2]
            den = nx * dx + ny * dy + nz * dz
            if den != 0.0:
                t = (plane[f] - (nx * ox + ny * oy + nz * oz)) / den
                px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
                if math.isfinite(px) and math.isfinite(py) and math.isfinite(pz):
                    out[i, 0], out[i, 1], out[i, 2] = px, py, pz
                    ok = True
                    hits += 1
        if not ok:
            out[i, 0], out[i, 1], out[i, 2] = fallback[i, 0], fallback[i, 1], fallback[i, 2]
    return hits


@kernel
def mesh_edit_joints(prim, o64, d64, face_normals, plane, fallback, ep, drive, limited, rest,
                     joint_reach, allowed, reach, normals, offset, pos, held, bo64, bd64, bo32, bd32):
    """The middle of a mesh sample: the edit points' rays' hits (:func:`refine_hits` into
    ``ep``), the driving ones (``drive``) into ``pos`` (t, 3), the reach limits (when
    ``limited``: :func:`reach_limit` into ``held``) and, where they moved the joints, the rays
    back onto R_m along ``normals`` (:func:`offset_rays` into ``bo64``... ``bd32``). Returns
    the limits' factor: 1.0 -- the joints are ``pos``; else cast the back rays and
    :func:`refine_hits` them with ``held`` as the fallback."""
    refine_hits(prim, o64, d64, face_normals, plane, fallback, ep)
    for k in range(drive.shape[0]):
        for c in range(3):
            pos[k, c] = ep[drive[k], c]
    if not limited:
        return 1.0
    factor = reach_limit(pos, rest, joint_reach, allowed, reach, held)
    if factor != 1.0:
        offset_rays(held, normals, offset, bo64, bd64, bo32, bd32)
    return factor


@kernel
def mesh_edit_joints_hinged(prim, o64, d64, face_normals, plane, fallback, ep, drive, limited, rest,
                            joint_reach, allowed, reach, normals, offset, pos, held, bo64, bd64, bo32, bd32,
                            rows, table):
    """:func:`mesh_edit_joints` then, when the joints are ``pos`` (the factor 1.0), the
    region's hinges put on their arcs in ``pos`` (``core.kernels.hinge.hinged_rows`` of
    ``rows``, ``table``): a hinge region's mesh sample in one call. Returns (factor, held):
    ``hinged_rows``' held factor (NaN: none held back, or the factor not 1.0 -- the caller
    places the hinges on the joints cast back)."""
    factor = mesh_edit_joints(prim, o64, d64, face_normals, plane, fallback, ep, drive, limited, rest,
                              joint_reach, allowed, reach, normals, offset, pos, held, bo64, bd64, bo32, bd32)
    if factor != 1.0:
        return factor, math.nan
    return factor, hinged_rows(pos, rows, table)


@kernel
def refine_hits_hinged(prim, o64, d64, face_normals, plane, fallback, out, rows, table):
    """:func:`refine_hits` then the region's hinges put on their arcs in ``out``
    (``core.kernels.hinge.hinged_rows``): a hinge region's joints cast back onto R_m in one
    call. Returns ``hinged_rows``' held factor (NaN: none held back)."""
    refine_hits(prim, o64, d64, face_normals, plane, fallback, out)
    return hinged_rows(out, rows, table)
