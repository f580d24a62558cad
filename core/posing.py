"""The posing session: a character's current curves and displacements; events in, poses out.

This is what the service, the replay CLI and the UI all call::

    session = PosingSession(character)
    pose = session.apply(event)        # StrokeSample or Command -> Pose (or None)
    pose.positions                     # (J, 3) float64, world, rig order
    pose.changed                       # names of the regions this event changed

Live feedback: every stroke sample from the second one on yields an updated pose; only the
new sample (and, on the mesh, the edit points' rays) is ray-cast. A rejected stroke raises
:class:`~core.errors.StrokeError` and the pose goes back to what it was before the stroke.
The rules are in ``docs/method.md``.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, replace

import numpy as np

from . import fields, kernels, mapping, poses, reach
from .hinge import HingeModel, HingeSet, PoseTurns, region_table
from .character import Character
from .errors import CoreError, RegionError, StrokeError
from .events import Command, StrokeSample
from .history import History
from .nurbs import EPCurve
from .raycast import RayCaster
from .surfaces import ActiveStroke, RegionModel, RegionState

#: Live strokes a session keeps at most; past it the oldest is dropped (as if cancelled), so
#: sources that never send ``up`` cannot grow the session without bound.
MAX_LIVE_STROKES = 64        # per source
MAX_LIVE_TOTAL = 4096        # per session, all sources


@dataclass(frozen=True, eq=False)
class Pose:
    """Joint positions after one event.

    ``positions`` : (J, 3) float64 world positions in rig order (read-only).
    ``changed`` : regions whose joints this event moved (sorted by setup order).
    ``t`` : the source timestamp of the event that produced it.
    ``rotations`` : (J, 4) float64 world-from-rest rotations of the joints as unit
        quaternions x y z w (read-only), or None when no joint rotates (every joint then
        only translates: the paper's method). A joint's skinning transform is
        ``x -> R_j (x - rest_j) + positions_j`` (``core.skinning.skin``).
    """

    character: str
    t: float
    positions: np.ndarray
    changed: tuple
    rotations: np.ndarray | None = None


@dataclass(frozen=True)
class SessionOptions:
    """Switches for the stages beyond the paper (all off by default but re-orientation).

    reorient : a stroke drawn against the region's joint order is reversed (§6 limits).
    arc_length : edit points evenly spaced along the stroke instead of eq. 1's index spacing.
    one_euro : (min_cutoff Hz, beta, d_cutoff Hz) of a 1€ jitter filter on samples, or None.
    partial_redraw : a stroke that starts and ends near the region's curve replaces only
        that part of it.
    redraw_tolerance : "near", as a fraction of the canvas (2D) or of B's diagonal (3D).
    tangent_offset : p_aux = j + n · tangent_offset · model size (§4.2).
    two_joint_ends : 2-joint regions follow the stroke's two ends instead of the paper's
        first and middle edit points (e.g. mouth corners drawn corner to corner).
    reach : keep every region's joints within reach of their neighbours and of rest
        (``core/reach.py``), so no stroke can fold or tear the skinned mesh.
    hinges : the setup's hinge joints turn on their arcs (``core/hinge.py``); off, they
        translate like every other joint (the paper's method).
    region_ends : the setup's ``ends`` regions (two joints at a feature's two ends) follow the
        stroke's two ends; off, the paper's first and middle edit points.
    """

    reorient: bool = True
    arc_length: bool = False
    one_euro: tuple | None = None
    partial_redraw: bool = True
    redraw_tolerance: float = 0.05
    tangent_offset: float = mapping.TANGENT_OFFSET
    two_joint_ends: bool = False
    reach: bool = True
    hinges: bool = True
    region_ends: bool = True


#: The paper's method as written (``--paper``): eq. 1's edit points followed as drawn (no
#: re-orientation), the map M, no reach limits, hinge joints translated like any other, every
#: two-joint region on the first and middle edit points.
PAPER = SessionOptions(reorient=False, reach=False, hinges=False, region_ends=False)


#: Per character: the regions' reach limits (load-time data, shared by its sessions).
_REACH = weakref.WeakKeyDictionary()


def _carried(character: Character, region) -> list:
    """Rig indices of the joints the hinges of a region carry."""
    out = []
    for h in character.setup.hinges:
        if h.joint in region.joints:
            out += [character.rig.index(j) for j in h.carries]
    return out


def region_limits(character: Character) -> dict:
    """{region: :class:`core.reach.RegionReach`} of a character, computed once per character.

    A region's weight slope sums the skin weights of its joints and of the joints its hinges
    carry (they move together)."""
    hit = _REACH.get(character)
    if hit is None:
        rest = character.rig.rest_positions
        groups = [np.concatenate([character.region_joint_indices(r.name), _carried(character, r)]).astype(np.int64)
                  for r in character.setup.regions]
        slopes = reach.weight_slopes(character.vertices, character.faces, character.weights, groups)
        hit = {}
        own = reach.weight_slopes(character.vertices, character.faces, character.weights,
                                  [[j] for j in range(len(rest))])
        with np.errstate(divide="ignore"):
            joint_reach = np.where(own > 0, reach.REACH / own, np.inf)
        measured = reach.measured_reach(character.vertices, character.faces, character.weights, groups)
        for r, g, c, m in zip(character.setup.regions, groups, slopes, measured):
            g = character.region_joint_indices(r.name)
            # the rigid reach: the slope bound in every direction, or further where the mesh,
            # measured, holds the targets further in that direction (``reach.measured_reach``)
            bound = reach.REACH / c if c > 0 else np.inf
            hit[r.name] = reach.RegionReach(rest[g], np.inf, joint_reach=joint_reach[g],
                                            directional=reach.directional_reach(np.maximum(m, bound)))
        _REACH[character] = hit
    return hit


#: Per character: each hinge's turn within the deformation targets (load-time data).
_TURNS = weakref.WeakKeyDictionary()


def hinge_groups(character: Character) -> list:
    """Per hinge of the setup, the rig indices of the joints turned together with it: the
    hinges of its region about the same line (a lid's joints turn over the eyeball as one),
    then the joints they carry."""
    setup, rig = character.setup, character.rig
    region_of = {j: r.name for r in setup.regions for j in r.joints}
    out = []
    for h in setup.hinges:
        mates = [k for k in setup.hinges if region_of.get(k.joint) == region_of.get(h.joint)
                 and np.array_equal(k.pivot, h.pivot) and np.array_equal(k.axis, h.axis)]
        group = [rig.index(k.joint) for k in mates]
        group += [rig.index(j) for k in mates for j in k.carries if rig.index(j) not in group]
        out.append(group)
    return out


def hinge_turn_limits(character: Character) -> list:
    """[(lo, hi) radians] per hinge of the setup: its limits, narrowed to the turn the skinned
    mesh holds within the targets (``core.reach.hinge_reach``; the joints of
    :func:`hinge_groups` turned together). A hinge that carries or leads joints of other
    regions (the jaw, the lower lip riding on it, the corners following) may use
    ``reach.HINGE_SHARE`` of the edges past the 99.9th percentile's stretch. Hinges that turn
    only their own region's joints about one axis (the two lids) are measured turning together,
    each about its own pivot by the same angle -- they close together, and the skin between
    them (the nose's bridge) feels both -- with ``reach.SHARE`` each, like any region's move.
    Computed once per character."""
    hit = _TURNS.get(character)
    if hit is None:
        hinges = character.setup.hinges
        groups = hinge_groups(character)
        hit, measured = [], {}
        for h, group in zip(hinges, groups):
            if h.carries or h.follows:
                share, parts = reach.HINGE_SHARE, [(tuple(group), h.pivot)]
            else:
                parts = {}
                for k, g in zip(hinges, groups):
                    if not k.carries and not k.follows and np.array_equal(k.axis, h.axis):
                        parts.setdefault(tuple(g), k.pivot)
                parts = [(tuple(group), h.pivot)] + [(g, p) for g, p in parts.items() if g != tuple(group)]
                share = reach.SHARE * len(parts)
            key = frozenset(g for g, _ in parts)
            if key not in measured:
                measured[key] = reach.hinge_reach(character.vertices, character.faces, character.weights, group,
                                                  h.pivot, h.axis, h.limits, share=share,
                                                  follows=[character.rig.index(j) for j in h.follows],
                                                  follow=h.follow, others=parts[1:])
            hit.append(measured[key])
        _TURNS[character] = hit
    return hit


class PosingSession:
    """A character's posing state.

    Parameters
    ----------
    character : Character
    options : SessionOptions, optional
    caster : RayCaster, optional; built from the character's rest mesh when omitted
        (pass one to share the embree scene between sessions of the same character).
    """

    def __init__(self, character: Character, options: SessionOptions | None = None,
                 caster: RayCaster | None = None):
        self.character = character
        self.options = options or SessionOptions()
        self.caster = caster or RayCaster(character.vertices, character.faces)
        self.scale = self.caster.scale
        rest = character.rig.rest_positions
        self._rest = rest.copy()
        # a depth along any canvas's view in front of the whole mesh, wherever the mesh sits
        reach_out = float(np.sqrt((np.asarray(character.vertices) ** 2).sum(axis=1).max())) if len(character.vertices) else 0.0
        self._near = min(-self.scale * 2.0, -(reach_out + self.scale))
        self.regions = {}
        for i, r in enumerate(character.setup.regions):
            idx = character.region_joint_indices(r.name)
            self.regions[r.name] = RegionModel(
                name=r.name, order=i, joints=idx, rest=rest[idx],
                box=mapping.rest_box(rest[idx]), default_d=np.array(r.displacement, dtype=np.float64),
                two_joint_ends=self.options.two_joint_ends or (r.ends and self.options.region_ends))
        self._region_of_joint = np.full(len(rest), -1, dtype=np.int64)
        self._region_names = list(self.regions)
        for i, m in enumerate(self.regions.values()):
            self._region_of_joint[m.joints] = i
        self._frames = {}
        for c in character.setup.canvases:
            self._frames[c.name] = mapping.CanvasFrame(c.view, c.up)
        self._limits = dict(region_limits(character)) if self.options.reach else {}
        #: Hinges: all of them (rig order of declaration) and, per region, (index in region, model).
        self.hinges = []
        self._region_hinges = {}
        turns = hinge_turn_limits(character) if self.options.hinges and self._limits else ()
        arcs_set = set()
        m_joints = {r.name: r.joints for r in character.setup.regions}
        for i, h in enumerate(character.setup.hinges if self.options.hinges else ()):
            j = character.rig.index(h.joint)
            region = next(r.name for r in character.setup.regions if h.joint in r.joints)
            carried = [character.rig.index(k) for k in h.carries]
            limits, carried_reach = h.limits, None
            if self._limits:
                # the turn is measured on the mesh (the carried joints riding along), so the
                # region's translation reach does not hold the hinge's target back; a carried
                # joint may ride as far as the measured turn takes it, less what its own
                # region's stroke used of that region's reach (one budget for both moves)
                limits = turns[i]
                if region not in arcs_set:
                    # the region's joints go where their arcs go (``reach.arc_reach``)
                    arcs_set.add(region)
                    lim = self._limits[region]
                    arcs = [(rest[character.rig.index(k.joint)], k.pivot, k.axis, k.limits)
                            for k in character.setup.hinges if k.joint in m_joints[region]]
                    self._limits[region] = reach.RegionReach(lim.rest, np.inf, joint_reach=lim.joint_reach,
                                                             directional=reach.arc_reach(arcs))
                axis = np.asarray(h.axis, dtype=np.float64) / np.linalg.norm(h.axis)
                arm = rest[carried] - np.asarray(h.pivot, dtype=np.float64)
                radius = np.linalg.norm(arm - np.outer(arm @ axis, axis), axis=1)
                # each carried joint's own region's reach along the way the turn takes it
                tangent = np.cross(axis, arm)
                own = [self._limits[self._region_names[self._region_of_joint[k]]].radius_along(u)
                       if self._region_of_joint[k] >= 0 else np.inf for k, u in zip(carried, tangent)]
                carried_reach = np.maximum(own, max(abs(limits[0]), abs(limits[1])) * radius)
            model = HingeModel(j, rest[j], h.pivot, h.axis, limits, carried,
                               np.inf, rest[carried], carried_reach,
                               [character.rig.index(k) for k in h.follows], h.follow)
            self.hinges.append(model)
            idx = int(np.flatnonzero(self.regions[region].joints == j)[0])
            self._region_hinges.setdefault(region, []).append((idx, model))
        #: what a pose turns: each hinge that carries or leads joints, and per region one
        #: HingeSet of its hinges that move only their own joints (a lid's three)
        self._units, sets = [], {}
        for h in self.hinges:
            if len(h.moved) > 1:
                self._units.append(h)
            else:
                region = self._region_names[self._region_of_joint[h.joint]]
                if region not in sets:
                    sets[region] = []
                    self._units.append(sets[region])
                sets[region].append(h)
        self._units = [u if isinstance(u, HingeModel) else (u[0] if len(u) == 1 else HingeSet(u))
                       for u in self._units]
        #: the units packed for the compiled turns (``kernels.pose_turns``), their kept turns
        self._pose_turns = PoseTurns(self._units, len(rest), bool(self._limits))
        self._turn_args = self._pose_turns.args()
        self._rot_work = self._pose_turns.rot
        self._rot = None                  # the rotations of the kept turns (read-only), or None
        #: per region with hinges: (its hinges' rows in the region, their packed table)
        self._region_tables = {name: region_table(hs) for name, hs in self._region_hinges.items()}
        self._mesh_placements: dict = {}   # region -> mapping.MeshPlacement (made when first used)
        #: {region: factor} of the regions whose latest pose the reach limits scaled down.
        self.limited: dict = {}
        self.saved_poses: dict = {}
        self.keys: dict = {}
        self._active: dict = {}
        self.history = History()          # undo / redo (core/history.py)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> Pose:
        """Every region back to rest, displacements back to the setup's defaults."""
        self._positions = self._rest.copy()
        self._state = {name: RegionState() for name in self.regions}
        self.limited = {}
        self._d = {name: m.default_d.copy() for name, m in self.regions.items()}
        self._maps = {}
        self._active.clear()
        return self._pose(0.0, tuple(self.regions))

    @property
    def positions(self) -> np.ndarray:
        """(J, 3) float64 copy of the current joint world positions (carried joints turned
        by their hinges)."""
        return self.pose().positions.copy()

    @property
    def rotations(self):
        """(J, 4) world-from-rest quaternions x y z w, or None when no joint rotates (read-only)."""
        return self.pose().rotations

    def pose(self, t: float = 0.0) -> Pose:
        return self._pose(t, ())

    def _pose(self, t, changed) -> Pose:
        """The Pose now: the regions' joints, then each hinge unit's turn applied to its joint
        and the joints it carries (and those following it), in one compiled call
        (``kernels.pose_turns``). A unit keeps its turn until the positions it was made from
        change (most samples move other regions); the rotations are composed again only when
        a turn changed (read-only, shared by the poses until then)."""
        p = self._positions.copy()
        turning = kernels.pose_turns(p, *self._turn_args)
        if turning > 0:
            rot = self._rot_work.copy()
            rot.setflags(write=False)
            self._rot = rot
        elif turning == 0:
            self._rot = None
        rot = self._rot
        p.setflags(write=False)          # (rot: read-only already)
        pose = object.__new__(Pose)      # Pose(...) without the frozen dataclass's per-field
        pose.__dict__.update(character=self.character.name, t=float(t), positions=p,  # __init__:
                             changed=tuple(changed), rotations=rot)                   # one per sample
        return pose

    def displacement(self, region: str) -> np.ndarray:
        return self._d[self._model(region).name].copy()

    def deformation_space(self, region: str) -> np.ndarray:
        """(2, 3) the region's current deformation space B."""
        m = self._model(region)
        return mapping.deformation_space(m.box, self._d[m.name])

    def curve(self, region: str) -> EPCurve | None:
        """The region's current curve (edit points in the space of its surface), or None."""
        s = self._state[self._model(region).name]
        return None if s.edit_points is None else EPCurve(s.edit_points)

    def region_surface(self, region: str):
        return self._state[self._model(region).name].surface

    def _model(self, region: str) -> RegionModel:
        return fields.lookup(self.regions, region, "region", RegionError)

    # ------------------------------------------------------------------ for strokes and viewers
    # What a live stroke (``surfaces.ActiveStroke``) and a viewer (``core/overlay.py``) may
    # read and write of the session; the rest of its state is its own.
    def model(self, region: str) -> RegionModel:
        """The region's load-time data (joints, rest box, edit point count); RegionError if unknown."""
        return self._model(region)

    def region_state(self, region: str) -> RegionState:
        """The region's committed curve (what the last finished stroke or command left)."""
        return self._state[self._model(region).name]

    def frame(self, canvas: str) -> mapping.CanvasFrame:
        """The view frame of a 2D canvas."""
        return self._frames[canvas]

    def canvas_map(self, m: RegionModel, canvas: str):
        """(a, f, rest depth) of the map M of a region on a canvas (cached until d changes)."""
        return self._canvas_map(m, canvas)[:3]

    def canvas_direction(self, m: RegionModel, canvas: str):
        """The region's joint direction on a canvas in canvas units (2,), read-only -- what a
        stroke's orientation is checked against --, or None when the region has none; cached
        with M."""
        return self._canvas_map(m, canvas)[4]

    @property
    def near(self) -> float:
        """How far in front of the face a canvas joint's depth ray starts (world units, < 0)."""
        return self._near

    def region_joints(self, m: RegionModel) -> np.ndarray:
        """(t, 3) copy of the region's current joint positions."""
        return self._positions[m.joints].copy()

    def place(self, m: RegionModel, positions) -> None:
        """Set the region's joints (live feedback of a stroke; the stroke owns the region)."""
        self._positions[m.index] = positions

    def nearest_region(self, p, normal=None) -> str:
        """The region owning the joint nearest to p (§4.1; in-plane distance when a plane
        ``normal`` is given, as on a billboard)."""
        owned = self._region_of_joint >= 0
        if not owned.any():
            raise CoreError("the setup has no regions")
        rel = self._positions - p
        if normal is not None:
            rel = rel - np.outer(rel @ normal, normal)
        d2 = np.where(owned, np.einsum("ij,ij->i", rel, rel), np.inf)
        return self._region_names[int(self._region_of_joint[int(np.argmin(d2))])]

    # ------------------------------------------------------------------ events
    def apply(self, event) -> Pose | None:
        """Apply a stroke sample or a command. Returns the new pose, or None when the event
        changed no joint (e.g. the first sample of a stroke, ``save_pose``)."""
        if type(event) is StrokeSample:
            mark = self.history.before(self, event)
            pose = self._sample(event)
        elif isinstance(event, Command):
            if event.command in ("undo", "redo"):
                return self._pose(event.t, getattr(self.history, event.command)(self))
            mark = self.history.before(self, event)
            pose = self._command(event)
        elif isinstance(event, StrokeSample):
            mark = self.history.before(self, event)
            pose = self._sample(event)
        else:
            raise CoreError(f"not an event: {type(event).__name__}")
        self.history.after(self, event, mark)
        return pose

    def _sample(self, ev: StrokeSample) -> Pose | None:
        key = (ev.source, ev.stroke)
        active = self._active.get(key)
        if ev.phase == "down" or active is None:
            if active is not None:              # a new "down" on a live stroke restarts it
                self._abort(active)
            if ev.phase == "cancel":
                return None
            active = ActiveStroke.begin(self, ev)
            self._active[key] = active
            if len(self._active) > MAX_LIVE_STROKES:
                self._bound_live(ev.source)
        if ev.phase == "cancel":
            return self._abort(active, ev.t)
        try:
            changed = active.add(self, ev)
            if ev.phase == "up":
                active.finish(self)
        except StrokeError:
            self._abort(active)
            raise
        except CoreError as e:
            self._abort(active)
            raise StrokeError(ev.stroke, str(e)) from e
        if ev.phase == "up":
            del self._active[key]
            self._state[active.region] = active.state
        if not changed:
            return None
        return self._pose(ev.t, (active.region,))

    def _bound_live(self, source) -> None:
        """At most MAX_LIVE_STROKES live strokes per source (its oldest is dropped: another
        source's strokes are never touched) and MAX_LIVE_TOTAL in all."""
        mine = [a for k, a in self._active.items() if k[0] == source]
        if len(mine) > MAX_LIVE_STROKES:
            self._abort(mine[0])
        while len(self._active) > MAX_LIVE_TOTAL:
            self._abort(next(iter(self._active.values())))

    def _abort(self, active, t=None):
        """Drop a live stroke and put its region back as it was before the stroke."""
        self._active.pop(active.key, None)
        if active.region is None:
            return None
        m = self.regions[active.region]
        self._positions[m.joints] = active.before
        return self._pose(t or 0.0, (active.region,))

    def _set_region_joints(self, region: str, state: RegionState):
        m = self.regions[region]
        self._positions[m.joints] = self.joints_for(m, state)

    def joints_for(self, m: RegionModel, state: RegionState) -> np.ndarray:
        """(t, 3) the region's joint positions for a state (rest when it has no curve); a
        hinge joint lands on its arc (``core/hinge.py``)."""
        p = self._region_joints(m, state)
        return p if p is m.rest else self.hinged(m, p)

    def hinged(self, m: RegionModel, p, fresh: bool = False):
        """A region's joint positions with its hinge joints put on their arcs (the same
        array when the region has no hinge; ``kernels.hinged_rows``). A turn held back by the
        measured limits is noted in :attr:`limited`. ``fresh``: ``p`` is a new (t, 3) float64
        array of the caller's own, placed in place (else a copy is)."""
        table = self._region_tables.get(m.name)
        if table is None:
            return p
        if not fresh:
            p = np.array(p, dtype=np.float64)
        self._note_held(m, kernels.hinged_rows(p, *table))
        return p

    def _note_held(self, m: RegionModel, held: float) -> None:
        """A region's hinge turns held back by the measured limits (``held``: the smallest
        factor, ``kernels.hinged_rows``; NaN: none) noted in :attr:`limited`."""
        if self._limits and held == held:
            cur = self.limited.get(m.name, 1.0)
            self.limited[m.name] = cur if cur < held else held

    def place_canvas_sample(self, m: RegionModel, canvas: str, curve: tuple, near_start: bool, p_start: float,
                            tol: float, samples, n: int, cum, expected, eq1: bool):
        """(edit points (count, 2), joints (t, 3)) of a canvas stroke's first ``n`` samples
        (``samples`` (N, 2), their cumulative lengths ``cum``): a partial redraw of the
        region's old curve (``curve``: ``core.kernels.pack_curve``'s arrays) when the stroke
        started near it (``near_start``, its first sample at fraction ``p_start``, within
        ``tol``), else with ``eq1`` eq. 1 read against ``expected`` (``core.kernels.stroke_points_2d``);
        then M, the reach limits (their factor recorded in :attr:`limited`), the depth ray and
        the hinges -- the per-sample path of canvas strokes. None: neither rule applied."""
        hinges = self._region_tables.get(m.name)
        got = self._canvas_map(m, canvas)[3].joints_of_sample(curve, near_start, p_start, tol, samples, n, cum,
                                                             expected, eq1, m.drive, m.count, hinges)
        if got is None:
            return None
        if hinges is None:
            ep, joints, factor = got
            return ep, self._note_limit(m, joints, factor)
        ep, joints, factor, held = got
        self._note_limit(m, joints, factor)
        if held is None:                     # (not the compiled path: the hinges not placed yet)
            return ep, self.hinged(m, joints, fresh=True)
        if held == held:                     # (NaN: no turn held back)
            self._note_held(m, held)
        return ep, joints

    def mesh_joints(self, m: RegionModel, points) -> np.ndarray:
        """(t, 3) joints of a mesh curve's driving edit points (on R_m; an array or rows):
        within reach, back on R_m where the limits moved them (``mapping.MeshPlacement``)."""
        joints, factor = self._mesh_placement(m).joints(points)
        return self._note_limit(m, joints, factor)

    def place_mesh_stroke(self, m: RegionModel, rays, samples, n: int, reverse: bool):
        """(edit points (count, 3), joints (t, 3)) of eq. 1 on a mesh stroke's first ``n``
        samples (``rays`` (N, 6) and hits ``samples`` (N, 3); read from its end when
        ``reverse``), the hinges applied -- the per-sample path of mesh strokes."""
        hinges = self._region_tables.get(m.name)
        got = self._mesh_placement(m).joints_of_stroke(rays, samples, n, m.count, reverse, hinges)
        if hinges is None:
            ep, joints, factor = got
            return ep, self._note_limit(m, joints, factor)
        ep, joints, factor, held = got
        self._note_limit(m, joints, factor)
        if held == held:                     # (NaN: no turn held back)
            self._note_held(m, held)
        return ep, joints

    def _note_limit(self, m: RegionModel, joints, factor):
        """``joints``, the region's reach factor noted in :attr:`limited` (< 1: held back by
        the limits) or its mark cleared -- the one place a placement records it."""
        if factor < 1.0:
            self.limited[m.name] = factor
        elif self.limited:
            self.limited.pop(m.name, None)
        return joints

    def _mesh_placement(self, m: RegionModel) -> mapping.MeshPlacement:
        placement = self._mesh_placements.get(m.name)
        if placement is None:
            normals = self.caster.nearest(m.rest)[2]
            placement = self._mesh_placements[m.name] = mapping.MeshPlacement(
                self.caster, m.drive, normals, self.options.tangent_offset * self.scale, self._limits.get(m.name))
        return placement

    def _region_joints(self, m: RegionModel, state: RegionState) -> np.ndarray:
        if state.surface is None:
            self.limited.pop(m.name, None)
            return m.rest
        ep = state.edit_points[m.drive]
        if state.surface == "canvas":
            joints, factor = self._canvas_map(m, state.canvas)[3].joints(state.edit_points, m.drive)
            return self._note_limit(m, joints, factor)
        if state.surface == "mesh":
            return self.mesh_joints(m, ep)
        box = mapping.deformation_space(m.box, self._d[m.name])
        on_plane = state.billboard.map_to_box(ep, box, m.rest)
        placed = mapping.tangent_step(self.caster, on_plane, self.options.tangent_offset * self.scale)
        return self.limit(m, placed + state.offset)

    def limit(self, m: RegionModel, positions) -> np.ndarray:
        """A region's joint positions within reach (``core/reach.py``); records the factor in
        :attr:`limited` when they had to be scaled back."""
        lim = self._limits.get(m.name)
        if lim is None:
            return positions
        return self._note_limit(m, *lim.limit(positions))

    def _canvas_map(self, m: RegionModel, canvas: str):
        """(a, f, rest depth, its mapping.CanvasPlacement, the region's joint direction in
        canvas units (see :meth:`canvas_direction`)) of M for a region on a canvas; cached
        until d changes."""
        key = (m.name, canvas)
        hit = self._maps.get(key)
        if hit is None:
            frame = self._frames[canvas]
            a, f = frame.map_coefficients(mapping.deformation_space(m.box, self._d[m.name]))
            depth = m.rest @ frame.view
            lim = self._limits.get(m.name)
            placement = mapping.CanvasPlacement(self.caster, frame, a, f, depth, self._near, lim)
            direction = None
            if m.direction is not None:
                direction = frame.to_frame(m.direction)[:2] / np.where(a != 0, a, 1.0)
                direction.setflags(write=False)          # (shared by the strokes on it)
            hit = self._maps[key] = (a, f, depth, placement, direction)
        return hit

    def _set_d(self, region: str, d):
        self._d[region] = d
        for key in [k for k in self._maps if k[0] == region]:
            del self._maps[key]

    # ------------------------------------------------------------------ commands
    def _command(self, ev: Command) -> Pose | None:
        a = ev.args
        name = ev.command
        if name == "reset":
            return replace(self.reset(), t=ev.t)
        if name == "save_pose":
            self.saved_poses[a["name"]] = self.state()
            return None
        if name == "load_pose":
            if a.get("from") is not None:
                raise RegionError(f"load_pose from another character ({a['from']!r}): the server "
                                  "resolves it into apply_state; a session alone cannot")
            if a["name"] not in self.saved_poses:
                raise RegionError(f"unknown pose {a['name']!r} (saved: {sorted(self.saved_poses)})")
            return replace(self.load_state(self.saved_poses[a["name"]]), t=ev.t)
        if name == "set_key":
            self.keys[float(a["time"])] = self.state()
            return None
        if name == "delete_key":
            if self.keys.pop(float(a["time"]), None) is None:
                raise RegionError(f"no key at time {a['time']}")
            return None
        if name in ("apply_state", "mirror_region", "mirror_pose"):
            from .poses import check_regions, mirror_region, mirror_state
            if name == "apply_state":
                state = a["state"]
                check_regions(state, self.regions, "state")
            elif name == "mirror_pose":
                state = mirror_state(self.state(), self.character.setup)
            else:
                region = self._model(a["region"]).name
                mirrored = mirror_region(self.state([region]), region, self.character.setup, "state")
                state = {"regions": {k: v for k, v in mirrored["regions"].items() if k != region}
                         or mirrored["regions"]}
            return replace(self.load_state(state), t=ev.t)
        m = self._model(a["region"])
        if name == "set_displacement":
            self.set_displacement(m.name, a["d"])
        elif name == "clear_region":
            self._state[m.name] = RegionState()
            self._positions[m.joints] = m.rest
        elif name == "set_billboard":
            s = self._state[m.name]
            self._state[m.name] = replace(s, billboard=mapping.BillboardFrame(a["point"], a["normal"]))
            return None
        elif name in ("move_edit_point", "move_edit_point_world"):
            target = (a["x"], a["y"]) if name == "move_edit_point" else a["position"]
            self.move_edit_point(m.name, a["index"], target, world=name.endswith("world"))
        return self._pose(ev.t, (m.name,))

    def set_displacement(self, region: str, d) -> Pose:
        """Change d (per axis) for a region; its joints follow at once."""
        m = self._model(region)
        d = np.asarray(d, dtype=np.float64).reshape(-1)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d < 0):
            raise RegionError(f"region {region!r}: displacement must be 3 finite numbers >= 0, got {d.tolist()}")
        self._set_d(m.name, d)
        self._set_region_joints(m.name, self._state[m.name])
        return self._pose(0.0, (m.name,))

    def move_edit_point(self, region: str, index: int, point, world: bool = False) -> Pose:
        """Move one edit point of a region's curve; its joint moves and the curve re-shapes.

        ``point`` is in the curve's own space (canvas x, y for a canvas curve; a world
        position for mesh and billboard curves) unless ``world`` says it is a world position.
        """
        m = self._model(region)
        s = self._state[m.name]
        if s.edit_points is None:
            raise RegionError(f"region {region!r} has no curve to edit")
        k = len(s.edit_points)
        if not 0 <= int(index) < k:
            raise RegionError(f"region {region!r}: edit point {index} out of range 0..{k - 1}")
        p = np.asarray(point, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(p)):
            raise RegionError(f"region {region!r}: edit point position is not finite")
        if s.surface == "canvas" and world:
            frame = self._frames[s.canvas]
            a, f = frame.map_coefficients(self.deformation_space(m.name))
            safe = np.where(a != 0, a, 1.0)
            p = np.where(a != 0, (frame.to_frame(p)[:2] - f) / safe, s.edit_points[index])
        elif s.surface == "canvas" and len(p) != 2:
            raise RegionError(f"region {region!r}: a canvas edit point takes x, y")
        elif s.surface == "mesh":
            if len(p) != 3:
                raise RegionError(f"region {region!r}: a mesh edit point takes a world position")
            p = self.caster.nearest(p)[0][0]
        elif s.surface == "billboard":
            if len(p) != 3:
                raise RegionError(f"region {region!r}: a billboard edit point takes a world position")
            n = s.billboard.normal
            p = p - n * float((p - s.billboard.point) @ n)
        ep = s.edit_points.copy()
        ep[int(index)] = p
        self._state[m.name] = replace(s, edit_points=ep)
        self._set_region_joints(m.name, self._state[m.name])
        return self._pose(0.0, (m.name,))

    # ------------------------------------------------------------------ pose state
    def state(self, regions=None) -> dict:
        """The pose as a JSON-able dict (``core.poses``; ``docs/poses-and-animation.md``): per
        region, the curve's edit points in canvas space (2D canvases: the canvas's own [0, 1]^2;
        mesh and billboard curves: normalised in the deformation space B), d, the surface."""
        out = {}
        for name in (regions or self.regions):
            m = self._model(name)
            out[m.name] = poses.region_entry(m, self._state[m.name], self._d[m.name], self.scale)
        return {"version": poses.STATE_VERSION, "regions": out}

    def load_state(self, state: dict) -> Pose:
        """Apply a pose state (from :meth:`state`, a pose file, or another character with the
        same region names: retargeting). Regions the state names are set (``surface: None``
        puts one back to rest); the others are left as they are. The state is checked first
        (:func:`core.poses.validate_state`: a :class:`~core.poses.PoseError` naming the
        field); nothing changes when any of it is wrong."""
        state = poses.validate_state(state)
        new = {}
        for name, entry in state["regions"].items():
            m = self._model(name)
            canvases = [c.name for c in self.character.setup.canvases if c.region == m.name]
            new[m.name] = poses.region_from_entry(m, entry, self.scale, self.caster, canvases)
        for name, (d, s) in new.items():
            self._set_d(name, d)
            self._state[name] = s
            self._set_region_joints(name, s)
        changed = tuple(n for n in self.regions if n in new)
        return self._pose(0.0, changed)


def retarget(driver: PosingSession, follower: PosingSession, changed, names=None) -> Pose | None:
    """Copy the regions ``changed`` of the driver's pose onto a follower ("sketch once, use
    many", §5.1). The one retargeting rule: the server's followers and the tests use it.

    The changed regions' pose state (:meth:`PosingSession.state`: edit points in canvas
    space or normalised in B, d, the model scale) is loaded into the follower, which maps
    it into its *own* deformation spaces. Only regions both characters have are copied
    (same names). A follower that has none of the changed regions is left as it was and
    gets no pose: the result is then None (nothing moved, nothing to publish).

    ``names`` ({driver region: follower region}, :func:`core.regionnames.match_regions`)
    copies regions whose names differ (aliases, ``--map``); without it, same names only.

    Returns the follower's new pose (``changed``: the copied regions), or None. Raises
    :class:`~core.errors.CoreError` when the follower cannot take the state.
    """
    if names is None:
        shared = [r for r in changed if r in follower.regions and r in driver.regions]
        if not shared:
            return None
        return follower.load_state(driver.state(shared))
    shared = [r for r in changed if r in driver.regions and names.get(r) in follower.regions]
    if not shared:
        return None
    state = driver.state(shared)
    state["regions"] = {names[r]: entry for r, entry in state["regions"].items()}
    return follower.load_state(state)
