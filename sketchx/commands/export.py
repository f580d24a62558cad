"""``sketchx export``: write an animation (or one pose) on a character as a skinned glTF.

::

    sketchx export ANIMATION --character C --out anim.glb [--fps N]
    sketchx export --pose POSE --character C --out pose.glb

The animation's keys are sampled at ``--fps`` (default: the file's own ``fps``), each frame's
pose state is applied to the character (retargeting, so any character with the pose's regions
works) and the joint translations go into the file as one animation channel per joint.
"""
from __future__ import annotations

import sys

from core.errors import CoreError

NAME = "export"
HELP = "write an animation or a pose on a character as a skinned glTF (.glb)"
DESCRIPTION = __doc__.split("\n\n")[0]


def add_arguments(parser) -> None:
    parser.add_argument("animation", nargs="?", metavar="ANIMATION", help="an animation file (sketchx-animation JSON)")
    parser.add_argument("--pose", "-p", metavar="POSE", help="export one pose file instead of an animation")
    parser.add_argument("--character", "-c", default="default", help="character manifest, glTF or 'default'")
    parser.add_argument("--out", "-o", required=True, metavar="OUT.glb", help="the .glb file to write")
    parser.add_argument("--fps", type=float, help="frame rate to sample the animation at (default: the file's)")


def run(args) -> int:
    from characters import load_character
    from sketchx.errors import CliError
    from characters.gltf_export import ExportError, export_animation, export_pose
    from characters.posefile import (check_animation_fits, check_pose_fits, read_animation,
                                  read_pose)
    if (args.animation is None) == (args.pose is None):
        raise CliError("give either an ANIMATION file or --pose POSE (exactly one)")
    if args.fps is not None and not args.fps > 0:
        raise CliError(f"--fps: expected a number > 0, got {args.fps}")
    if not str(args.out).lower().endswith(".glb"):
        raise CliError(f"--out: expected a .glb path, got {args.out!r}")
    source = args.animation or args.pose
    character = load_character(args.character)
    if args.pose:
        pose = read_pose(source)
        check_pose_fits(source, pose.state, character)
    else:
        anim = read_animation(source).animation
        check_animation_fits(source, anim, character)
    try:
        if args.pose:
            export_pose(args.out, character, pose.state)
            what = "1 pose"
        else:
            fps = args.fps or anim.fps
            export_animation(args.out, character, anim, fps)
            frames = len(anim.frame_times(fps))
            what = f"{frames} frames at {fps:g} fps ({anim.duration:g} s, {len(anim.keys)} keys, {anim.interpolation})"
    except (CoreError, ExportError) as e:
        raise CliError(f"{source}: {e}") from None
    print(f"wrote {args.out}: {character.name!r}, {len(character.rig)} joints, {what}", file=sys.stderr)
    return 0
