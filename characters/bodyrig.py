"""Faces on body rigs: find a body's head and face, rig the face onto it, or refuse.

A studio's characters are full bodies with a face on them. ``sketchx character init`` calls
:func:`face_on_skin` for a skinned glTF and :func:`face_on_body_mesh` for a mesh without a
skeleton; either returns a character whose regions are a **face**, or raises
:class:`~characters.errors.RigError` naming what was looked for and why it was not found.

Finding the head (:func:`find_head_joint`), in this order:

1. a joint whose name has the word ``head`` (not ``headtop``, ``head_end``, ``head_nub``):
   Mixamo ``mixamorig:Head``, MakeHuman / Rigify / ARKit-style ``head`` / ``Head``, VRM
   ``J_Bip_C_Head``, Character Creator ``CC_Base_Head``, ``b_Head_05``; the one with the most
   vertices is taken;
2. else the last joint of a neck chain (a joint named ``neck`` none of whose children is):
   a skeleton whose head hangs on its top neck joint (CesiumMan's ``Skeleton_neck_joint_2``).

Face bones already in the skin (:func:`face_joints`): joints under the head whose names say a
face part (:data:`FACE_WORDS`: jaw, chin, brow, lid, lip, mouth, cheek, nose, and MakeHuman's
muscle names oris, levator, risorius, orbicularis, oculi). With at least :data:`MIN_FACE_BONES`
of them the regions are proposed from those bones only (region names through the alias table,
:mod:`core.regionnames`), the skin kept as it is.

Otherwise the head's face is auto-rigged (:func:`characters.autorig.auto_face_rig`, geodesic
weights: body heads are often low-poly) on the **head part**: the vertices whose largest weight
is the head joint's or a joint under it. The face must be a human one
(:func:`check_human_face`): a nose on the head's midline (an egg-shaped head with a painted
face has none) and a face at least :data:`MIN_FACE_TO_HEAD` of the head part's height (a
muzzle is not). The 28 face joints join the skin as children of the head joint. Every body
joint and every weight on a vertex outside the head part are kept exactly; on the head part the
head joint's share of each vertex is split between it and the face joints by the face's
automatic weights (the other joints' shares stay).

A mesh without a skeleton (:func:`face_on_body_mesh`) that is a standing body (taller than
:data:`BODY_ASPECT` times its depth) has its head as the top :data:`BODY_HEAD_FRACTION` of its
height; the face is rigged there and every other vertex hangs on the root joint ``head``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from core.character import Character, Rig

from .errors import RigError

#: Words that name a head joint, and words that say a joint only marks the head's end.
HEAD_WORDS = ("head",)
NOT_HEAD_WORDS = ("top", "end", "nub", "tip", "site", "headtop", "front", "ctrl")
NECK_WORDS = ("neck",)
#: Words that name a face bone (a region can be made of it).
FACE_WORDS = ("jaw", "chin", "brow", "eyebrow", "lid", "eyelid", "lip", "lips", "mouth", "cheek",
              "nose", "nostril", "oris", "levator", "risorius", "orbicularis", "oculi", "smile")
#: The conventions searched, as the refusal names them.
CONVENTIONS = ("Mixamo mixamorig:Head / mixamorig:Neck", "MakeHuman head / neck01 / jaw / oris* / levator*",
               "Rigify head / DEF-jaw / DEF-lip.* / DEF-brow.* / DEF-lid.*",
               "ARKit-style Head / Neck / Jaw", "VRM J_Bip_C_Head / J_Bip_C_Neck")
#: Face bones needed to propose regions from them instead of auto-rigging the face.
MIN_FACE_BONES = 4
#: A human face's front box (twice nose-to-chin) is about 0.6 of the head's height; below
#: this fraction the "face" found is a snout or a muzzle.
MIN_FACE_TO_HEAD = 0.35
#: The nose tip must lie within this fraction of the head's half width of its midline.
MAX_NOSE_OFF_MIDLINE = 0.15
#: A standing body: the top seventh of its height holds the head down to the chin (adults are
#: 7.5 to 8 heads tall; a seventh keeps the chin with a margin), and a
#: body is taller than this many times its depth.
BODY_HEAD_FRACTION = 1.0 / 7.0
BODY_ASPECT = 3.0


def name_words(name: str) -> list:
    """Lower-case words of a joint name, digits dropped: ``mixamorig:LeftEye`` -> ``['mixamorig',
    'left', 'eye']``, ``b_Head_05`` -> ``['b', 'head']``, ``DEF-lip.T.L`` -> ``['def', 'lip', 't', 'l']``."""
    s = re.sub(r"([a-z0-9])([A-Z])", r"\1_\2", name)
    return [w for w in (p.lower().rstrip("0123456789") for p in re.split(r"[^A-Za-z0-9]+", s)) if w]


def _children(parents) -> list:
    out = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            out[p].append(j)
    return out


def _under(parents, top: int) -> np.ndarray:
    """(J,) bool: ``top`` and every joint below it."""
    kids, mask, stack = _children(parents), np.zeros(len(parents), bool), [top]
    while stack:
        j = stack.pop()
        mask[j] = True
        stack.extend(kids[j])
    return mask


@dataclass(frozen=True)
class Head:
    """The head joint found on a body: its index, name and how it was found."""

    index: int
    name: str
    how: str


def find_head_joint(names, parents, weights) -> Head | None:
    """The body's head joint (see the module docstring), or None."""
    parents = np.asarray(parents)
    dominant = np.bincount(np.asarray(scipy.sparse.csr_matrix(weights).argmax(axis=1)).ravel(),
                           minlength=len(names))
    words = [name_words(n) for n in names]
    named = [j for j, w in enumerate(words)
             if any(h in w for h in HEAD_WORDS) and not any(x in w for x in NOT_HEAD_WORDS)]
    if named:
        j = max(named, key=lambda k: (dominant[k], -k))
        return Head(j, names[j], f"the joint named {names[j]!r}")
    kids = _children(parents)
    necks = [j for j, w in enumerate(words) if any(n in w for n in NECK_WORDS)
             and not any(any(n in words[c] for n in NECK_WORDS) for c in kids[j]) and dominant[j] > 0]
    if necks:
        j = max(necks, key=lambda k: (dominant[k], -k))
        return Head(j, names[j], f"the top of the neck chain, {names[j]!r}")
    return None


def face_joints(names, parents, head: int) -> list:
    """Indices of the joints under ``head`` whose names say a face part."""
    under = _under(np.asarray(parents), head)
    return [j for j, n in enumerate(names)
            if under[j] and j != head and any(f in name_words(n) for f in FACE_WORDS)]


def head_part(weights, parents, head: int) -> np.ndarray:
    """(V,) bool: the vertices whose largest weight is the head joint's or one under it."""
    dominant = np.asarray(scipy.sparse.csr_matrix(weights).argmax(axis=1)).ravel()
    return _under(np.asarray(parents), head)[dominant]


def submesh(vertices, faces, keep) -> tuple:
    """``(vertices (K, 3), faces (G, 3), index (K,))``: the triangles whose three vertices are
    kept, and the kept vertices' indices in the whole mesh."""
    keep = np.asarray(keep, bool)
    index = np.flatnonzero(keep)
    remap = np.full(len(keep), -1, dtype=np.int64)
    remap[index] = np.arange(len(index))
    tri = np.asarray(faces)[keep[np.asarray(faces)].all(axis=1)]
    return np.asarray(vertices)[index], remap[tri], index


def check_human_face(box, vertices, what: str) -> None:
    """Refuse (RigError) a face box that is not a human face on the head part ``vertices``."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    mid, half = (lo[0] + hi[0]) / 2, max((hi[0] - lo[0]) / 2, 1e-12)
    off = abs(box.nose_tip[0] - mid) / half
    if off > MAX_NOSE_OFF_MIDLINE:
        raise RigError(
            f"{what}: no nose on the head's midline (the frontmost point seen from +Z is "
            f"{off:.0%} of the half width off it; a human face's nose is within "
            f"{MAX_NOSE_OFF_MIDLINE:.0%}): the face is not modelled in the mesh (painted on?), so "
            "there is nothing for face joints to move; give the face joints with --joints")
    ratio = box.height / max(hi[1] - lo[1], 1e-12)
    if ratio < MIN_FACE_TO_HEAD:
        raise RigError(
            f"{what}: the face found is {ratio:.0%} of the head's height (a human face is about "
            f"60%, at least {MIN_FACE_TO_HEAD:.0%}): a muzzle or snout, not a face the face rig fits; "
            "give the face joints with --joints")


def _refuse_no_head(names, what) -> RigError:
    shown = ", ".join(names[:12]) + (f" … ({len(names)} joints)" if len(names) > 12 else "")
    return RigError(
        f"{what}: no head found on this body: no joint is named 'head' (looked for "
        f"{'; '.join(CONVENTIONS)}) and none ends a neck chain; its joints are {shown}. "
        "Give the face joints with --joints, or rename the head joint; a rig that is not a face "
        "(a rope, a tail): --bones proposes regions from all its bones")


@dataclass(frozen=True)
class BodyFace:
    """What :func:`face_on_skin` found: the head, the face bones already there (proposal) or
    the face joints added (auto-rigged), and the extended rig and weights."""

    head: Head
    rig: Rig
    weights: scipy.sparse.csr_matrix
    setup: object
    added: tuple            # names of the joints added to the skin (empty: the skin's own)
    how: str


def face_on_skin(skin, name: str, what: str) -> BodyFace:
    """A face for a skinned body (:class:`characters.gltf_import.GltfSkin`), or RigError."""
    from .autorig import auto_face_rig, propose_setup
    names, parents = list(skin.joint_names), np.asarray(skin.parents)
    rig = Rig(tuple(names), parents, skin.rest_world)
    head = find_head_joint(names, parents, skin.weights)
    if head is None:
        raise _refuse_no_head(names, what)
    bones = face_joints(names, parents, head.index)
    if len(bones) >= MIN_FACE_BONES:
        from core.regionnames import canonical_setup
        # every face bone gets a region (none is a root of the proposal)
        setup = propose_setup([names[j] for j in bones], np.zeros(len(bones), np.int64),
                              rig.rest_positions[bones], name=f"{name}-setup")
        setup = canonical_setup(setup)
        return BodyFace(head, rig, skin.weights, setup, (),
                        f"the {len(bones)} face bones under {head.name!r} kept; regions proposed from them")
    part = head_part(skin.weights, parents, head.index)
    v, f, index = submesh(skin.vertices, skin.faces, part)
    if len(f) < 20:
        raise RigError(f"{what}: the head ({head.how}) carries {len(f)} triangles: too few to find a face on")
    face = auto_face_rig(v, f, name, method="geodesic")
    from .autorig import FaceBox
    check_human_face(FaceBox(**face.metadata["face_box"]), v, f"{what} (head: {head.how})")
    added = tuple(face.rig.joint_names[1:])
    clash = sorted(set(added) & set(names))
    if clash:
        raise RigError(f"{what}: the body already has joints named {clash}; rename them to add a face")
    world = np.concatenate([skin.rest_world, face.rig.rest_world[1:]])
    full = Rig(tuple(names) + added, np.concatenate([parents, np.full(len(added), head.index)]), world)
    weights = split_head_weights(skin.weights, index, face.weights, head.index, len(added))
    return BodyFace(head, full, weights, face.setup, added,
                    f"the face rigged on the head ({head.how}; {len(v)} vertices), {len(added)} face "
                    f"joints added under it; the {len(names)} body joints and their weights kept")


def split_head_weights(weights, index, face_weights, head: int, added: int) -> scipy.sparse.csr_matrix:
    """(V, J + added) weights: ``weights`` (V, J) with, on the head part's vertices ``index``
    (K,), the head joint's share split by ``face_weights`` (K, 1 + added) (column 0: the face's
    root, which is the head joint)."""
    w = scipy.sparse.csr_matrix(weights, dtype=np.float64)
    V, J = w.shape
    head_share = np.asarray(w[index, head].todense()).reshape(-1)
    fw = scipy.sparse.csr_matrix(face_weights).tocoo()
    rows = index[fw.row]
    cols = np.where(fw.col == 0, head, J + fw.col - 1)
    vals = fw.data * head_share[fw.row]
    base = w.tocoo()
    drop = np.isin(base.row, index) & (base.col == head)
    out = scipy.sparse.csr_matrix(
        (np.concatenate([base.data[~drop], vals]),
         (np.concatenate([base.row[~drop], rows]), np.concatenate([base.col[~drop], cols]))),
        shape=(V, J + added))
    out.sum_duplicates()
    out.eliminate_zeros()
    return out


def is_standing_body(vertices) -> bool:
    """True for a mesh taller than :data:`BODY_ASPECT` times its depth (Y up, facing +Z)."""
    size = np.ptp(np.asarray(vertices), axis=0)
    return bool(size[1] > BODY_ASPECT * size[2])


def face_on_body_mesh(vertices, faces, name: str, what: str) -> Character:
    """A standing body without a skeleton: the face rigged on its head (the top
    :data:`BODY_HEAD_FRACTION`), every other vertex on the root joint (see the module docstring)."""
    from .autorig import FaceBox, auto_face_rig
    v = np.asarray(vertices, dtype=np.float64)
    top = v[:, 1].max()
    part = v[:, 1] >= top - BODY_HEAD_FRACTION * np.ptp(v[:, 1])
    hv, hf, index = submesh(v, faces, part)
    if len(hf) < 20:
        raise RigError(f"{what}: the top {BODY_HEAD_FRACTION:.3g} of this body has {len(hf)} triangles: no head to rig")
    face = auto_face_rig(hv, hf, name)
    check_human_face(FaceBox(**face.metadata["face_box"]), hv, f"{what} (head: the top "
                     f"{BODY_HEAD_FRACTION:.3g} of the body)")
    fw = scipy.sparse.csr_matrix(face.weights).tocoo()
    rest = np.setdiff1d(np.arange(len(v)), index)
    w = scipy.sparse.csr_matrix(
        (np.concatenate([fw.data, np.ones(len(rest))]),
         (np.concatenate([index[fw.row], rest]), np.concatenate([fw.col, np.zeros(len(rest), np.int64)]))),
        shape=(len(v), len(face.rig)))
    meta = dict(face.metadata, rigged_by="face_on_body_mesh", head_vertices=int(len(index)))
    return Character(name, v, np.asarray(faces, dtype=np.int64), face.rig, w, face.setup, meta)


# --------------------------------------------------------------------------------------------
# the manifest's record of a face added to a skin: "rig": {"from": "skin", "face": {...}}
# --------------------------------------------------------------------------------------------

def face_to_dict(body: BodyFace) -> dict:
    """The manifest's ``rig.face`` object: the head joint and the added joints' rest positions."""
    J = len(body.rig) - len(body.added)
    return {"head": body.head.name,
            "joints": [{"name": n, "position": [float(x) for x in body.rig.rest_world[J + k, :3, 3]]}
                       for k, n in enumerate(body.added)]}


def add_face_joints(path, rig: Rig, spec) -> Rig:
    """``rig`` (a skin's) with the joints of a manifest's ``rig.face`` added under its head
    joint (CharacterFileError naming the field when it is wrong)."""
    from .errors import CharacterFileError
    if not isinstance(spec, dict) or not isinstance(spec.get("joints"), list):
        raise CharacterFileError(path, "expected {\"head\": joint, \"joints\": [{name, position}]}", "rig.face")
    head = spec.get("head")
    if head not in rig.joint_names:
        raise CharacterFileError(path, f"head joint {head!r} is not a joint of the skin", "rig.face.head")
    names, world = [], []
    for k, j in enumerate(spec["joints"]):
        f = f"rig.face.joints[{k}]"
        try:
            name, pos = str(j["name"]), np.asarray(j["position"], dtype=np.float64)
        except (TypeError, KeyError, ValueError):
            raise CharacterFileError(path, "expected {\"name\": str, \"position\": [x, y, z]}", f) from None
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise CharacterFileError(path, "expected 3 finite numbers", f + ".position")
        if name in rig.joint_names or name in names:
            raise CharacterFileError(path, f"duplicate joint name {name!r}", f + ".name")
        m = np.eye(4)
        m[:3, 3] = pos
        names.append(name)
        world.append(m)
    if not names:
        return rig
    h = rig.index(head)
    return Rig(tuple(rig.joint_names) + tuple(names),
               np.concatenate([rig.parents, np.full(len(names), h)]),
               np.concatenate([rig.rest_world, np.stack(world)]))
