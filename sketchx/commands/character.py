"""``sketchx character``: check, show and set up characters.

::

    sketchx character check FILE
    sketchx character show FILE [--json]
    sketchx character init MESH [--out DIR] [--joints JOINTS.json] [--name NAME] [--force] [--bones]

``FILE`` is a character manifest (``*.character.json``), a skinned glTF, or ``default``.
``check`` validates and prints a summary (joints, regions, canvases, triangles, bounding box).
``show --json`` prints one JSON object whose field names are a contract for outside tools:
``name``, ``mesh`` {``path`` (the rest mesh as a PLY file, cached), ``triangles``}, ``joints``
[{``name``, ``parent``, ``rest``}], ``regions`` [{``name``, ``joints``, ``displacement``,
``rest_box``, ``deformation_space``}], ``canvases`` [{``name``, ``region``, ``rect``, ``view``}].
``init`` writes a manifest and a setup to edit: with ``--joints`` it proposes regions from the
joints' names and positions; without, it places the default's 29-joint face rig on the mesh
(a head facing +Z). A skinned body gets a face on its head or a refusal naming what was looked
for, and a standing body without a skeleton gets the face rig on its head
(``characters/bodyrig.py``); ``--bones`` proposes regions from all of a skin's bones instead
(a rig that is not a face). See ``docs/setup-walkthrough.md``.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

NAME = "character"
HELP = "check, show or set up a character (manifest, glTF or 'default')"
DESCRIPTION = __doc__.split("\n\n")[0]


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="character_command", metavar="ACTION")
    sub.required = True
    c = sub.add_parser("check", help="validate a character and print a summary")
    c.add_argument("file", metavar="FILE", help="character manifest, skinned glTF or 'default'")
    s = sub.add_parser("show", help="print the character's rig, regions and canvases")
    s.add_argument("file", metavar="FILE", help="character manifest, skinned glTF or 'default'")
    s.add_argument("--json", action="store_true", help="print one JSON object (the documented contract)")
    i = sub.add_parser("init", help="rig a mesh / propose a setup and write files to edit")
    i.add_argument("mesh", metavar="MESH", help="mesh file (OBJ, PLY, GLB, ...)")
    i.add_argument("--out", "-o", default=".", metavar="DIR", help="directory for the manifest and setup")
    i.add_argument("--joints", "-j", metavar="JOINTS.json",
                   help="joints {\"joints\": [{name, parent, position}]}; default: the auto face rig")
    i.add_argument("--name", "-n", help="character name (default: the mesh file's stem)")
    i.add_argument("--force", "-f", action="store_true", help="overwrite existing files")
    i.add_argument("--bones", action="store_true",
                   help="a skinned glTF that is not a face (a rope, a tail): propose regions from all "
                        "its bones instead of finding its face")
    i.add_argument("--metres-per-unit", type=float, default=None, metavar="M",
                   help="length of one mesh unit in metres (glTF: 1 unless given, for a file made at "
                        "another scale; OBJ, PLY, ...: guessed from the mesh's height when not given)")


def run(args) -> int:
    return {"check": _check, "show": _show, "init": _init}[args.character_command](args)


def _load(spec):
    from characters import load_character
    return load_character(spec)


# -- check ------------------------------------------------------------------------------------

def _check(args) -> int:
    c = _load(args.file)
    lo, hi = c.bounds
    roots = [n for n, p in zip(c.rig.joint_names, c.rig.parents) if p < 0]
    in_regions = sum(len(r.joints) for r in c.setup.regions)
    per_vertex = c.weights.getnnz(axis=1)
    files = c.metadata.get("files", {})
    print(f"{c.name}: ok")
    if files.get("manifest"):
        print(f"  manifest   {files['manifest']}")
    if files.get("mesh"):
        print(f"  mesh file  {files['mesh']}")
    if files.get("setup"):
        print(f"  setup file {files['setup']}")
    print(f"  mesh       {len(c.vertices)} vertices, {len(c.faces)} triangles")
    print(f"  units      {c.metres_per_unit:g} m per unit (positions, d and the wire are in these units)")
    print(f"  bounds     [{lo[0]:.4g}, {lo[1]:.4g}, {lo[2]:.4g}] .. [{hi[0]:.4g}, {hi[1]:.4g}, {hi[2]:.4g}]"
          f"  (size {hi[0] - lo[0]:.4g} x {hi[1] - lo[1]:.4g} x {hi[2] - lo[2]:.4g})")
    print(f"  joints     {len(c.rig)} (roots: {', '.join(roots)}; {in_regions} in regions)")
    print(f"  weights    {per_vertex.mean():.2f} joints per vertex on average, at most {per_vertex.max()}")
    print(f"  setup      {c.setup.name}")
    print(f"  regions    {len(c.setup.regions)}" + ("" if not c.setup.regions else ": " + ", ".join(
        f"{r.name}({len(r.joints)})" for r in c.setup.regions)))
    print(f"  canvases   {len(c.setup.canvases)}" + ("" if not c.setup.canvases else ": " + ", ".join(
        c.name for c in c.setup.canvases)))
    return 0


# -- show -------------------------------------------------------------------------------------

def cache_dir() -> Path:
    """Where derived files (rest meshes for ``show``) go: ``$SKETCHX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/sketchx`` or ``~/.cache/sketchx``; the OS temp dir if that is not writable."""
    env = os.environ.get("SKETCHX_CACHE_DIR")
    if env:
        candidates = [Path(env)]
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        candidates = [Path(xdg) / "sketchx" if xdg else Path.home() / ".cache" / "sketchx"]
    candidates.append(Path(tempfile.gettempdir()) / "sketchx-cache")
    for d in candidates:
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    raise OSError("no writable cache directory (set SKETCHX_CACHE_DIR)")


def rest_mesh_file(character) -> Path:
    """A PLY of the character's rest mesh (vertices in order), named by its content hash so the
    same mesh always gives the same path; written once (temporary file, then rename)."""
    from files.atomic import write_all
    from characters.format import write_ply

    h = hashlib.sha256()
    h.update(np.ascontiguousarray(character.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(character.faces, dtype="<i8").tobytes())
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in character.name)
    path = cache_dir() / f"{safe}-{h.hexdigest()[:16]}.ply"
    if not path.exists():
        write_all([(path, lambda p: write_ply(p, character.vertices, character.faces))], sync=False)
    return path


def describe(character) -> dict:
    """The ``show --json`` object (see the module docstring; extra fields are additions)."""
    from core.mapping import deformation_space, rest_box

    c = character
    rest = c.rig.rest_positions
    regions = []
    for r in c.setup.regions:
        box = rest_box(rest[c.region_joint_indices(r.name)])
        b = deformation_space(box, r.displacement)
        regions.append({"name": r.name, "joints": list(r.joints),
                        "displacement": [float(x) for x in r.displacement],
                        "rest_box": box.tolist(), "deformation_space": b.tolist()})
    return {
        "name": c.name,
        "mesh": {"path": str(rest_mesh_file(c)), "triangles": int(len(c.faces)),
                 "vertices": int(len(c.vertices)), "bounds": c.bounds.tolist()},
        "joints": [{"name": n, "parent": None if p < 0 else c.rig.joint_names[p],
                    "rest": [float(x) for x in rest[k]]}
                   for k, (n, p) in enumerate(zip(c.rig.joint_names, c.rig.parents))],
        "regions": regions,
        "canvases": [{"name": cv.name, "region": cv.region, "rect": list(cv.rect),
                      "view": [float(x) for x in cv.view], "up": [float(x) for x in cv.up]}
                     for cv in c.setup.canvases],
        "setup": c.setup.name,
        "metres_per_unit": c.metres_per_unit,
        "rig_hash": c.rig_hash(),
        "setup_hash": c.setup_hash(),
    }


def _show(args) -> int:
    d = describe(_load(args.file))
    if args.json:
        print(json.dumps(d))
        return 0
    print(f"{d['name']}  mesh {d['mesh']['path']} ({d['mesh']['triangles']} triangles)")
    print("joints:")
    for j in d["joints"]:
        x, y, z = j["rest"]
        print(f"  {j['name']:<24} parent {str(j['parent']):<16} rest {x:10.4g} {y:10.4g} {z:10.4g}")
    print("regions:")
    for r in d["regions"]:
        disp = ", ".join(f"{x:.4g}" for x in r["displacement"])
        print(f"  {r['name']:<16} d [{disp}]  joints {' '.join(r['joints'])}")
    print("canvases:")
    for cv in d["canvases"]:
        print(f"  {cv['name']:<16} region {cv['region']:<16} rect {cv['rect']} view {cv['view']}")
    return 0


# -- init -------------------------------------------------------------------------------------

def _is_makehuman_rig(doc: dict) -> bool:
    """A MakeHuman rig JSON: {bone: {"head": {...}, "tail": {...}}, ...} (no "joints"/"rig")."""
    return bool(doc) and "joints" not in doc and "rig" not in doc and all(
        isinstance(b, dict) and "head" in b and "tail" in b for b in doc.values())


def _units(mesh, vertices, given):
    """``(metres per unit, how it was decided)`` for ``character init``."""
    from characters.format import GLTF_SUFFIXES, guess_metres_per_unit
    from sketchx.errors import CliError
    if given is not None and not given > 0:
        raise CliError(f"--metres-per-unit: expected a number > 0, got {given}")
    if given is not None:
        if mesh.suffix.lower() in GLTF_SUFFIXES and given != 1.0:
            return float(given), "given: the file's units are not the metres glTF 2.0 says"
        return float(given), "given"
    if mesh.suffix.lower() in GLTF_SUFFIXES:
        return 1.0, "glTF: metres"
    mpu, why = guess_metres_per_unit(vertices)
    return mpu, f"guessed: {why}; give --metres-per-unit to set it"


def _own_skin(mesh):
    """The skin of a skinned glTF ``mesh`` (:class:`characters.gltf_import.GltfSkin`), else None."""
    from characters import CharacterFileError
    from characters.gltf_import import read_gltf_skin
    if mesh.suffix.lower() not in (".glb", ".gltf"):
        return None
    try:
        return read_gltf_skin(mesh)
    except CharacterFileError as e:
        if e.field == "skins":          # no skinned mesh: rig it like any other mesh
            return None
        raise


def _init(args) -> int:
    from files.atomic import write_all
    from characters.autorig import JAW_RADIUS, auto_face_rig, propose_setup
    from characters.bodyrig import face_on_body_mesh, is_standing_body
    from core.regionnames import canonical_setup
    from characters.format import (CHARACTER_FORMAT, VERSION, _read_rig, dumps,
                                           read_json, rig_to_dict, save_character, setup_to_dict)
    from characters.makehuman import makehuman_face_character
    from characters.mesh_import import read_mesh
    from sketchx.errors import CliError

    mesh = Path(args.mesh)
    out = Path(args.out)
    name = args.name or mesh.stem
    built = rig_doc = None
    try:
        vertices, faces = read_mesh(mesh)
        mpu, units = _units(mesh, vertices, args.metres_per_unit)     # the whole mesh's height
        skin = None if args.joints else _own_skin(mesh)
        body_weights = None
        if skin is not None and args.bones:
            from core.character import Rig
            rig = Rig(skin.joint_names, skin.parents, skin.rest_world)
            setup = propose_setup(rig.joint_names, rig.parents, rig.rest_positions, name=f"{name}-setup")
            vertices, faces = skin.vertices, skin.faces
            rig_doc, weights = {"from": "skin"}, {"from": "skin"}
            how = f"the file's own skin kept ({len(rig)} joints, its weights); regions proposed from its bones"
        elif skin is not None:
            from characters.bodyrig import face_on_skin, face_to_dict
            body = face_on_skin(skin, name, "the body")     # a face on the body, or RigError
            rig, setup = body.rig, body.setup
            vertices, faces = skin.vertices, skin.faces
            rig_doc, weights = {"from": "skin"}, {"from": "skin"}
            if body.added:
                rig_doc["face"] = face_to_dict(body)
                weights = {"path": f"{name}.weights.npz"}
                body_weights = body.weights
            how = body.how
        elif args.joints:
            doc = read_json(args.joints)
            if _is_makehuman_rig(doc):
                name = args.name or "makehuman-face"
                built = makehuman_face_character(mesh, args.joints, name)
                rig, setup = built.rig, built.setup
                vertices, faces = built.vertices, built.faces
                how = (f"the MakeHuman face bones of {args.joints} (head above the neck, "
                       f"{len(rig)} joints)")
            else:
                spec, field = (doc["rig"], "rig") if isinstance(doc.get("rig"), dict) else (doc, "")
                rig = _read_rig(args.joints, spec, field=field)
                setup = canonical_setup(propose_setup(rig.joint_names, rig.parents, rig.rest_positions,
                                                      name=f"{name}-setup"))
                weights = "auto"
                how = f"regions proposed from the {len(rig)} joints in {args.joints}"
        elif is_standing_body(vertices):
            built = face_on_body_mesh(vertices, faces, name, "the body")
            rig, setup = built.rig, built.setup
            how = (f"a standing body: the default's 29-joint face rig placed on its head (the top "
                   f"seventh, {built.metadata['head_vertices']} vertices), the rest of the body on 'head'")
        else:
            c = auto_face_rig(vertices, faces, name)
            rig, setup = c.rig, c.setup
            weights = {"auto": {"radii": {"jaw": JAW_RADIUS * c.metadata["face_box"]["height"]}}}
            how = "the default's 29-joint face rig placed by auto_face_rig"
    except ValueError as e:
        raise CliError(f"{mesh}: {e}") from None
    if built is not None:
        import dataclasses
        built = dataclasses.replace(built, metres_per_unit=mpu)
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / f"{name}.character.json"
    setup_path = out / f"{setup.name}.setup.json"
    for p in (manifest, setup_path):
        if p.exists() and not args.force:
            raise CliError(f"{p} exists (use --force to overwrite)")
    if built is not None:
        # the cut head mesh and its weights are new data: written beside the manifest
        save_character(built, manifest)
    else:
        extra = []
        if body_weights is not None:                # the body's weights with the face's split in
            from characters.format import _write_npz
            wpath = out / weights["path"]
            if wpath.exists() and not args.force:
                raise CliError(f"{wpath} exists (use --force to overwrite)")
            extra = [(wpath, lambda p: _write_npz(p, body_weights, rig.joint_names))]
        doc = {"format": CHARACTER_FORMAT, "version": VERSION, "name": name,
               "mesh": {"path": os.path.relpath(os.path.abspath(mesh), os.path.abspath(out))},
               "metres_per_unit": mpu,
               "rig": rig_doc or rig_to_dict(rig), "weights": weights, "setup": setup_path.name}
        write_all(extra + [(setup_path, lambda p: p.write_text(dumps(setup_to_dict(setup)) + "\n", encoding="utf-8")),
                   (manifest, lambda p: p.write_text(dumps(doc) + "\n", encoding="utf-8"))])
    print(f"{name}: {len(vertices)} vertices, {len(faces)} triangles; {how}")
    print(f"  units      {mpu:g} m per unit ({units})")
    print(f"  wrote {manifest}")
    print(f"  wrote {setup_path}")
    for r in setup.regions:
        print(f"  region {r.name:<16} {' '.join(r.joints)}")
    print(f"next: edit {setup_path.name} (region joints, order, displacement, canvas rects), then run")
    print(f"  sketchx character check {manifest}")
    return 0
