"""``sketchx export``: any session, animation or pose on a character as a skinned glTF (.glb).

::

    sketchx export SOURCE --character C --out anim.glb [--fps N] [--keys-only] [--drawn-on C0]
    sketchx export --pose POSE --character C --out pose.glb

``SOURCE`` is an animation file (``*.anim.json``), a recording (``.sxrec``), a JSON-lines file of
events, or a tablet capture (evemu, hid-recorder; mapped onto the character's canvas layout).
A session is replayed onto the character (the one replay loop, ``recordings.replay``): when it
set keys (``set_key``) the keys are the animation, sampled at ``--fps`` (default 30, or the
animation file's); otherwise its pose stream is sampled at ``--fps`` (``--keys-only`` refuses
that). Mesh and billboard strokes drawn on another character are retargeted from it through the
pose state (``--drawn-on``, else the character the recording names when it can be loaded), or
refused with the strokes named. The file is built from the character's source glTF when it has
one (materials, textures, UVs, node names kept); see ``docs/poses-and-animation.md``.
``--take NAME`` exports a take a server recorded (``recordings/takes.py``). ARKit's 52
blendshape curves of every frame (``core.blendshapes``) go into the file as morph-target
weights when its mesh has ARKit-named morph targets, else beside it as ``OUT.curves.csv``
(``characters/gltf_curves.py``).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from core.errors import CoreError

from .recording import load
from .replay import add_session_options, add_take_options, drawn_on_character, region_map, session_options, take_file

NAME = "export"
HELP = "write a session, an animation or a pose on a character as a skinned glTF (.glb)"
DESCRIPTION = __doc__.split("\n\n")[0]
DEFAULT_FPS = 30.0


def add_arguments(parser) -> None:
    parser.add_argument("source", nargs="?", metavar="SOURCE",
                        help="an animation file, a recording, a JSON-lines events file, or an evemu / "
                             "hid-recorder tablet capture")
    parser.add_argument("--pose", "-p", metavar="POSE", help="export one pose file instead")
    parser.add_argument("--character", "-c", default="default", help="character manifest, glTF or 'default'")
    parser.add_argument("--out", "-o", required=True, metavar="OUT.glb", help="the .glb file to write")
    parser.add_argument("--fps", type=float,
                        help=f"frame rate to sample at (default: an animation file's, else {DEFAULT_FPS:g})")
    parser.add_argument("--keys-only", action="store_true",
                        help="export the session's keys only; fail when it set none")
    add_session_options(parser)
    add_take_options(parser)


def animation_file(path) -> bool:
    """True when ``path`` holds one JSON object of the animation format (not JSON lines)."""
    from characters.posefile import ANIMATION_FORMAT
    try:
        with open(path, "rb") as f:
            head = f.read(4096).lstrip()
            if not head.startswith(b"{"):
                return False
            doc = json.loads(head + f.read())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("format") == ANIMATION_FORMAT


def run(args) -> int:
    from characters import ExportError, load_character
    from characters.gltf_curves import export_with_curves
    from characters.gltf_build import animation_positions, pose_positions
    from characters.gltf_export import source_gltf
    from characters.posefile import check_animation_fits, fit_pose, read_animation, read_pose
    from recordings.session import play
    from sketchx.errors import CliError
    if args.take:
        if args.source is not None:
            raise CliError("give either a SOURCE or --take NAME, not both")
        args.source = take_file(args)
    if (args.source is None) == (args.pose is None):
        raise CliError("give either a SOURCE (session or animation file) or --pose POSE (exactly one)")
    if args.fps is not None and not args.fps > 0:
        raise CliError(f"--fps: expected a number > 0, got {args.fps}")
    if not str(args.out).lower().endswith(".glb"):
        raise CliError(f"--out: expected a .glb path, got {args.out!r}")
    source = args.source or args.pose
    character = load_character(args.character)
    try:
        if args.pose:
            pose = read_pose(source)
            state = fit_pose(source, pose.state, character, region_map(args))
            positions = pose_positions(character, [state])
            written = export_with_curves(args.out, character, [0.0], positions, node_positions=positions[0],
                                         animation_name="sketchx-pose")
            what = "1 pose"
        elif animation_file(source):
            anim = read_animation(source).animation
            check_animation_fits(source, anim, character)
            fps = args.fps or anim.fps
            times, positions = animation_positions(character, anim, fps)
            written = export_with_curves(args.out, character, times, positions, animation_name="sketchx-animation")
            what = f"{len(anim.frame_times(fps))} frames at {fps:g} fps ({anim.duration:g} s, {len(anim.keys)} keys, {anim.interpolation})"
        else:
            imp = load(source, args.input_format, character, args)
            drawn_on = drawn_on_character(args, imp, character)
            take = play(imp.events, character, drawn_on=drawn_on, options=session_options(args),
                        region_map=region_map(args))
            fps = args.fps or DEFAULT_FPS
            if take.keys:
                anim = take.animation(fps)
                times, positions = animation_positions(character, anim, fps)
                what = f"{len(times)} frames at {fps:g} fps from the session's {len(anim.keys)} keys"
            elif args.keys_only:
                raise CliError(f"{source}: the session set no keys (set_key); drop --keys-only to "
                               "export its pose stream")
            else:
                times, positions = take.sampled(fps, character.rig.rest_positions)
                what = (f"{len(times)} frames at {fps:g} fps sampled from {take.result.poses} poses "
                        f"({times[-1]:.3f} s)")
            if drawn_on is not None:
                what += f", retargeted from {drawn_on.name!r}"
            if take.note:
                print(f"export: note: {take.note}", file=sys.stderr)
            if take.result.rejected:
                what += f"; {take.result.rejected} events rejected by the core"
            written = export_with_curves(args.out, character, times, positions, animation_name=Path(source).stem)
    except (CoreError, ExportError) as e:            # name the source; file errors name their file
        raise CliError(f"{source}: {e}") from None
    kept = f", built from {source_gltf(character).name}" if source_gltf(character) else ""
    print(f"wrote {args.out}: {character.name!r}, {len(character.rig)} joints, {what}{kept}", file=sys.stderr)
    _, driven, csv = written
    if driven:
        print(f"  blendshape curves: {len(driven)} morph targets driven ({', '.join(driven[:6])}"
              f"{', ...' if len(driven) > 6 else ''})", file=sys.stderr)
    else:
        print(f"  blendshape curves: wrote {csv} (ARKit's 52 per frame; the mesh has no ARKit-named "
              "morph targets)", file=sys.stderr)
    return 0
