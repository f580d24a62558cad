"""What a stroke sample means on each drawing surface (paper §4.1, §4.2.1, §4.2.2).

- :class:`RegionModel`: a region's load-time data (joints, rest box, edit point count).
- :class:`RegionState`: a region's committed curve (edit points in its surface's space).
- :class:`ActiveStroke`: a stroke being drawn; turns each new sample into a tentative
  region state and joint positions (live feedback), and commits on pen-up. It talks to the
  session only through its public interface (``options``, ``caster``, ``character``,
  ``model``, ``region_state``, ``frame``, ``canvas_map``, ``place_canvas_sample``,
  ``place_mesh_stroke``, ``deformation_space``,
  ``joints_for``, ``region_joints``, ``place``, ``nearest_region``).

Edit points live in the space of the surface they were drawn on: canvas (x, y) for a 2D
canvas, world points on R_m for the mesh, world points on the billboard plane for a 2.5D
canvas. Joint positions are derived from them (``PosingSession.joints_for``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import math

import numpy as np

from . import kernels, mapping, nurbs, stroke as st
from .errors import StrokeError

DENSE_PER_SPAN = 16
_NO_DIRECTION = np.zeros(0)
ZERO3 = np.zeros(3)
ZERO3.setflags(write=False)


@dataclass(eq=False)
class RegionModel:
    name: str
    order: int
    joints: np.ndarray          # (t,) rig indices, region order
    rest: np.ndarray            # (t, 3) rest positions
    box: np.ndarray             # (2, 3) rest box [r_0, r_1]
    default_d: np.ndarray       # (3,)
    two_joint_ends: bool = False

    def __post_init__(self):
        t = len(self.joints)
        self.count = st.edit_point_count(t)
        self.drive = st.joint_edit_points(t, self.two_joint_ends)
        self.direction = self.rest[-1] - self.rest[0] if t >= 2 else None
        j = self.joints
        #: the joints as a slice when they are consecutive in rig order (a cheaper index)
        self.index = (slice(int(j[0]), int(j[-1]) + 1) if t and np.array_equal(j, np.arange(j[0], j[0] + t))
                      else j)


@dataclass(frozen=True, eq=False)
class RegionState:
    surface: str | None = None
    canvas: str | None = None
    edit_points: np.ndarray | None = None          # (k, 2) canvas or (k, 3) world
    billboard: mapping.BillboardFrame | None = None
    offset: np.ndarray = field(default_factory=lambda: ZERO3)
    mid: np.ndarray | None = None                  # ep_mid of the latest billboard curve


class _Buffer:
    """A growing (n, d) float64 array."""

    def __init__(self, dim: int):
        self.a = np.empty((64, dim))
        self.n = 0

    def append(self, row):
        if self.n == len(self.a):
            self.a = np.concatenate([self.a, np.empty_like(self.a)])
        self.a[self.n] = row
        self.n += 1

    @property
    def view(self) -> np.ndarray:
        return self.a[:self.n]


class _Samples(_Buffer):
    """A stroke's samples: the array, the same as rows of Python floats, and the polyline's
    cumulative length at each sample (``cum``, what partial redraws read on every sample;
    ``length``, its latest value)."""

    def __init__(self, dim: int):
        super().__init__(dim)
        self.rows = []
        self.cum = np.empty(len(self.a))
        self.length = 0.0

    def append(self, row):
        row = tuple(row.tolist()) if isinstance(row, np.ndarray) else tuple(row)
        if self.n == len(self.a):
            self.a = np.concatenate([self.a, np.empty_like(self.a)])
            self.cum = np.concatenate([self.cum, np.empty_like(self.cum)])
        a, n, rows = self.a, self.n, self.rows
        self.n = n + 1
        if len(row) == 2:
            x, y = row
            a[n, 0] = x                      # (element by element: a tuple costs more)
            a[n, 1] = y
            if rows:
                px, py = rows[-1]
                self.length += math.sqrt((x - px) * (x - px) + (y - py) * (y - py))
        else:
            x, y, z = row
            a[n, 0] = x
            a[n, 1] = y
            a[n, 2] = z
            if rows:
                px, py, pz = rows[-1]
                self.length += math.sqrt((x - px) * (x - px) + (y - py) * (y - py) + (z - pz) * (z - pz))
        self.cum[n] = self.length
        rows.append(row)


class _OldCurve:
    """The region's committed curve, densely sampled, for partial redraws: the dense points,
    their arc fractions, the edit points' fractions, the edit points (k, d), scratch for the
    moved edit points' numbers and sample indices (``core.kernels.partial_indices``), and,
    for a canvas curve, all of them packed for the canvas kernels (``packed``:
    ``core.kernels.pack_curve``)."""

    def __init__(self, edit_points: np.ndarray):
        k = len(edit_points)
        self.dense = nurbs.sample_matrix(k, DENSE_PER_SPAN * (k - 1) + 1) @ np.asarray(edit_points, dtype=np.float64)
        cum = np.empty(len(self.dense))
        kernels.cumulative_length(self.dense, cum)
        self.length = float(cum[-1])
        self.frac = cum / self.length if self.length > 0 else np.linspace(0, 1, len(cum))
        self.ep_frac = np.ascontiguousarray(self.frac[::DENSE_PER_SPAN])   # edit point i sits at u = i
        self.edit_points = np.array(edit_points, dtype=np.float64)      # (k, d), own
        self.inside, self.idx = np.empty(k, dtype=np.int64), np.empty(k)
        self.packed = (kernels.pack_curve(self.dense, self.frac, self.ep_frac, self.edit_points)
                       if self.edit_points.shape[1] == 2 else None)

    def locate(self, samples, row: int):
        """(distance to the curve, arc fraction of the closest dense point) of a stroke's
        sample ``samples[row]`` (``core.kernels.nearest_point``)."""
        d2, i = kernels.nearest_point(self.dense, samples, row)
        return math.sqrt(d2), float(self.frac[i])

class ActiveStroke:
    """A stroke being drawn on one surface."""

    def __init__(self, key, surface):
        self.key = key
        self.stroke = key[1]
        self.surface = surface
        self.region = None
        self.model = None
        self.canvas = None
        self.frame = None            # the canvas's CanvasFrame
        self.billboard = None        # the BillboardFrame of a billboard stroke
        self.filter = None
        self.samples = None          # _Buffer of points in the surface's space
        self.rays = None             # _Buffer of (origin, direction) of mesh samples
        self.inside = 0              # samples that were on the surface
        self._state = None           # the tentative RegionState (see ``state``)
        self._rows = None            # or (surface, canvas, edit point rows), not yet a RegionState
        self._expected_py = None     # mesh: ``expected`` as Python floats
        self.before = None
        self.prior = None
        self.old = None              # _OldCurve for partial redraws
        self.starts_near = False
        self.p_start = self.tol = 0.0
        self.expected = None         # the region's joint direction in the surface's space
        self._direction = _NO_DIRECTION  # canvas: ``expected`` for the kernels (empty: not re-oriented)

    @property
    def state(self) -> RegionState:
        """The region state this stroke would commit now. The per-sample paths keep only
        edit point rows; the RegionState is built when it is read (pen-up, a partial redraw)."""
        if self._rows is not None:
            surface, canvas, rows = self._rows
            self._state = RegionState(surface, canvas, np.array(rows), None, ZERO3)
            self._rows = None
        return self._state

    @state.setter
    def state(self, value) -> None:
        self._state, self._rows = value, None

    # ------------------------------------------------------------ set-up
    @classmethod
    def begin(cls, session, ev) -> "ActiveStroke":
        a = cls((ev.source, ev.stroke), ev.surface)
        if session.options.one_euro is not None:
            a.filter = st.OneEuroFilter(*session.options.one_euro)
        if ev.surface == "canvas":
            setup = session.character.setup
            if ev.layout:
                if not (np.isfinite(ev.x) and np.isfinite(ev.y)):
                    raise StrokeError(ev.stroke, "non-finite sample")
                c = setup.canvas_at((ev.x, ev.y))
                if c is None:
                    raise StrokeError(ev.stroke, f"pen-down at layout ({ev.x:.3f}, {ev.y:.3f}) is on no canvas")
            else:
                c = setup.canvas(ev.canvas)
            a.canvas = c
            a.frame = session.frame(c.name)
            a.samples = _Samples(2)
            a._set_region(session, c.region)
        else:
            a.samples = _Samples(3)
            a.rays = _Buffer(6)
            if ev.surface == "billboard" and ev.region is not None:
                a._set_region(session, ev.region)
        return a

    def _set_region(self, session, name):
        m = session.model(name)
        self.region, self.model = m.name, m
        self.before = session.region_joints(m)
        self.prior = session.region_state(m.name)
        self.state = self.prior
        opts = session.options
        if self.surface == "canvas":
            self.expected = session.canvas_direction(m, self.canvas.name)
            if opts.reorient and self.expected is not None:
                self._direction = np.array(self.expected)           # (writable: the kernels' type)
            if (opts.partial_redraw and self.prior.surface == "canvas"
                    and self.prior.canvas == self.canvas.name):
                self.old = _OldCurve(self.prior.edit_points)
        else:
            self.expected = m.direction
            self._expected_py = None if m.direction is None else tuple(m.direction.tolist())
            if opts.partial_redraw and self.surface == "mesh" and self.prior.surface == "mesh":
                self.old = _OldCurve(self.prior.edit_points)

    def _tolerance(self, session) -> float:
        tol = session.options.redraw_tolerance
        if self.surface == "canvas":
            return tol
        box = session.deformation_space(self.region)
        return tol * float(np.linalg.norm(box[1] - box[0]))

    # ------------------------------------------------------------ samples
    def add(self, session, ev) -> bool:
        """Take one sample; returns True when the region's joints moved."""
        if self.surface == "canvas":
            return self._add_canvas(session, ev)
        try:
            ox, oy, oz = map(float, ev.origin)
            dx, dy, dz = map(float, ev.direction)
        except (TypeError, ValueError):
            raise StrokeError(self.stroke, "origin and direction need 3 numbers each") from None
        fin = math.isfinite
        if not (fin(ox) and fin(oy) and fin(oz) and fin(dx) and fin(dy) and fin(dz)) or not (dx or dy or dz):
            raise StrokeError(self.stroke, "non-finite or zero ray")
        o, d = (ox, oy, oz), (dx, dy, dz)
        if self.surface == "mesh":
            return self._add_mesh(session, ev, o, d)
        return self._add_billboard(session, ev, np.array(o), np.array(d))

    def _add_canvas(self, session, ev) -> bool:
        x, y = ev.x, ev.y
        if not (math.isfinite(x) and math.isfinite(y)):
            raise StrokeError(self.stroke, "non-finite sample")
        if ev.layout:
            x, y = self.canvas.to_canvas((x, y))
        if 0.0 <= x <= 1.0 and 0.0 <= y <= 1.0:
            self.inside += 1
        # Drawing past the canvas's edge stays on the edge of B.
        xy = (0.0 if x < 0.0 else 1.0 if x > 1.0 else x, 0.0 if y < 0.0 else 1.0 if y > 1.0 else y)
        if self.filter is not None:
            xy = self.filter(ev.t, xy)
        s = self.samples
        s.append(xy)
        if s.n < 2:
            return False
        old = self.old
        near = old is not None and self._starts_near(session)
        m = self.model
        placed = session.place_canvas_sample(m, self.canvas.name, kernels.NO_CURVE if old is None else old.packed, near,
                                             self.p_start, self.tol, s.a, s.n, s.cum, self._direction,
                                             not session.options.arc_length)
        if placed is not None:
            ep, joints = placed
            session.place(m, joints)
            self._rows = ("canvas", self.canvas.name, ep)
            return True
        ep = self._full_edit_points(session, s.view, self._lerp_points)
        self.state = RegionState("canvas", self.canvas.name, ep, None, ZERO3)
        return self._place(session)

    def _add_mesh(self, session, ev, o, d) -> bool:
        p, _ = session.caster.cast_floats(o, d)
        if p is None:
            if self.samples.n == 0:
                return False                 # not on the mesh yet: the stroke starts at its first hit
            self._to_billboard(session)      # left the mesh: an automatic billboard (§4.2.2)
            return self._add_billboard(session, ev, np.array(o), np.array(d))
        if self.filter is not None:
            p = tuple(self.filter(ev.t, p).tolist())
        if self.region is None:
            self._set_region(session, ev.region or session.nearest_region(p))
        self.inside += 1
        ray = o + d
        self.samples.append(p)
        self.rays.append(ray)
        if self.samples.n < 2:
            return False
        cast_at = lambda idx: self._cast_at(session, idx)  # noqa: E731
        if self.old is not None and self._starts_near(session):
            ep = self._partial_mesh(session)
            if ep is not None:
                m = self.model
                session.place(m, session.hinged(m, session.mesh_joints(m, ep[m.drive])))
                self._rows = ("mesh", None, ep)
                return True
        if not session.options.arc_length:
            hits, e = self.samples.rows, self._expected_py
            reverse = session.options.reorient and e is not None and st.against_order_rows(hits[0], hits[-1], e)
            m = self.model
            ep, joints = session.place_mesh_stroke(m, self.rays.a, self.samples.a, self.samples.n, reverse)
            session.place(m, joints)
            self._rows = ("mesh", None, ep)
            return True
        self.state = RegionState("mesh", None, self._full_edit_points(session, self.samples.view, cast_at))
        return self._place(session)

    def _to_billboard(self, session):
        """Turn a mesh stroke that left the mesh into a billboard stroke: the plane through
        s_0's hit, facing the viewer, centred in-plane on the region's B."""
        s0 = self.samples.view[0]
        rays = self.rays.view
        normal = -rays[0, 3:] / np.linalg.norm(rays[0, 3:])
        box = session.deformation_space(self.region)
        centre = (box[0] + box[1]) / 2
        point = centre - normal * float((centre - s0) @ normal)
        self.billboard = mapping.BillboardFrame(point, normal)
        pts = self.billboard.intersect(rays[:, :3], rays[:, 3:])
        self.surface = "billboard"
        self.samples = _Samples(3)
        for q in pts[np.all(np.isfinite(pts), axis=1)]:
            self.samples.append(q)
        self.old = None

    def _add_billboard(self, session, ev, o, d) -> bool:
        if self.billboard is None:
            if ev.billboard is not None:
                self.billboard = mapping.BillboardFrame(ev.billboard.point, ev.billboard.normal)
            elif self.region is not None and session.region_state(self.region).billboard is not None:
                self.billboard = session.region_state(self.region).billboard
            else:
                raise StrokeError(self.stroke, "billboard sample without a billboard "
                                               "(give 'billboard', or 'region' with a set_billboard first)")
        p = self.billboard.intersect(o, d)[0]
        if not np.all(np.isfinite(p)):
            return False                     # ray parallel to / away from the plane
        if self.filter is not None:
            p = self.filter(ev.t, p)
        if self.region is None:
            self._set_region(session, ev.region or session.nearest_region(p, self.billboard.normal))
        self.inside += 1
        self.samples.append(p)
        if self.samples.n < 2:
            return False
        pts = self.samples.view
        ep = self._full_edit_points(session, pts, self._lerp_points)
        mid = st.lerp(pts, np.array([(len(pts) - 1) / 2]))[0]
        prior = self.prior
        if prior.surface == "billboard" and prior.mid is not None:
            # A further curve on the region moves it whole: d = ep_mid(N_j+1) - ep_mid(N_j).
            self.state = replace(prior, offset=prior.offset + (mid - prior.mid), mid=mid,
                                 edit_points=prior.edit_points)
            # (the same as before + d while within reach; joints_for also applies the limits)
            session.place(self.model, session.joints_for(self.model, self.state))
            return True
        self.state = RegionState("billboard", None, ep, self.billboard, np.zeros(3), mid)
        return self._place(session)

    # ------------------------------------------------------------ edit points
    def _lerp_points(self, idx):
        return st.lerp(self.samples.view, idx)

    def _cast_at(self, session, idx) -> np.ndarray:
        """(k, 3) edit points on the mesh at fractional sample indices (an array or a list):
        the rays of the two neighbouring samples are interpolated and cast, so every edit
        point lies on R_m (where an interpolated ray misses, the nearer sample's hit is used;
        ``RayCaster.cast_between``)."""
        return session.caster.cast_between(self.rays.a, self.samples.a, self.samples.n, idx)

    def _full_edit_points(self, session, pts, points_at):
        """Eq. 1 (or arc-length) edit points over the whole stroke, re-oriented."""
        opts = session.options
        return points_at(st.edit_point_indices(pts, self.model.count, arc_length=opts.arc_length,
                                               expected=self.expected if opts.reorient else None))

    def _starts_near(self, session) -> bool:
        """Whether the stroke starts near the region's curve, so that it may replace only part
        of it (decided once, at the stroke's second sample). A partial redraw: edit points
        whose place on the old curve lies between the stroke's ends move onto the stroke, at the
        same fraction of its length; the others stay; a stroke whose end is far from the curve,
        or that covers all of it, is a full redraw (``core.kernels.partial_indices``)."""
        if self.samples.n == 2:
            self.tol = float(self._tolerance(session))
            d_start, self.p_start = self.old.locate(self.samples.a, 0)
            self.starts_near = d_start <= self.tol
        return self.starts_near

    def _partial_mesh(self, session):
        """A mesh stroke's partial redraw: the edit points (k, 3), the moved ones cast on R_m
        (:meth:`_cast_at`), or None: a full redraw."""
        s, old = self.samples, self.old
        c = kernels.partial_indices(old.dense, old.frac, old.ep_frac, old.inside, old.idx, s.a, s.n, s.cum,
                                    self.p_start, self.tol)
        if c < 0:
            return None
        ep = old.edit_points.copy()            # (the kernels' array type: no conversion later)
        if c:
            ep[old.inside[:c]] = self._cast_at(session, old.idx[:c])
        return ep

    def _place(self, session) -> bool:
        m = self.model
        session.place(m, session.joints_for(m, self.state))
        return True

    # ------------------------------------------------------------ pen-up
    def finish(self, session):
        n = self.samples.n if self.samples is not None else 0
        if self.region is None or self.inside == 0:
            where = {"canvas": "canvas", "mesh": "surface", "billboard": "billboard"}[self.surface]
            raise StrokeError(self.stroke, f"wholly off the {where}")
        if n < 2:
            raise StrokeError(self.stroke, f"under 2 samples ({n})")
        if self.samples.length <= 0.0:             # (the polyline's length, kept sample by sample)
            raise StrokeError(self.stroke, "zero length")
