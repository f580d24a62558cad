"""``sketchx pose``: apply a pose file to a character, or mirror it left/right.

::

    sketchx pose apply POSE [--character C] [--out POSITIONS.json] [--json]
    sketchx pose mirror POSE --out MIRRORED.pose.json [--region brow_l ...] [--character C]
    sketchx pose list [--library DIR] [--json]

``apply`` maps the pose's edit points into the character's deformation spaces (the character
need not be the one the pose was made on: retargeting) and prints the joint world positions,
one ``name x y z`` line per joint, or writes them as JSON (``sketchx-positions``) with ``--out``.
``mirror`` copies each ``--region``'s pose, mirrored, onto its twin (``brow_l`` -> ``brow_r``);
without ``--region`` the whole pose is mirrored. ``--character`` supplies the twin regions'
joint counts and canvases (otherwise the names' side tokens are swapped). ``list`` shows a pose
library (``sketchx serve --library``; default: the user's, ``$XDG_DATA_HOME/sketchx/library``):
its poses and the keys kept per character.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from core.errors import CoreError

NAME = "pose"
HELP = "apply a pose file to a character, or mirror a region's pose onto its twin"
DESCRIPTION = __doc__.split("\n\n")[0]
POSITIONS_FORMAT = "sketchx-positions"


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="pose_command", metavar="ACTION")
    sub.required = True
    a = sub.add_parser("apply", help="apply POSE to a character and print the joint positions")
    a.add_argument("pose", metavar="POSE", help="a pose file (sketchx-pose JSON)")
    a.add_argument("--character", "-c", default="default", help="character manifest, glTF or 'default'")
    a.add_argument("--out", "-o", metavar="POSITIONS.json", help="write the joint positions here as JSON")
    a.add_argument("--json", action="store_true", help="print the positions as JSON instead of a table")
    m = sub.add_parser("mirror", help="mirror a region's pose onto its left/right twin")
    m.add_argument("pose", metavar="POSE", help="a pose file (sketchx-pose JSON)")
    m.add_argument("--region", "-r", action="append", metavar="REGION",
                   help="region to mirror onto its twin (repeatable); default: mirror the whole pose")
    m.add_argument("--character", "-c", help="character whose setup names the twins' canvases")
    m.add_argument("--out", "-o", required=True, metavar="OUT.pose.json", help="where to write the result")
    ls = sub.add_parser("list", help="list the poses and keys of a pose library")
    ls.add_argument("--library", "-l", metavar="DIR",
                    help="the library folder (default: $XDG_DATA_HOME/sketchx/library)")
    ls.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    return {"apply": _apply, "mirror": _mirror, "list": _list}[args.pose_command](args)


def _load(spec):
    from characters import load_character
    return load_character(spec)


def _read(path):
    from characters.posefile import read_pose
    return read_pose(path)


def apply_pose_file(path, character):
    """(J, 3) joint world positions of the pose file ``path`` applied to ``character``."""
    from core.posing import PosingSession
    from sketchx.errors import CliError
    from characters.posefile import fit_pose
    pose = _read(path)
    if pose.setup_hash and pose.setup_hash != character.setup_hash():
        print(f"note: {path} was made on setup {pose.setup!r}; retargeting onto {character.name!r} "
              "by region names (and the alias table)", file=sys.stderr)
    state = fit_pose(path, pose.state, character)
    try:
        return PosingSession(character).load_state(state).positions
    except CoreError as e:
        raise CliError(f"{path}: {e}") from None


def positions_document(character, positions, source=None) -> dict:
    """The ``sketchx-positions`` JSON object: every joint's world position after a pose."""
    rig = character.rig
    doc = {"format": POSITIONS_FORMAT, "version": 1, "character": character.name}
    if source is not None:
        doc["pose"] = str(source)
    doc["joints"] = [{"name": n, "parent": (rig.joint_names[p] if p >= 0 else None),
                      "position": [float(x) for x in positions[j]]}
                     for j, (n, p) in enumerate(zip(rig.joint_names, rig.parents))]
    return doc


def _apply(args) -> int:
    character = _load(args.character)
    positions = apply_pose_file(args.pose, character)
    doc = positions_document(character, positions, args.pose)
    if args.out:
        from files.atomic import write_bytes_atomic
        write_bytes_atomic(Path(args.out), (json.dumps(doc, indent=1) + "\n").encode())
        print(f"wrote {args.out}: {len(doc['joints'])} joints of {character.name!r}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc))
    elif not args.out:
        width = max(len(n) for n in character.rig.joint_names)
        for j in doc["joints"]:
            x, y, z = j["position"]
            print(f"{j['name']:<{width}}  {x: .9f} {y: .9f} {z: .9f}")
    return 0


def _mirror(args) -> int:
    from characters.posefile import write_pose
    from core.poses import mirror_region, mirror_state
    pose = _read(args.pose)
    character = _load(args.character) if args.character else None
    setup = character.setup if character is not None else None
    if args.region:
        state = pose.state
        for region in args.region:
            state = mirror_region(state, region, setup, field=str(args.pose))
    else:
        state = mirror_state(pose.state, setup)
    write_pose(args.out, state, character=character)
    done = ", ".join(args.region) if args.region else "every region"
    print(f"wrote {args.out}: mirrored {done} ({len(state['regions'])} regions set)", file=sys.stderr)
    return 0


def _list(args) -> int:
    from characters.library import default_library, open_library
    library = open_library(args.library or default_library())
    poses = library.poses()
    keys = {name: library.keys(name) for name in library.key_files()}
    if args.json:
        print(json.dumps({"library": str(library.folder),
                          "poses": [{"name": p.name, "file": str(p.path), "regions": sorted(p.state["regions"]),
                                     "setup": p.setup, "character": p.character} for p in poses],
                          "keys": {c: sorted(k) for c, k in keys.items()},
                          "problems": library.problems}))
        return 0
    print(f"library {library.folder}" + ("" if library.folder.is_dir() else " (empty: not created yet)"))
    print(f"poses ({len(poses)}):")
    for p in poses:
        made = f"made on {p.character!r}" if p.character else "made on ?"
        print(f"  {p.name:<24} {len(p.state['regions']):>2} regions  {made}, setup {p.setup!r}")
    print(f"keys ({sum(len(k) for k in keys.values())}):")
    for c, k in keys.items():
        print(f"  {c:<24} {len(k):>2} keys at " + ", ".join(f"{t:g}" for t in sorted(k)) + " s")
    for problem in library.problems:
        print(f"  skipped {problem}", file=sys.stderr)
    return 0
