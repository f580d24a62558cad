"""From drawing surface to joint positions (paper §4.2).

- :func:`rest_box` / :func:`deformation_space`: B = [r_0 − d, r_1 + d].
- :func:`affine_map`: the per-axis map M, j = a·ep + f, a = (b_1 − b_0)/(c_1 − c_0),
  f = b_1 − c_1·a.
- :class:`CanvasFrame`: a 2D canvas's view plane, canvas [0, 1]^2 -> B's extent in that plane.
- :class:`BillboardFrame`: a 2.5D canvas: a plane facing the viewer.
- :func:`tangent_step`: put a mapped joint back on R_m along the surface normal.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels
from .reference import canvas as canvas_reference
from .errors import CoreError
from .raycast import RayCaster

#: p_aux = j + n · TANGENT_OFFSET · (model size): "n scaled to the model" (§4.2).
TANGENT_OFFSET = 0.05


def rest_box(points) -> np.ndarray:
    """(2, 3): the axis-aligned bounding box [r_0, r_1] of a region's rest joints."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.stack([p.min(axis=0), p.max(axis=0)])


def deformation_space(box, d) -> np.ndarray:
    """(2, 3): B = [r_0 − d, r_1 + d]."""
    box = np.asarray(box, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    return np.stack([box[0] - d, box[1] + d])


def affine_map(c0, c1, b0, b1):
    """The coefficients (a, f) of M: x -> a·x + f mapping [c0, c1] onto [b0, b1], per axis."""
    c0, c1 = np.asarray(c0, dtype=np.float64), np.asarray(c1, dtype=np.float64)
    b0, b1 = np.asarray(b0, dtype=np.float64), np.asarray(b1, dtype=np.float64)
    if np.any(c1 == c0):
        raise CoreError("affine_map: empty source interval")
    a = (b1 - b0) / (c1 - c0)
    return a, b1 - c1 * a


def box_extent(box, axis) -> np.ndarray:
    """(2,) [min, max] of ``box``'s corners projected on the unit vector ``axis`` (exactly
    the box's own bounds when ``axis`` is a coordinate axis)."""
    box = np.asarray(box, dtype=np.float64)
    corners = np.stack(np.meshgrid(box[:, 0], box[:, 1], box[:, 2], indexing="ij"), axis=-1).reshape(-1, 3)
    proj = corners @ np.asarray(axis, dtype=np.float64)
    return np.array([proj.min(), proj.max()])


def normalise_in_box(points, box) -> np.ndarray:
    """Points -> coordinates in [0, 1]^3 of ``box`` (0.5 on an axis where the box is flat)."""
    box = np.asarray(box, dtype=np.float64)
    size = box[1] - box[0]
    safe = np.where(size > 0, size, 1.0)
    u = (np.asarray(points, dtype=np.float64) - box[0]) / safe
    return np.where(size > 0, u, 0.5)


def denormalise_in_box(u, box) -> np.ndarray:
    box = np.asarray(box, dtype=np.float64)
    return box[0] + np.asarray(u, dtype=np.float64) * (box[1] - box[0])


class CanvasFrame:
    """The view plane of a 2D canvas (§4.2.1).

    The canvas's x runs along ``right = view × up``, y along ``up``; depth along ``view``.
    M maps the canvas's [0, 1] onto B's extent along right and up; the joint's x, y are
    exactly the mapped ones and a ray cast along ``view`` finds the depth.
    """

    def __init__(self, view, up):
        self.view = np.asarray(view, dtype=np.float64)
        self.up = np.asarray(up, dtype=np.float64)
        self.right = np.cross(self.view, self.up)
        self.basis = np.stack([self.right, self.up, self.view])   # rows: world -> frame
        self.view_rows = tuple(self.view.tolist())
        # When right and up are coordinate axes (every canvas of a front or side view), each
        # world coordinate of an in-plane point is one product (x·b or y·b), which any
        # matrix product rounds the same way: canvas_to_joints then skips numpy.
        cols = []
        for j in range(3):
            nz = [(r, float(self.basis[r, j])) for r in range(2) if self.basis[r, j] != 0]
            cols.append(nz[0] if len(nz) == 1 else None if not nz else False)
        self.axis_columns = None if False in cols else tuple(cols)

    def to_frame(self, points) -> np.ndarray:
        return np.asarray(points, dtype=np.float64) @ self.basis.T

    def map_coefficients(self, box):
        """(a, f), each (2,): canvas (x, y) -> frame (right, up) coordinates on B."""
        ex = box_extent(box, self.right)
        ey = box_extent(box, self.up)
        return affine_map([0.0, 0.0], [1.0, 1.0], [ex[0], ey[0]], [ex[1], ey[1]])


def canvas_to_joints(caster: RayCaster, frame: CanvasFrame, a, f, canvas_xy, rest_depth, near,
                     limit=None):
    """Joint positions for canvas edit points (§4.2.1): ``CanvasPlacement(...).joints(canvas_xy)``
    without the factor (see :class:`CanvasPlacement` for the parameters)."""
    return CanvasPlacement(caster, frame, a, f, rest_depth, near, limit).joints(canvas_xy)[0]


class CanvasPlacement:
    """The map from a region's canvas edit points to its joints on one canvas (§4.2.1): M, the
    in-plane point, the reach limits, the depth ray. Made once per map (it changes with d) and
    used on every sample of a stroke.

    Parameters
    ----------
    caster : RayCaster of R_m
    frame : CanvasFrame of the canvas
    a, f : (2,) the map M's coefficients (arrays, or Python floats)
    rest_depth : (t,) the joints' rest depth along ``view`` (used where the ray misses)
    near : float, a depth in front of the whole mesh along ``view``
    limit : optional ``core.reach.RegionReach``, the region's reach limits, applied to the
        mapped joints at their rest depth before the ray cast, and to the joints at their
        depth after it (``core.reference.canvas.depth_within_reach``: a ray fallen into a hole
        of the mesh is put back at its rest depth).

    :meth:`joints` returns (t, 3) world positions -- x, y (along right/up) exactly as mapped
    unless the limits moved them -- and the limits' factor (1.0: nothing limited). On a frame
    whose right and up are coordinate axes (every front or side canvas) the arithmetic is
    compiled (``core.kernels.canvas_stroke_origins`` / ``canvas_joints``): each world coordinate of
    an in-plane point is then one product, which any matrix product rounds the same way. Other
    frames, and an in-plane coordinate of exactly 0 (whose sign the matrix product decides),
    take numpy's matrix product. Either way the result is the numpy formula's, bit for bit
    (tested).
    """

    def __init__(self, caster: RayCaster, frame: CanvasFrame, a, f, rest_depth, near, limit=None):
        self.caster, self.frame, self.limit = caster, frame, limit
        a0, a1 = (a.tolist() if isinstance(a, np.ndarray) else a)
        f0, f1 = (f.tolist() if isinstance(f, np.ndarray) else f)
        self._af = np.array([a0, a1, f0, f1], dtype=np.float64)
        self._rest = np.ascontiguousarray(rest_depth, dtype=np.float64).reshape(-1)
        self.near = float(near)
        self._view = np.array(frame.view, dtype=np.float64)    # (kernels: writable arrays only)
        self._front = np.array([v * self.near for v in frame.view_rows], dtype=np.float64)
        cols = frame.axis_columns
        self._cols = None
        if cols is not None:
            cols = [c or (0, 0.0) for c in cols]
            self._cols = (np.array([r for r, _ in cols], dtype=np.int64),
                          np.array([b for _, b in cols], dtype=np.float64))
        self._along = caster.along(frame.view)
        self._coeff_a, self._coeff_b = self._along.coeff_a, self._along.coeff_b
        #: how far the region may move along +view and -view (``depth_within_reach``)
        self._depth_reach = (math.inf, math.inf)
        if limit is None:
            lim = (False, np.zeros((0, 3)), np.zeros(0), np.zeros(0), math.inf)
        else:
            self._depth_reach = (limit.radius_along(self._view), limit.radius_along(-self._view))
            lim = (True, limit.rest, limit.joint_reach_array, limit.allowed_array, limit.reach)
        col_r, col_b = self._cols or (np.zeros(3, dtype=np.int64), np.zeros(3))
        #: the kernels' packed constants (``core.kernels.pack_canvas``)
        self._pf, self._pi = kernels.pack_canvas(self._af, col_r, col_b, self._view, self._front, self.near,
                                                 self._rest, *lim, self._depth_reach)
        #: limit(joints) -> (held, factor): the region's reach limit (the numpy path's)
        self._limit = None if limit is None else canvas_reference.limit_of(
            limit.rest, limit.joint_reach_array, limit.allowed_array, limit.reach, kernels.reach_limit)
        self._all = {}               # edit point count -> arange (every edit point drives)
        self._scratch = {}           # joint count -> (in-plane points, ray origins): reused

    def joints(self, edit_points, drive=None) -> tuple:
        """((t, 3) world joint positions, the reach factor: 1.0 when nothing was limited) for
        canvas edit points (k, 2) (an array or rows), of which ``drive`` (int array; default
        all) drive the joints in order."""
        ep = edit_points
        if type(ep) is not np.ndarray or ep.ndim != 2 or ep.dtype != np.float64 \
                or not (ep.flags.writeable and ep.flags.c_contiguous):   # (the kernels' array type)
            ep = np.array(ep, dtype=np.float64).reshape(-1, 2)
        if drive is None:
            drive = self._all.get(len(ep))
            if drive is None:
                drive = self._all[len(ep)] = np.arange(len(ep), dtype=np.int64)
        if self._cols is not None:
            inplane, origins = self._scratch_for(len(drive))
            factor, exact = kernels.canvas_origins(ep, drive, self._pf, self._pi, inplane, origins)
            out = self._depths(inplane, origins, exact, factor)
            if out is not None:
                return out
        return self._general(ep[drive])

    def joints_of_sample(self, curve: tuple, near_start: bool, p_start: float, tol: float, samples, n: int,
                         cum, expected, eq1: bool, drive, count: int, hinges=None):
        """(edit points (count, 2), joints, factor) of a canvas stroke's first ``n`` samples
        (``samples`` (N, 2), their cumulative lengths ``cum``), or None when neither rule
        applies (the caller takes the arc-length rule): a partial redraw of the old curve
        (``curve``: ``core.kernels.pack_curve``'s arrays) when the stroke starts near it, else
        with ``eq1`` eq. 1 (``core.kernels.stroke_points_2d``), and :meth:`joints` of them --
        a canvas sample in one compiled call and one ray cast.

        ``hinges``: (rows, table) of the region's hinges (``core.hinge.region_table``); the
        compiled path then puts them on their arcs too (``kernels.canvas_joints_hinged``) and a
        fourth item is the turns' held factor (``kernels.hinged_rows``: NaN, none held back),
        or None where the joints came another way (the caller places the hinges)."""
        ep = np.empty((count, 2))
        if self._cols is not None:
            inplane, origins = self._scratch_for(len(drive))
            how, factor, exact = kernels.canvas_stroke_origins(
                *curve, near_start, p_start, tol, samples, n, cum, expected, eq1, ep, drive, self._pf, self._pi,
                inplane, origins)
            if not how:
                return None
            if hinges is not None:
                out = np.empty((len(inplane), 3))
                ok, more, held = kernels.canvas_joints_hinged(self._along.faces(origins), self._coeff_a,
                                                              self._coeff_b, inplane, self._pf, self._pi, exact,
                                                              out, *hinges)
                if ok:
                    return ep, out, factor * more, held
            else:
                out = self._depths(inplane, origins, exact, factor)
                if out is not None:
                    return (ep, *out)
        elif not kernels.stroke_points_2d(*curve, near_start, p_start, tol, samples, n, cum, expected, eq1, ep):
            return None
        return (ep, *self._general(ep[drive])) + (() if hinges is None else (None,))

    def _scratch_for(self, t: int):
        scratch = self._scratch.get(t)
        if scratch is None:
            scratch = self._scratch[t] = (np.empty((t, 3)), np.empty((t, 3), dtype=np.float32))
        return scratch

    def _depths(self, inplane, origins, exact, factor: float):
        """(joints, factor): the joints at the depth rays' hits, held within the region's
        reach (``kernels.canvas_joints``); None: an exact zero, see ``canvas_depths``."""
        out = np.empty((len(inplane), 3))
        ok, more = kernels.canvas_joints(self._along.faces(origins), self._coeff_a, self._coeff_b, inplane,
                                         self._pf, self._pi, exact, out)
        return (out, factor * more) if ok else None

    def _general(self, ep) -> tuple:
        """(joints, factor) by numpy's matrix product: the general frame, or a coordinate
        that came out exactly 0 (whose sign the matrix product decides)."""
        a0, a1, f0, f1 = self._af.tolist()
        mapped = [(x * a0 + f0, y * a1 + f1) for x, y in ep.tolist()]
        inplane = (np.array(mapped, dtype=np.float64).reshape(-1, 2) @ self.frame.basis[:2]).tolist()
        factor = 1.0
        if self.limit is not None:
            held, factor = self._limited(inplane)
            inplane = held or inplane
        joints, more = canvas_reference.depth_within_reach(self._on_mesh(inplane), self._view, self._rest,
                                                           self._depth_reach, self._limit)
        return joints, factor * more

    def _limited(self, inplane):
        """(the in-plane joints after the limit, or None when it left them as they are; its
        factor): the limit sees them at their rest depth."""
        vx, vy, vz = self.frame.view_rows
        at_rest = [(x + r * vx, y + r * vy, z + r * vz) for (x, y, z), r in zip(inplane, self._rest.tolist())]
        held, factor = self.limit.limit_rows(at_rest)
        if held is at_rest:
            return None, factor
        out = []
        for x, y, z in held:
            k = x * vx + y * vy + z * vz
            out.append((x - k * vx, y - k * vy, z - k * vz))
        return out, factor

    def _on_mesh(self, inplane):
        """The depth step on rows: cast along ``view`` from in front of the mesh; the hit's
        depth, or the rest depth where the ray misses."""
        vx, vy, vz = self.frame.view_rows
        nx, ny, nz = self._front.tolist()
        near = self.near
        origins = [(x + nx, y + ny, z + nz) for x, y, z in inplane]
        out = []
        for (x, y, z), t, r in zip(inplane, self._along.distances(origins), self._rest.tolist()):
            depth = r if t != t else near + t                          # NaN: the ray missed
            out.append((x + depth * vx, y + depth * vy, z + depth * vz))
        return np.array(out, dtype=np.float64).reshape(-1, 3)


class MeshPlacement:
    """The map from a region's mesh edit points (on R_m) to its joints (§4.1): the reach
    limits and, where they moved joints off R_m, a ray back onto it along minus each joint's
    rest surface normal from ``offset`` outside (the tangent step with the rest normal; where
    it misses the point stays). Made once per region.

    Parameters
    ----------
    caster : RayCaster of R_m
    drive : (t,) int, which edit points drive the joints
    rest_normals : (t, 3) the unit surface normals at the joints' rest positions
    offset : float, world units
    limit : optional ``core.reach.RegionReach``
    """

    def __init__(self, caster: RayCaster, drive, rest_normals, offset: float, limit=None):
        self.caster, self.limit = caster, limit
        self.drive = np.array(drive, dtype=np.int64)
        self.normals = np.array(rest_normals, dtype=np.float64).reshape(-1, 3)
        self.offset = float(offset)
        if limit is None:
            self._lim = (False, np.zeros((0, 3)), np.zeros(0), np.zeros(0), math.inf)
        else:
            self._lim = (True, limit.rest, limit.joint_reach_array, limit.allowed_array, limit.reach)

    def joints(self, points) -> tuple:
        """((t, 3) joints, the limits' factor) for the driving edit points ``points`` (t, 3)."""
        pos = np.array(points, dtype=np.float64).reshape(-1, 3)   # (an owned C array: the kernels' type)
        limited, rest, jr, allowed, reach = self._lim
        if not limited:
            return pos, 1.0
        held = np.empty_like(pos)
        factor = kernels.reach_limit(pos, rest, jr, allowed, reach, held)
        if factor == 1.0:
            return pos, 1.0
        return self.caster.cast_back(held, self.normals, self.offset), factor

    def joints_of_stroke(self, rays, samples, n: int, count: int, reverse: bool, hinges=None) -> tuple:
        """(edit points (count, 3), joints (t, 3), factor): eq. 1's edit points of a mesh
        stroke's first ``n`` samples (their rays interpolated and cast: ``kernels.eq1_rays``)
        and their joints -- a mesh sample in two or three compiled calls and two or three
        embree calls.

        ``hinges``: (rows, table) of the region's hinges (``core.hinge.region_table``): the
        joints are put on their arcs in the same call as they are made
        (``kernels.mesh_edit_joints_hinged``, or ``kernels.refine_hits_hinged`` for the joints
        cast back) and a fourth item is the turns' held factor (``kernels.hinged_rows``: NaN,
        none held back)."""
        caster = self.caster
        o64, d64, o32, d32, fallback = caster.ray_buffers(count)
        kernels.eq1_rays(rays, samples, n, count, reverse, o64, d64, o32, d32, fallback)
        prim = caster.faces_hit(o32, d32)
        t = len(self.drive)
        bo64, bd64, bo32, bd32, _ = caster.ray_buffers(t, 1)
        ep, pos, held = np.empty((count, 3)), np.empty((t, 3)), np.empty((t, 3))
        if hinges is not None:
            factor, turned = kernels.mesh_edit_joints_hinged(
                prim, o64, d64, caster.face_normals, caster.planes, fallback, ep, self.drive, *self._lim,
                self.normals, self.offset, pos, held, bo64, bd64, bo32, bd32, *hinges)
            if factor == 1.0:
                return ep, pos, 1.0, turned
            joints, turned = caster.cast_buffers_hinged(bo64, bd64, bo32, bd32, held, *hinges)
            return ep, joints, factor, turned
        factor = kernels.mesh_edit_joints(prim, o64, d64, caster.face_normals, caster.planes, fallback, ep,
                                          self.drive, *self._lim, self.normals, self.offset, pos, held,
                                          bo64, bd64, bo32, bd32)
        if factor == 1.0:
            return ep, pos, 1.0
        return ep, caster.cast_buffers(bo64, bd64, bo32, bd32, held), factor


class BillboardFrame:
    """A billboard (2.5D canvas, §4.2.2): a plane through ``point`` whose ``normal`` faces
    the viewer. In-plane axes: ``up`` is world +Y projected on the plane (world −Z when the
    plane faces up or down), ``right = −normal × up`` (as seen by the viewer)."""

    def __init__(self, point, normal):
        self.point = np.asarray(point, dtype=np.float64)
        n = np.asarray(normal, dtype=np.float64)
        self.normal = n / np.linalg.norm(n)
        up = np.array([0.0, 1.0, 0.0])
        if abs(float(up @ self.normal)) > 0.99:
            up = np.array([0.0, 0.0, -1.0])
        up = up - self.normal * float(up @ self.normal)
        self.up = up / np.linalg.norm(up)
        self.right = np.cross(-self.normal, self.up)

    def intersect(self, origins, directions) -> np.ndarray:
        """(n, 3) ray/plane intersections; NaN for rays parallel to or pointing away from it."""
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        denom = d @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = ((self.point - o) @ self.normal) / denom
        tt = np.where((np.abs(denom) > 1e-12) & (tt >= 0), tt, np.nan)
        return o + tt[:, None] * d

    def in_plane(self, points) -> np.ndarray:
        """(n, 2) coordinates along (right, up) relative to ``point``."""
        rel = np.asarray(points, dtype=np.float64) - self.point
        return np.stack([rel @ self.right, rel @ self.up], axis=-1)

    def map_to_box(self, points, box, rest) -> np.ndarray:
        """The billboard's 3D box -> B (§4.2.2), moving joints parallel to the plane.

        The billboard's box is B's own size, centred on ``point``: a point drawn at the
        billboard's centre maps to B's centre. Each joint keeps its rest depth along the
        normal, so the move from rest is parallel to the billboard.

        Parameters
        ----------
        points : (t, 3) edit points on the plane
        box : (2, 3) B
        rest : (t, 3) the joints' rest positions
        """
        centre = (np.asarray(box[0]) + np.asarray(box[1])) / 2
        uv = self.in_plane(points)                                   # (t, 2)
        mapped = centre + uv[:, 0:1] * self.right + uv[:, 1:2] * self.up
        delta = mapped - rest
        delta -= np.outer(delta @ self.normal, self.normal)          # parallel to the plane
        return rest + delta


def tangent_step(caster: RayCaster, points, offset: float) -> np.ndarray:
    """Put points back on R_m (§4.2): n = normal at the nearest point of R_m,
    p_aux = j + n·offset, cast from p_aux along −n; the hit is the result (the nearest point
    where that ray misses).

    Parameters
    ----------
    points : (t, 3)
    offset : float, world units ("n scaled to the model")
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    closest, _, normals = caster.nearest(p)
    aux = p + normals * offset
    hits, faces = caster.cast(aux, -normals)
    return np.where((faces >= 0)[:, None], hits, closest)
