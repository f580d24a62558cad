"""The MakeHuman base mesh and its "default" rig, and the face character built from them.

Sources (CC0, ``shared/assets/makehuman``): ``base.obj`` (the whole body, Y up, ~17 units tall,
i.e. decimetres, face toward +Z; OBJ groups ``g body`` = the skin, ``g joint-<name>`` = small
cubes marking joint centres, ``g helper-*`` = eyelashes, tights, ...) and ``rig.default.json``
(163 bones; each bone's ``head`` and ``tail`` say how to place it on base.obj).

Bone placement strategies (:func:`place_bones`):

- ``VERTEX`` + ``vertex_index``: that vertex of base.obj;
- ``CUBE`` + ``cube_name``: the centre (vertex mean) of the ``g <cube_name>`` group;
- ``MEAN`` + ``vertex_indices``: the mean of those vertices (``cube_names`` also accepted).

``default_position`` is in another frame (Blender's, Z up) and is not used.

The **face character** (:func:`makehuman_face_character`) keeps the ``g body`` skin above the
neck (``neck01``'s head) as the mesh and, as joints, the root ``head`` plus the face bones
named in :data:`FACE_REGIONS`; its setup has the default character's 11 region names (so
poses retarget) and canvas layout, with MakeHuman bones in each region ordered by increasing
X (brows: ``oculi02`` outer, ``oculi01`` mid; eyelids: ``orbicularis03``; ...). A joint sits at its bone's head,
except the bones listed with ``"tail"`` -- the eyelids, whose heads are all at the eye's centre,
and the lower lip and jaw bones, whose heads lie below the lip and inside the head -- which sit
at their tails, on the feature they move. A region joint off the skin (the upper-lid cube sits
in the eye opening, the eyeballs being helpers that are not kept) moves onto the skin straight
in front of it (ray cast along -Z), as the auto face rig places its joints. Rest transforms carry positions only (the method
translates joints). Weights are automatic (:mod:`~characters.autoweights`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.character import Canvas, Character, Region, Rig, Setup
from core.raycast import RayCaster

from .errors import CharacterFileError
from .autorig import HUMAN_NOSE_TO_CHIN, find_face_box, round_d
from .autoweights import auto_weights
from .default_head.setup import CANVASES

#: Region -> MakeHuman bones (increasing X) as (bone, "head" | "tail").
FACE_REGIONS = {
    "brow_r": (("oculi02.R", "head"), ("oculi01.R", "head")),
    "brow_l": (("oculi01.L", "head"), ("oculi02.L", "head")),
    "lid_r": (("orbicularis03.R", "tail"),),
    "lid_l": (("orbicularis03.L", "tail"),),
    "nose": (("levator06.R", "head"), ("levator06.L", "head")),
    "cheek_r": (("risorius03.R", "head"), ("levator03.R", "head")),
    "cheek_l": (("levator03.L", "head"), ("risorius03.L", "head")),
    "lip_upper": (("oris03.R", "head"), ("oris05", "head"), ("oris03.L", "head")),
    "lip_lower": (("oris07.R", "tail"), ("oris01", "tail"), ("oris07.L", "tail")),
    "mouth_corners": (("levator05.R", "head"), ("levator05.L", "head")),
    "jaw": (("jaw", "tail"),),
}
ROOT_BONE = "head"
NECK_BONE = "neck01"
#: The default setup's d (metres) scaled to this face by nose-to-chin height, as in autorig.
SETUP_NAME = "makehuman-face"


@dataclass(frozen=True)
class BaseMesh:
    """base.obj as read: all vertices, and triangulated faces per OBJ group.

    Attributes
    ----------
    vertices : (V, 3) float64, in file order (rig vertex indices refer to these)
    groups : {group name: (F, 3) int64 triangles}
    """

    vertices: np.ndarray
    groups: dict


def read_base_obj(path) -> BaseMesh:
    """Parse an OBJ keeping its ``g`` groups and vertex order (polygons fan-triangulated)."""
    path = Path(path)
    if not path.is_file():
        raise CharacterFileError(path, "file not found")
    verts, faces, current = [], {}, "default"
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            if line.startswith("v "):
                try:
                    verts.append([float(x) for x in line.split()[1:4]])
                except ValueError:
                    raise CharacterFileError(path, f"bad vertex line: {line.strip()!r}", f"line {lineno}") from None
            elif line.startswith("g "):
                current = line[2:].strip()
            elif line.startswith("f "):
                try:
                    idx = [int(t.split("/")[0]) for t in line.split()[1:]]
                except ValueError:
                    raise CharacterFileError(path, f"bad face line: {line.strip()!r}", f"line {lineno}") from None
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                tri = faces.setdefault(current, [])
                for k in range(1, len(idx) - 1):
                    tri.append((idx[0], idx[k], idx[k + 1]))
    v = np.asarray(verts, dtype=np.float64)
    groups = {g: np.asarray(t, dtype=np.int64).reshape(-1, 3) for g, t in faces.items()}
    for g, t in groups.items():
        if t.size and (t.min() < 0 or t.max() >= len(v)):
            raise CharacterFileError(path, f"face index out of range in group {g!r}")
    return BaseMesh(v, groups)


def read_rig_json(path) -> dict:
    """The MakeHuman rig JSON: {bone: {"head": {...}, "tail": {...}, "parent": name|None, ...}}."""
    from .format import read_json
    doc = read_json(path)
    for name, bone in doc.items():
        if not isinstance(bone, dict) or "head" not in bone or "tail" not in bone:
            raise CharacterFileError(path, "expected an object with 'head' and 'tail'", name)
    return doc


def _place(base: BaseMesh, spec: dict, path, field) -> np.ndarray:
    s = spec.get("strategy")
    V = len(base.vertices)
    try:
        if s == "VERTEX":
            i = int(spec["vertex_index"])
            if not 0 <= i < V:
                raise CharacterFileError(path, f"vertex_index {i} out of range (base mesh has {V})", field)
            return base.vertices[i]
        if s == "CUBE":
            return _cube_centre(base, spec["cube_name"], path, field)
        if s == "MEAN":
            pts = [base.vertices[int(i)] for i in spec.get("vertex_indices", [])]
            pts += [_cube_centre(base, c, path, field) for c in spec.get("cube_names", [])]
            if not pts:
                raise CharacterFileError(path, "MEAN with no vertex_indices/cube_names", field)
            return np.mean(pts, axis=0)
    except (KeyError, TypeError, IndexError, ValueError) as e:
        raise CharacterFileError(path, f"strategy {s!r}: bad or missing {e}", field) from None
    raise CharacterFileError(path, f"unknown strategy {s!r} (VERTEX, CUBE or MEAN)", field + ".strategy")


def _cube_centre(base: BaseMesh, name: str, path, field) -> np.ndarray:
    tri = base.groups.get(name)
    if tri is None or not len(tri):
        raise CharacterFileError(path, f"no OBJ group {name!r} in the base mesh", field + ".cube_name")
    return base.vertices[np.unique(tri)].mean(axis=0)


def place_bones(base: BaseMesh, rig: dict, path="rig") -> dict:
    """{bone: (head (3,), tail (3,), parent name or None)} for every bone of the rig."""
    out = {}
    for name, bone in rig.items():
        head = _place(base, bone["head"], path, f"{name}.head")
        tail = _place(base, bone["tail"], path, f"{name}.tail")
        out[name] = (head, tail, bone.get("parent"))
    return out


def _face_setup(scale: float, jaw_pivot=None, eyes=None) -> Setup:
    """The face setup; the jaw hinged about ``jaw_pivot`` (the jaw bone's head, where MakeHuman
    puts the temporomandibular joint), carrying the lower lip's bones; each lid of ``eyes``
    ({lid region: the eye's centre, where its eyelid bones' heads are}) hinged about it."""
    from .default_head.setup import ENDS, REGIONS as DEFAULT_REGIONS, jaw_hinge, lid_hinges
    regions = tuple(Region(r, tuple(b for b, _ in bones), round_d(np.asarray(DEFAULT_REGIONS[r][1]) * scale),
                           r in ENDS and len(bones) == 2)
                    for r, bones in FACE_REGIONS.items())
    canvases = tuple(Canvas(c, region, rect, view, (0.0, 1.0, 0.0)) for c, (region, rect, view) in CANVASES.items())
    hinges = ()
    if jaw_pivot is not None:
        (jaw, _), = FACE_REGIONS["jaw"]
        hinges = (jaw_hinge(jaw_pivot, jaw, [b for b, _ in FACE_REGIONS["lip_lower"]],
                            [b for b, _ in FACE_REGIONS["mouth_corners"]]),)
    for r, centre in (eyes or {}).items():
        hinges += lid_hinges([b for b, _ in FACE_REGIONS[r]], centre)
    return Setup(SETUP_NAME, regions, canvases, hinges)


def makehuman_face_character(base_obj, rig_json, name: str = "makehuman-face") -> Character:
    """The MakeHuman face character (see the module docstring)."""
    base = read_base_obj(base_obj)
    rig = read_rig_json(rig_json)
    bones = place_bones(base, rig, rig_json)
    for r, spec in FACE_REGIONS.items():
        for b, _ in spec:
            if b not in bones:
                raise CharacterFileError(rig_json, f"region {r!r} needs bone {b!r}, which the rig lacks", b)
    for b in (ROOT_BONE, NECK_BONE):
        if b not in bones:
            raise CharacterFileError(rig_json, f"the rig has no {b!r} bone", b)
    body = base.groups.get("body")
    if body is None:
        raise CharacterFileError(base_obj, "no 'g body' group (the skin)")
    cut = bones[NECK_BONE][0][1]
    keep = body[np.all(base.vertices[body][:, :, 1] > cut, axis=1)]
    used = np.unique(keep)
    remap = np.full(len(base.vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    vertices, faces = base.vertices[used], remap[keep]

    names = [ROOT_BONE] + [b for spec in FACE_REGIONS.values() for b, _ in spec]
    where = {b: (0 if end == "head" else 1) for spec in FACE_REGIONS.values() for b, end in spec}
    positions = [bones[ROOT_BONE][0]] + [bones[b][where[b]] for b in names[1:]]
    index = {n: i for i, n in enumerate(names)}
    parents = [-1]
    for b in names[1:]:
        p = bones[b][2]
        while p is not None and p not in index:
            p = bones[p][2] if p in bones else None
        parents.append(index.get(p, 0) if p is not None else 0)
    positions = np.asarray(positions)
    caster = RayCaster(vertices, faces)
    closest = caster.nearest(positions[1:])[0]
    off = np.linalg.norm(closest - positions[1:], axis=1) > 1e-6 * caster.scale
    if off.any():
        origins = positions[1:][off] + np.array([0.0, 0.0, caster.scale])
        hits, hit_faces = caster.cast(origins, np.tile([0.0, 0.0, -1.0], (int(off.sum()), 1)))
        hits[hit_faces < 0] = closest[off][hit_faces < 0]
        positions[1:][off] = hits
    # no handle patches (autoweights.HANDLE_SCALE): measured, they cost this face's jaw more
    # than they give its smile (docs/method.md)
    weights = auto_weights(vertices, faces, positions, np.asarray(parents), names=names, handle_scale=0.0)
    box = find_face_box(caster)
    scale = (box.height / 2) / HUMAN_NOSE_TO_CHIN
    return Character(name, vertices, faces, Rig.from_positions(names, parents, positions), weights,
                     _face_setup(scale, bones[FACE_REGIONS["jaw"][0][0]][0],
                                 {r: bones[FACE_REGIONS[r][0][0]][0] for r in ("lid_r", "lid_l")}), {"source": "makehuman", "neck_cut_y": float(cut),
                                          "snapped_to_skin": [n for n, o in zip(names[1:], off) if o],
                                          "bone_ends": {b: "tail" if where.get(b) == 1 else "head" for b in names}})


@functools.lru_cache(maxsize=2)
def _cached(base_obj: str, rig_json: str) -> Character:
    return makehuman_face_character(base_obj, rig_json)


def makehuman_face(directory) -> Character:
    """The face character from ``directory``/base.obj + rig.default.json (cached per path)."""
    d = Path(directory).resolve()
    return _cached(str(d / "base.obj"), str(d / "rig.default.json"))
