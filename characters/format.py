"""The character format (``docs/character-format.md``): one reader and one writer, side by side.

Two JSON files, both versioned:

- the **manifest** (``*.character.json``, ``"format": "sketchx-character"``) names the mesh file,
  the rig (inline joints, or ``{"from": "skin"}`` of a glTF mesh), the skin weights (the glTF
  skin, a ``.npz`` sidecar, inline triples, or ``"auto"``) and the setup file;
- the **setup** (``*.setup.json``, ``"format": "sketchx-setup"``): regions (ordered joints,
  displacement d), canvases (layout rect, view, up) and an optional layout description.
  Characters sharing a rig share one setup file.

Every problem is a :class:`~characters.CharacterFileError` naming the file, the field
(``regions[2].joints[1]``) and the problem. :func:`save_character` writes every file to a
temporary name first and renames them into place last, so a failure leaves nothing half-written.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import scipy.sparse

from core.character import Canvas, Character, Hinge, Region, Rig, Setup, WEIGHT_TOLERANCE
from core import fields
from core.errors import CharacterError

from .errors import CharacterFileError
from files.atomic import write_all
from .jsonfile import read_json_object

CHARACTER_FORMAT = "sketchx-character"
SETUP_FORMAT = "sketchx-setup"
VERSION = 1


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------

def read_json(path) -> dict:
    """Parse a JSON object from ``path``; syntax errors name line and column."""
    return read_json_object(path, CharacterFileError)


def _check_header(path, doc: dict, fmt: str) -> None:
    got = doc.get("format")
    if got != fmt:
        hint = ""
        if got == SETUP_FORMAT:
            hint = " (this is a setup file; give the character manifest that names it)"
        raise CharacterFileError(path, f"expected {fmt!r}, got {got!r}{hint}", "format")
    v = doc.get("version")
    if not isinstance(v, int) or isinstance(v, bool):
        raise CharacterFileError(path, f"expected an integer, got {v!r}", "version")
    if v > VERSION or v < 1:
        raise CharacterFileError(path, f"version {v} is not supported (this sketchx reads {VERSION})", "version")


# Fields are checked with the project's one set of validators (core/fields.py).
def _error(path):
    return lambda field, problem: CharacterFileError(path, problem, field)


def _vec(path, value, field, n=3, nonneg=False) -> np.ndarray:
    return np.asarray(fields.vector(value, field, n, nonnegative=nonneg, error=_error(path)), dtype=np.float64)


def _str(path, value, field) -> str:
    return fields.text(value, field, error=_error(path))


def _list(path, value, field) -> list:
    if not isinstance(value, list):
        raise CharacterFileError(path, f"expected a list, got {type(value).__name__}", field)
    return value


def load_setup_file(path, joint_names=None) -> tuple:
    """Read a setup file.

    Parameters
    ----------
    path : setup file
    joint_names : rig joint names; when given, every region joint must be one of them

    Returns
    -------
    (Setup, layout) -- ``layout`` is the file's optional ``layout`` object (a dict, maybe empty)
    """
    path = Path(path)
    doc = read_json(path)
    _check_header(path, doc, SETUP_FORMAT)
    name = _str(path, doc.get("name", path.name.split(".")[0]), "name")
    known = None if joint_names is None else set(joint_names)
    regions, owner = [], {}
    for k, r in enumerate(_list(path, doc.get("regions"), "regions")):
        f = f"regions[{k}]"
        if not isinstance(r, dict):
            raise CharacterFileError(path, "expected an object", f)
        rname = _str(path, r.get("name"), f + ".name")
        if any(x.name == rname for x in regions):
            raise CharacterFileError(path, f"duplicate region name {rname!r}", f + ".name")
        joints = _list(path, r.get("joints"), f + ".joints")
        if not joints:
            raise CharacterFileError(path, f"region {rname!r} is empty (no joints)", f + ".joints")
        for i, j in enumerate(joints):
            jf = f"{f}.joints[{i}]"
            _str(path, j, jf)
            if known is not None and j not in known:
                raise CharacterFileError(path, f"unknown joint {j!r} in region {rname!r} "
                                         f"(the rig has {len(known)} joints)", jf)
            if j in owner:
                raise CharacterFileError(path, f"joint {j!r} is in two regions "
                                         f"({owner[j]!r} and {rname!r})", jf)
            owner[j] = rname
        if "displacement" not in r:
            raise CharacterFileError(path, "missing (3 numbers >= 0: the default d)", f + ".displacement")
        d = _vec(path, r["displacement"], f + ".displacement", nonneg=True)
        ends = r.get("ends", False)
        if not isinstance(ends, bool) or (ends and len(joints) != 2):
            raise CharacterFileError(path, f"expected true only for a region of two joints, got {ends!r:.20} "
                                     f"with {len(joints)}", f + ".ends")
        regions.append(Region(rname, tuple(joints), d, ends))
    rnames = {r.name for r in regions}
    canvases = []
    for k, c in enumerate(_list(path, doc.get("canvases", []), "canvases")):
        f = f"canvases[{k}]"
        if not isinstance(c, dict):
            raise CharacterFileError(path, "expected an object", f)
        cname = _str(path, c.get("name", c.get("region")), f + ".name")
        if "region" not in c:
            raise CharacterFileError(path, f"canvas {cname!r} has no region", f + ".region")
        region = _str(path, c["region"], f + ".region")
        if region not in rnames:
            raise CharacterFileError(path, f"canvas {cname!r} names region {region!r}, which the setup "
                                     f"does not define", f + ".region")
        rect = _vec(path, c.get("rect"), f + ".rect", n=4)
        if rect[2] <= rect[0] or rect[3] <= rect[1]:
            raise CharacterFileError(path, f"expected [x0, y0, x1, y1] with x1 > x0 and y1 > y0, got "
                                     f"{rect.tolist()}", f + ".rect")
        view = _vec(path, c.get("view", [0, 0, -1]), f + ".view")
        up = _vec(path, c.get("up", [0, 1, 0]), f + ".up")
        try:
            canvases.append(Canvas(cname, region, tuple(rect), view, up))
        except CharacterError as e:
            raise CharacterFileError(path, str(e), f) from None
    hinges = []
    for k, h in enumerate(_list(path, doc.get("hinges", []), "hinges")):
        f = f"hinges[{k}]"
        if not isinstance(h, dict):
            raise CharacterFileError(path, "expected an object", f)
        joint = _str(path, h.get("joint"), f + ".joint")
        if joint not in owner:
            raise CharacterFileError(path, f"joint {joint!r} is in no region (a hinge turns a region joint)",
                                     f + ".joint")
        pivot = _vec(path, h.get("pivot"), f + ".pivot")
        axis = _vec(path, h.get("axis"), f + ".axis")
        limits = _vec(path, h.get("limits", [-180.0, 180.0]), f + ".limits", n=2)
        if not (-180.0 <= limits[0] <= 0.0 <= limits[1] <= 180.0):
            raise CharacterFileError(path, f"expected [lo, hi] degrees with -180 <= lo <= 0 <= hi <= 180, "
                                     f"got {limits.tolist()}", f + ".limits")
        carries = _list(path, h.get("carries", []), f + ".carries")
        for i, j in enumerate(carries):
            _str(path, j, f"{f}.carries[{i}]")
            if known is not None and j not in known:
                raise CharacterFileError(path, f"unknown joint {j!r}", f"{f}.carries[{i}]")
        follows = _list(path, h.get("follows", []), f + ".follows")
        for i, j in enumerate(follows):
            _str(path, j, f"{f}.follows[{i}]")
            if known is not None and j not in known:
                raise CharacterFileError(path, f"unknown joint {j!r}", f"{f}.follows[{i}]")
        follow = h.get("follow", 0.0)
        if isinstance(follow, bool) or not isinstance(follow, (int, float)) or not 0.0 <= follow <= 1.0:
            raise CharacterFileError(path, f"expected a number in [0, 1] (the share of the turn), got {follow!r}",
                                     f + ".follow")
        try:
            hinges.append(Hinge(joint, pivot, axis, tuple(np.radians(limits)), tuple(carries),
                                tuple(follows), float(follow)))
        except CharacterError as e:
            raise CharacterFileError(path, str(e), f) from None
    layout = doc.get("layout", {})
    if not isinstance(layout, dict):
        raise CharacterFileError(path, "expected an object", "layout")
    try:
        return Setup(name, tuple(regions), tuple(canvases), tuple(hinges)), layout
    except CharacterError as e:
        raise CharacterFileError(path, str(e)) from None


def _read_rig(path, spec, field="rig") -> Rig:
    pre = f"{field}." if field else ""
    joints = _list(path, spec.get("joints"), pre + "joints")
    if not joints:
        raise CharacterFileError(path, "the rig has no joints", pre + "joints")
    names, parent_names, rest = [], [], []
    for k, j in enumerate(joints):
        f = f"{pre}joints[{k}]"
        if not isinstance(j, dict):
            raise CharacterFileError(path, "expected an object", f)
        names.append(_str(path, j.get("name"), f + ".name"))
        p = j.get("parent")
        parent_names.append(None if p is None else _str(path, p, f + ".parent"))
        m = np.eye(4)
        if "matrix" in j:
            rows = _list(path, j["matrix"], f + ".matrix")
            if len(rows) != 4:
                raise CharacterFileError(path, "expected 4 rows of 4 numbers", f + ".matrix")
            m = np.stack([_vec(path, r, f"{f}.matrix[{i}]", n=4) for i, r in enumerate(rows)])
        elif "position" in j:
            m[:3, 3] = _vec(path, j["position"], f + ".position")
        else:
            raise CharacterFileError(path, "a joint needs 'position' [x, y, z] or 'matrix' (4x4 rows)", f)
        rest.append(m)
    index = {}
    for k, n in enumerate(names):
        if n in index:
            raise CharacterFileError(path, f"duplicate joint name {n!r}", f"{pre}joints[{k}].name")
        index[n] = k
    parents = []
    for k, p in enumerate(parent_names):
        if p is not None and p not in index:
            raise CharacterFileError(path, f"unknown parent joint {p!r}", f"{pre}joints[{k}].parent")
        parents.append(-1 if p is None else index[p])
    try:
        return Rig(tuple(names), np.asarray(parents), np.stack(rest))
    except CharacterError as e:
        raise CharacterFileError(path, str(e), field or "joints") from None


def _check_rows(path, w, field) -> scipy.sparse.csr_matrix:
    w = scipy.sparse.csr_matrix(w, dtype=np.float64)
    if w.nnz and (not np.all(np.isfinite(w.data)) or w.data.min() < 0):
        raise CharacterFileError(path, "negative or non-finite weight", field)
    sums = np.asarray(w.sum(axis=1)).reshape(-1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > WEIGHT_TOLERANCE)
    if len(bad):
        raise CharacterFileError(path, f"weights of {len(bad)} vertices don't sum to 1 "
                                 f"(first: vertex {int(bad[0])}, sum {sums[bad[0]]:.6f})", field)
    return w


def read_weights_npz(path, joint_names, n_vertices) -> scipy.sparse.csr_matrix:
    """Read a ``.npz`` weights sidecar (``data``, ``indices``, ``indptr``, ``shape``, ``joints``)."""
    path = Path(path)
    if not path.is_file():
        raise CharacterFileError(path, "weights file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("data", "indices", "indptr", "shape", "joints") if k not in z]
            if missing:
                raise CharacterFileError(path, f"missing arrays {missing}")
            joints = [str(x) for x in z["joints"]]
            w = scipy.sparse.csr_matrix((z["data"], z["indices"], z["indptr"]), shape=tuple(z["shape"]))
    except CharacterFileError:
        raise
    except (OSError, ValueError) as e:
        raise CharacterFileError(path, f"not a readable weights .npz ({e})") from None
    if joints != list(joint_names):
        raise CharacterFileError(path, f"joint names/order differ from the rig's (file: {joints[:4]}..., "
                                 f"rig: {list(joint_names)[:4]}...)", "joints")
    if w.shape != (n_vertices, len(joint_names)):
        raise CharacterFileError(path, f"expected shape ({n_vertices}, {len(joint_names)}), got {w.shape}", "shape")
    return _check_rows(path, w, "data")


def _read_weights(path, spec, rig: Rig, vertices, faces, skin_weights):
    base = Path(path).parent
    if spec == "auto" or (isinstance(spec, dict) and "auto" in spec):
        opts = {} if spec == "auto" else spec["auto"]
        if not isinstance(opts, dict):
            raise CharacterFileError(path, "expected an object of options", "weights.auto")
        allowed = {"radius_scale", "radii", "cutoff", "method", "handle_scale"}
        extra = sorted(set(opts) - allowed)
        if extra:
            raise CharacterFileError(path, f"unknown options {extra} (allowed: {sorted(allowed)})", "weights.auto")
        from .autoweights import METHODS
        if opts.get("method", METHODS[0]) not in METHODS:
            raise CharacterFileError(path, f"unknown method {opts['method']!r} (one of {list(METHODS)})",
                                     "weights.auto.method")
        for k, v in opts.get("radii", {}).items():
            if k not in rig.joint_names:
                raise CharacterFileError(path, f"unknown joint {k!r}", f"weights.auto.radii.{k}")
        from .mesh_import import rig_mesh
        return rig_mesh(vertices, faces, rig, **opts)
    if not isinstance(spec, dict):
        raise CharacterFileError(path, f"expected \"auto\" or an object, got {spec!r}", "weights")
    if spec.get("from") == "skin":
        if skin_weights is None:
            raise CharacterFileError(path, "weights from the skin need \"rig\": {\"from\": \"skin\"}", "weights")
        return skin_weights
    if "path" in spec:
        return read_weights_npz(base / _str(path, spec["path"], "weights.path"), rig.joint_names, len(vertices))
    if "inline" in spec:
        t = spec["inline"]
        if not isinstance(t, dict):
            raise CharacterFileError(path, "expected {\"vertex\": [...], \"joint\": [...], \"weight\": [...]}",
                                     "weights.inline")
        cols = [_list(path, t.get(k), f"weights.inline.{k}") for k in ("vertex", "joint", "weight")]
        if len({len(c) for c in cols}) != 1:
            raise CharacterFileError(path, "vertex, joint and weight lists differ in length", "weights.inline")
        try:
            rows = np.asarray(cols[0], dtype=np.int64)
            vals = np.asarray(cols[2], dtype=np.float64)
        except (TypeError, ValueError):
            raise CharacterFileError(path, "vertex must be integers, weight numbers", "weights.inline") from None
        if rows.size and (rows.min() < 0 or rows.max() >= len(vertices)):
            raise CharacterFileError(path, "vertex index out of range", "weights.inline.vertex")
        try:
            jcol = np.asarray([rig.index(str(j)) for j in cols[1]], dtype=np.int64)
        except CharacterError as e:
            raise CharacterFileError(path, str(e), "weights.inline.joint") from None
        w = scipy.sparse.csr_matrix((vals, (rows, jcol)), shape=(len(vertices), len(rig)))
        return _check_rows(path, w, "weights.inline")
    raise CharacterFileError(path, "expected \"auto\", {\"auto\": {...}}, {\"from\": \"skin\"}, "
                             "{\"path\": \"x.npz\"} or {\"inline\": {...}}", "weights")


def load_character_file(path) -> Character:
    """Load a character from a manifest (``*.json``) or a skinned glTF (``.glb``/``.gltf``).

    A bare glTF gets its skin's rig and weights and an empty setup (no regions).
    """
    path = Path(path)
    if path.suffix.lower() in (".glb", ".gltf"):
        from .gltf_import import read_gltf_skin
        s = read_gltf_skin(path)
        rig = Rig(s.joint_names, s.parents, s.rest_world)
        return _character(path, path.stem, s.vertices, s.faces, rig, s.weights, Setup(path.stem, ()),
                          {"files": {"mesh": os.path.abspath(path)}, "rig_from": "skin"})
    doc = read_json(path)
    _check_header(path, doc, CHARACTER_FORMAT)
    base = path.parent
    name = _str(path, doc.get("name", path.name.split(".")[0]), "name")
    mesh = doc.get("mesh")
    if isinstance(mesh, str):
        mesh = {"path": mesh}
    if not isinstance(mesh, dict):
        raise CharacterFileError(path, "expected {\"path\": \"mesh file\"} or a path string", "mesh")
    mesh_path = base / _str(path, mesh.get("path"), "mesh.path")
    if not mesh_path.is_file():
        raise CharacterFileError(path, f"mesh file not found: {str(mesh_path)!r}", "mesh.path")
    rig_spec = doc.get("rig")
    if not isinstance(rig_spec, dict):
        raise CharacterFileError(path, "expected {\"joints\": [...]} or {\"from\": \"skin\"}", "rig")
    skin_weights = None
    if rig_spec.get("from") == "skin":
        from .gltf_import import read_gltf_skin
        skin = rig_spec.get("skin")
        if skin is not None and (not isinstance(skin, int) or isinstance(skin, bool)):
            raise CharacterFileError(path, f"expected a skin index, got {skin!r}", "rig.skin")
        s = read_gltf_skin(mesh_path, skin=skin)
        vertices, faces, skin_weights = s.vertices, s.faces, s.weights
        rig = Rig(s.joint_names, s.parents, s.rest_world)
        if "face" in rig_spec:             # a face added to a body's skin (characters/bodyrig.py)
            from .bodyrig import add_face_joints
            rig = add_face_joints(path, rig, rig_spec["face"])
    elif "from" in rig_spec:
        raise CharacterFileError(path, f"unknown rig source {rig_spec['from']!r} (only \"skin\")", "rig.from")
    else:
        from .mesh_import import read_mesh
        vertices, faces = read_mesh(mesh_path)
        rig = _read_rig(path, rig_spec)
    if "weights" not in doc:
        raise CharacterFileError(path, "missing (\"auto\", {\"from\": \"skin\"}, {\"path\": ...})", "weights")
    weights = _read_weights(path, doc["weights"], rig, vertices, faces, skin_weights)
    setup_path = base / _str(path, doc.get("setup"), "setup")
    setup, layout = load_setup_file(setup_path, rig.joint_names)
    meta = doc.get("metadata", {})
    if not isinstance(meta, dict):
        raise CharacterFileError(path, "expected an object", "metadata")
    meta = dict(meta)
    # absolute but not resolved: a symlinked asset folder stays the path the user gave
    meta["files"] = {"manifest": os.path.abspath(path), "mesh": os.path.abspath(mesh_path),
                     "setup": os.path.abspath(setup_path)}
    if skin_weights is not None:
        meta["rig_from"] = "skin"          # the glTF export keeps the source's skin joints
        if rig_spec.get("skin") is not None:
            meta["skin"] = rig_spec["skin"]
        if len(rig) > len(s.joint_names):   # the export adds these as nodes under the head
            meta["added_joints"] = list(rig.joint_names[len(s.joint_names):])
    if layout:
        meta["layout"] = layout
    return _character(path, name, vertices, faces, rig, weights, setup, meta,
                      _metres_per_unit(path, doc, mesh_path))


GLTF_SUFFIXES = (".glb", ".gltf")


def _metres_per_unit(path, doc: dict, mesh_path) -> float:
    """The manifest's ``metres_per_unit``, 1 when left out (glTF meshes are in metres, glTF 2.0:
    "the units for all linear distances are meters"; a file made at another scale -- the Lee
    Perry-Smith scan is about 8.5 units tall -- says so here: ``character init --metres-per-unit``).
    A glTF character is exported in its file's own units (its document is kept)."""
    value = doc.get("metres_per_unit", 1.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise CharacterFileError(path, f"expected a number > 0 (metres per mesh unit), got {value!r}",
                                 "metres_per_unit")
    return float(value)


def guess_metres_per_unit(vertices) -> tuple:
    """``(metres per unit, why)`` for a mesh whose file does not say its units: the power of ten
    that makes the mesh's height nearest to 1 m (between a head, 0.25 m, and a body, 1.8 m)."""
    v = np.asarray(vertices, dtype=np.float64)
    height = float(np.ptp(v[:, 1])) if len(v) else 0.0
    if not height > 0:
        return 1.0, "a flat mesh: assumed metres"
    k = int(np.round(-np.log10(height)))
    mpu = 10.0 ** k
    return mpu, f"the mesh is {height:.4g} units tall: {height * mpu:.3g} m at {mpu:g} m per unit"


def _character(path, name, vertices, faces, rig, weights, setup, meta, metres_per_unit=1.0) -> Character:
    try:
        return Character(name, vertices, faces, rig, weights, setup, meta, metres_per_unit)
    except CharacterError as e:
        raise CharacterFileError(path, str(e)) from None


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------

def setup_to_dict(setup: Setup, layout: dict | None = None) -> dict:
    """The setup file's JSON object."""
    doc = {"format": SETUP_FORMAT, "version": VERSION, "name": setup.name,
           "regions": [{"name": r.name, "joints": list(r.joints),
                        "displacement": [float(x) for x in r.displacement],
                        **({"ends": True} if r.ends else {})} for r in setup.regions],
           "canvases": [{"name": c.name, "region": c.region, "rect": [float(x) for x in c.rect],
                         "view": [float(x) for x in c.view], "up": [float(x) for x in c.up]}
                        for c in setup.canvases]}
    if setup.hinges:
        doc["hinges"] = [{"joint": h.joint, "pivot": [float(x) for x in h.pivot],
                          "axis": [float(x) for x in h.axis],
                          "limits": [float(x) for x in np.degrees(h.limits)],
                          "carries": list(h.carries),
                          **({"follows": list(h.follows), "follow": h.follow} if h.follows else {})}
                         for h in setup.hinges]
    if layout:
        doc["layout"] = layout
    return doc


def rig_to_dict(rig: Rig) -> dict:
    """The manifest's inline ``rig`` object (``position`` when a joint has no rotation/scale)."""
    joints = []
    for k, name in enumerate(rig.joint_names):
        m = rig.rest_world[k]
        j = {"name": name, "parent": None if rig.parents[k] < 0 else rig.joint_names[rig.parents[k]]}
        if np.allclose(m[:3, :3], np.eye(3), atol=1e-12) and np.allclose(m[3], [0, 0, 0, 1]):
            j["position"] = [float(x) for x in m[:3, 3]]
        else:
            j["matrix"] = [[float(x) for x in row] for row in m]
        joints.append(j)
    return {"joints": joints}


def write_ply(path, vertices, faces) -> None:
    """Binary little-endian PLY: float64 x, y, z; uchar count + int32 indices per face."""
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.asarray(faces, dtype="<i4")
    header = ("ply\nformat binary_little_endian 1.0\ncomment sketch-express rest mesh\n"
              f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    rec = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"], rec["i"] = 3, f
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(v.tobytes())
        fh.write(rec.tobytes())


def dumps(obj, indent: int = 0) -> str:
    """JSON with 2-space indentation, lists of numbers/strings kept on one line (readable
    vectors and joint lists)."""
    pad, inner = "  " * indent, "  " * (indent + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {dumps(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, (list, tuple)):
        if all(not isinstance(x, (dict, list, tuple)) for x in obj):
            return "[" + ", ".join(json.dumps(x) for x in obj) + "]"
        if all(isinstance(x, (list, tuple)) and all(not isinstance(y, (dict, list, tuple)) for y in x)
               for x in obj) and len(obj) <= 4:
            return "[" + ", ".join(dumps(x) for x in obj) + "]"
        return "[\n" + ",\n".join(inner + dumps(x, indent + 1) for x in obj) + "\n" + pad + "]"
    return json.dumps(obj)


def _json_bytes(doc: dict) -> bytes:
    return (dumps(doc) + "\n").encode("utf-8")


def _jsonable(meta: dict) -> dict:
    out = {}
    for k, v in meta.items():
        if k in ("files", "layout", "rig_from", "skin", "added_joints"):
            continue
        try:
            json.dumps(v)
        except (TypeError, ValueError):
            continue
        out[k] = v
    return out


def save_character(character: Character, target, *, layout: dict | None = None) -> Path:
    """Write a character as manifest + setup + mesh (PLY) + weights (``.npz``).

    Parameters
    ----------
    character : Character
    target : a directory (files named after the character) or the manifest path (``*.json``)
    layout : setup layout description (default: the one the character was loaded with)

    Returns
    -------
    Path of the manifest. Every file is written to a temporary name in the target directory,
    then all are renamed into place (the manifest last); on an error the temporaries are removed.
    """
    target = Path(target)
    if target.suffix.lower() == ".json":
        directory, manifest = target.parent, target
        stem = target.name[:-len(".character.json")] if target.name.endswith(".character.json") else target.stem
    else:
        directory, stem = target, character.name
        manifest = directory / f"{stem}.character.json"
    directory.mkdir(parents=True, exist_ok=True)
    mesh_name, weights_name = f"{stem}.ply", f"{stem}.weights.npz"
    setup_name = f"{character.setup.name}.setup.json"
    if layout is None:
        layout = character.metadata.get("layout")
    doc = {"format": CHARACTER_FORMAT, "version": VERSION, "name": character.name,
           "mesh": {"path": mesh_name}, "metres_per_unit": character.metres_per_unit,
           "rig": rig_to_dict(character.rig), "weights": {"path": weights_name}, "setup": setup_name}
    meta = _jsonable(character.metadata)
    if meta:
        doc["metadata"] = meta
    w = scipy.sparse.csr_matrix(character.weights)
    writers = [
        (directory / mesh_name, lambda p: write_ply(p, character.vertices, character.faces)),
        (directory / weights_name, lambda p: _write_npz(p, w, character.rig.joint_names)),
        (directory / setup_name, lambda p: p.write_bytes(_json_bytes(setup_to_dict(character.setup, layout)))),
        (manifest, lambda p: p.write_bytes(_json_bytes(doc))),
    ]
    write_all(writers)
    return manifest


def _write_npz(path, w: scipy.sparse.csr_matrix, joint_names) -> None:
    with open(path, "wb") as fh:
        np.savez_compressed(fh, data=w.data, indices=w.indices, indptr=w.indptr,
                            shape=np.asarray(w.shape), joints=np.asarray(joint_names, dtype=str))
