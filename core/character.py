"""Characters: a mesh skinned to a bone rig, plus the setup that says how strokes drive it.

The core only holds arrays; reading and writing character files lives in
``service/characters`` (the core does no I/O).

Conventions (glTF's): right-handed, Y up, metres, the face looking along +Z.

- :class:`Rig` -- joint names, parents, rest world transforms.
- :class:`Region` -- an ordered list of joints driven by one stroke (paper §3) and its
  displacement d (§4.2).
- :class:`Canvas` -- a fixed 2D drawing rectangle of one region (§4.2.1) in the canvas layout.
- :class:`Hinge` -- a region joint whose stroke turns it about a pivot and axis (a jaw).
- :class:`Setup` -- regions + canvases + hinges; shared by every character with the same rig.
- :class:`Character` -- mesh + rig + skin weights + setup, validated on construction.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from . import fields
from .errors import CharacterError

WEIGHT_TOLERANCE = 1e-4


def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise CharacterError(f"{what}: expected 3 finite numbers, got {v.tolist()}")
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise CharacterError(f"{what}: zero-length vector")
    return v / n


@dataclass(frozen=True, eq=False)
class Rig:
    """A bone rig.

    Parameters
    ----------
    joint_names : (J,) str, unique
    parents : (J,) int, index of each joint's parent or -1 for a root; parents come first
        is *not* required.
    rest_world : (J, 4, 4) float, each joint's world transform at rest (column vectors,
        translation in ``[:3, 3]``).
    """

    joint_names: tuple
    parents: np.ndarray
    rest_world: np.ndarray

    def __post_init__(self):
        names = tuple(str(n) for n in self.joint_names)
        object.__setattr__(self, "joint_names", names)
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise CharacterError(f"rig.joints: duplicate joint names {dup}")
        parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        rest = np.asarray(self.rest_world, dtype=np.float64)
        if parents.shape != (len(names),):
            raise CharacterError(f"rig.parents: expected {len(names)} entries, got {parents.shape[0]}")
        if np.any(parents < -1) or np.any(parents >= len(names)):
            raise CharacterError("rig.parents: index out of range")
        if np.any(parents == np.arange(len(names))):
            raise CharacterError("rig.parents: a joint is its own parent")
        if rest.shape != (len(names), 4, 4) or not np.all(np.isfinite(rest)):
            raise CharacterError(f"rig.rest_world: expected ({len(names)}, 4, 4) finite, got {rest.shape}")
        for a in (parents, rest):
            a.setflags(write=False)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "rest_world", rest)
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})

    @classmethod
    def from_positions(cls, joint_names, parents, positions) -> "Rig":
        """A rig whose joints have identity rotation at the given world positions (J, 3)."""
        positions = np.asarray(positions, dtype=np.float64)
        rest = np.tile(np.eye(4), (len(positions), 1, 1))
        rest[:, :3, 3] = positions
        return cls(tuple(joint_names), np.asarray(parents), rest)

    @property
    def rest_positions(self) -> np.ndarray:
        """(J, 3) float: joint world positions at rest."""
        return self.rest_world[:, :3, 3]

    def __len__(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise CharacterError(f"unknown joint {name!r}") from None


@dataclass(frozen=True, eq=False)
class Region:
    """An ordered list of joints driven together by one stroke (paper §3).

    ``displacement`` is the default d (per axis, metres) that grows the region's rest box
    into its deformation space B (§4.2). ``ends`` (two-joint regions only): the two joints sit
    at the two ends of a feature (the mouth corners), so they follow a stroke's two ends --
    the paper's rule gives a two-joint region the first and the middle edit point, which reads
    a U drawn across the mouth as "left end, bottom" (``docs/method.md``).
    """

    name: str
    joints: tuple
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ends: bool = False

    def __post_init__(self):
        object.__setattr__(self, "joints", tuple(str(j) for j in self.joints))
        d = np.asarray(self.displacement, dtype=np.float64).reshape(-1)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d < 0):
            raise CharacterError(
                f"region {self.name!r}.displacement: expected 3 finite numbers >= 0, got {d.tolist()}")
        d.setflags(write=False)
        object.__setattr__(self, "displacement", d)
        if not self.joints:
            raise CharacterError(f"region {self.name!r}: has no joints")
        if not isinstance(self.ends, bool) or (self.ends and len(self.joints) != 2):
            raise CharacterError(f"region {self.name!r}.ends: true only for a region of two joints, "
                                 f"got {self.ends!r} with {len(self.joints)}")


@dataclass(frozen=True, eq=False)
class Canvas:
    """A fixed 2D drawing canvas of one region (paper §4.2.1).

    ``rect`` = (x0, y0, x1, y1) is where the canvas sits in the face-shaped canvas layout,
    in layout units [0, 1]^2, x to the right, y up. A stroke on the canvas uses the canvas's
    own normalised coordinates [0, 1]^2 (c_0 = (0, 0), c_1 = (1, 1) in the map M).
    ``view`` is the unit vector the canvas looks along (``(0, 0, -1)``: a front view);
    ``up`` is the world direction that is "up" on the canvas.
    """

    name: str
    region: str
    rect: tuple
    view: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))

    def __post_init__(self):
        rect = tuple(float(v) for v in self.rect)
        if len(rect) != 4 or not all(np.isfinite(rect)) or rect[2] <= rect[0] or rect[3] <= rect[1]:
            raise CharacterError(f"canvas {self.name!r}.rect: expected (x0, y0, x1, y1) with x1>x0, y1>y0, got {rect}")
        object.__setattr__(self, "rect", rect)
        view = _unit(self.view, f"canvas {self.name!r}.view")
        up = _unit(self.up, f"canvas {self.name!r}.up")
        up = up - view * float(up @ view)
        if np.linalg.norm(up) < 1e-6:
            raise CharacterError(f"canvas {self.name!r}.up: parallel to view")
        up = up / np.linalg.norm(up)
        for a in (view, up):
            a.setflags(write=False)
        object.__setattr__(self, "view", view)
        object.__setattr__(self, "up", up)

    @property
    def right(self) -> np.ndarray:
        """(3,) the world direction of the canvas's +x: ``view x up``."""
        return np.cross(self.view, self.up)

    def contains(self, layout_xy) -> bool:
        x, y = layout_xy
        x0, y0, x1, y1 = self.rect
        return x0 <= x <= x1 and y0 <= y <= y1

    def to_canvas(self, layout_xy) -> tuple:
        """Layout coordinates -> this canvas's own normalised coordinates."""
        x, y = layout_xy
        x0, y0, x1, y1 = self.rect
        return ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0))

    def to_layout(self, canvas_xy) -> tuple:
        """This canvas's own normalised coordinates -> layout coordinates (the inverse of
        :meth:`to_canvas`; the studio page's ``canvasToLayout`` is held to it)."""
        x, y = canvas_xy
        x0, y0, x1, y1 = self.rect
        return (x0 + x * (x1 - x0), y0 + y * (y1 - y0))


@dataclass(frozen=True, eq=False)
class Hinge:
    """A region joint whose stroke drives a rotation about a fixed line (beyond the paper).

    ``joint`` turns about the line through ``pivot`` along ``axis`` (unit; the angle is
    positive counter-clockwise looking down the axis), within ``limits`` (lo, hi) in
    radians; the joints in ``carries`` turn with it (``core/hinge.py``), the joints in
    ``follows`` by ``follow`` (0..1) of its angle (the mouth corners, half-way between the
    upper lip that stays and the lower lip that rides on the jaw).
    """

    joint: str
    pivot: np.ndarray
    axis: np.ndarray
    limits: tuple = (-np.pi, np.pi)
    carries: tuple = ()
    follows: tuple = ()
    follow: float = 0.0

    def __post_init__(self):
        pivot = np.asarray(self.pivot, dtype=np.float64).reshape(-1)
        if pivot.shape != (3,) or not np.all(np.isfinite(pivot)):
            raise CharacterError(f"hinge {self.joint!r}.pivot: expected 3 finite numbers, got {pivot.tolist()}")
        axis = _unit(self.axis, f"hinge {self.joint!r}.axis")
        lo, hi = (float(x) for x in self.limits)
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > 0 or hi < 0 or lo < -np.pi or hi > np.pi:
            raise CharacterError(f"hinge {self.joint!r}.limits: expected lo <= 0 <= hi within ±180°, "
                                 f"got {np.degrees([lo, hi]).tolist()} degrees")
        carries = tuple(str(j) for j in self.carries)
        if self.joint in carries or len(set(carries)) != len(carries):
            raise CharacterError(f"hinge {self.joint!r}.carries: a joint listed twice or the hinge itself")
        follows = tuple(str(j) for j in self.follows)
        if self.joint in follows or len(set(follows + carries)) != len(follows) + len(carries):
            raise CharacterError(f"hinge {self.joint!r}.follows: a joint listed twice, carried or the hinge itself")
        follow = float(self.follow)
        if not 0.0 <= follow <= 1.0:
            raise CharacterError(f"hinge {self.joint!r}.follow: expected a share of the turn in [0, 1], got {follow}")
        for a in (pivot, axis):
            a.setflags(write=False)
        object.__setattr__(self, "pivot", pivot)
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "limits", (lo, hi))
        object.__setattr__(self, "carries", carries)
        object.__setattr__(self, "follows", follows)
        object.__setattr__(self, "follow", follow)


@dataclass(frozen=True, eq=False)
class Setup:
    """Regions, canvases and hinges of a rig (the paper's setup file)."""

    name: str
    regions: tuple
    canvases: tuple = ()
    hinges: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "regions", tuple(self.regions))
        object.__setattr__(self, "canvases", tuple(self.canvases))
        object.__setattr__(self, "hinges", tuple(self.hinges))
        names = [r.name for r in self.regions]
        if len(set(names)) != len(names):
            raise CharacterError(f"setup {self.name!r}: duplicate region names")
        cnames = [c.name for c in self.canvases]
        if len(set(cnames)) != len(cnames):
            raise CharacterError(f"setup {self.name!r}: duplicate canvas names")
        owner = {}
        for r in self.regions:
            for j in r.joints:
                if j in owner:
                    raise CharacterError(
                        f"setup {self.name!r}: joint {j!r} is in two regions ({owner[j]!r} and {r.name!r})")
                owner[j] = r.name
            if len(set(r.joints)) != len(r.joints):
                raise CharacterError(f"region {r.name!r}: a joint is listed twice")
        for c in self.canvases:
            if c.region not in names:
                raise CharacterError(f"canvas {c.name!r}: unknown region {c.region!r}")
        hinged = [h.joint for h in self.hinges]
        if len(set(hinged)) != len(hinged):
            raise CharacterError(f"setup {self.name!r}: a joint has two hinges")
        for h in self.hinges:
            if h.joint not in owner:
                raise CharacterError(f"hinge {h.joint!r}: the joint is in no region")
            for j in h.carries:
                if j in hinged:
                    raise CharacterError(f"hinge {h.joint!r}.carries: {j!r} is a hinge itself")
            for j in h.follows:
                if j in hinged:
                    raise CharacterError(f"hinge {h.joint!r}.follows: {j!r} is a hinge itself")
        object.__setattr__(self, "_regions", {r.name: r for r in self.regions})
        object.__setattr__(self, "_canvases", {c.name: c for c in self.canvases})

    def region(self, name: str) -> Region:
        return fields.lookup(self._regions, name, "region", CharacterError)

    def canvas(self, name: str) -> Canvas:
        return fields.lookup(self._canvases, name, "canvas", CharacterError)

    def canvas_at(self, layout_xy):
        """The canvas whose layout rectangle contains ``layout_xy``, or None."""
        for c in self.canvases:
            if c.contains(layout_xy):
                return c
        return None


@dataclass(frozen=True, eq=False)
class Character:
    """A mesh skinned to a rig, with its setup. Validated on construction.

    Parameters
    ----------
    vertices : (V, 3) float, rest mesh (also the reference mesh R_m)
    faces : (F, 3) int
    rig : Rig
    weights : (V, J) scipy.sparse or dense float, rows sum to 1
    setup : Setup, every joint it names exists in the rig
    metadata : dict, free-form (where the files came from, ...)
    metres_per_unit : float > 0, the length of one unit of the mesh and rig in metres. Positions
        everywhere (poses, the wire, pose files' d) are in these units; multiply by it for metres.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rig: Rig
    weights: scipy.sparse.csr_matrix
    setup: Setup
    metadata: dict = field(default_factory=dict)
    metres_per_unit: float = 1.0

    def __post_init__(self):
        mpu = self.metres_per_unit
        if isinstance(mpu, bool) or not isinstance(mpu, (int, float)) or not np.isfinite(mpu) or mpu <= 0:
            raise CharacterError(f"character {self.name!r}.metres_per_unit: expected a number > 0, got {mpu!r}")
        object.__setattr__(self, "metres_per_unit", float(mpu))
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or not np.all(np.isfinite(v)):
            raise CharacterError(f"character {self.name!r}.vertices: expected (V, 3) finite, got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise CharacterError(f"character {self.name!r}.faces: expected (F, 3), got {f.shape}")
        if f.min() < 0 or f.max() >= len(v):
            raise CharacterError(f"character {self.name!r}.faces: vertex index out of range")
        w = scipy.sparse.csr_matrix(self.weights, dtype=np.float64)
        if w.shape != (len(v), len(self.rig)):
            raise CharacterError(
                f"character {self.name!r}.weights: expected shape ({len(v)}, {len(self.rig)}), got {w.shape}")
        if w.nnz and (not np.all(np.isfinite(w.data)) or w.data.min() < 0):
            raise CharacterError(f"character {self.name!r}.weights: negative or non-finite weight")
        sums = np.asarray(w.sum(axis=1)).reshape(-1)
        bad = np.flatnonzero(np.abs(sums - 1.0) > WEIGHT_TOLERANCE)
        if len(bad):
            raise CharacterError(
                f"character {self.name!r}.weights: {len(bad)} vertices whose weights don't sum to 1 "
                f"(first: vertex {int(bad[0])}, sum {sums[bad[0]]:.6f})")
        for r in self.setup.regions:
            for j in r.joints:
                if j not in self.rig._index:
                    raise CharacterError(f"region {r.name!r}: unknown joint {j!r}")
        for h in self.setup.hinges:
            for j in h.carries:
                if j not in self.rig._index:
                    raise CharacterError(f"hinge {h.joint!r}.carries: unknown joint {j!r}")
            for j in h.follows:
                if j not in self.rig._index:
                    raise CharacterError(f"hinge {h.joint!r}.follows: unknown joint {j!r}")
        for a in (v, f):
            a.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "weights", w)

    def region_joint_indices(self, region: str) -> np.ndarray:
        """(t,) int: rig indices of a region's joints, in the region's order."""
        return np.array([self.rig.index(j) for j in self.setup.region(region).joints], dtype=np.int64)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: rest mesh bounding box."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def scale(self) -> float:
        """The rest mesh's bounding-box diagonal (model size for tolerances and offsets)."""
        b = self.bounds
        return float(np.linalg.norm(b[1] - b[0]))

    def rig_hash(self) -> str:
        """sha256 of joint names, parents and rest transforms (identifies the rig on the wire)."""
        h = hashlib.sha256()
        h.update("\0".join(self.rig.joint_names).encode())
        h.update(np.ascontiguousarray(self.rig.parents, dtype="<i4").tobytes())
        h.update(np.ascontiguousarray(self.rig.rest_world, dtype="<f8").tobytes())
        return h.hexdigest()

    def setup_hash(self) -> str:
        """sha256 of the setup's regions (joint order) and canvases: poses are portable across
        characters with the same setup hash."""
        h = hashlib.sha256()
        for r in self.setup.regions:
            h.update(f"R{r.name}:{','.join(r.joints)}{':ends' if r.ends else ''};".encode())
        for c in self.setup.canvases:
            h.update(f"C{c.name}:{c.region}:{c.rect}:{c.view.round(6).tolist()};".encode())
        return h.hexdigest()
