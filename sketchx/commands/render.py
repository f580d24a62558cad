"""``sketchx render``: a picture (PNG) of any character in any pose.

::

    sketchx render CHARACTER [--pose P | --recording R [--at T]] --out PNG
                   [--view front|side|three-quarter] [--size N] [--joints]
    sketchx render --docs [--out DIR] [--assets DIR]

``CHARACTER`` is a character file or ``default``. Without ``--pose`` / ``--recording`` the
character is drawn at rest. ``--pose`` applies a pose file (retargeting onto the character);
``--recording`` replays a session (a recording, JSON lines, a tablet capture; drawn on another
character: retargeted as ``sketchx export`` does) and draws its pose at ``--at T`` seconds from
its first event (default: its last pose). ``--docs`` redraws the documentation's pictures into
the checkout's ``docs/images`` (or ``--out DIR``) — only when asked.
"""
from __future__ import annotations

import sys
from pathlib import Path

from .recording import load
from .replay import add_session_options, add_take_options, drawn_on_character, region_map, session_options, take_file

NAME = "render"
HELP = "draw a character in a pose (PNG), or redraw the documentation's pictures (--docs)"
DESCRIPTION = __doc__.split("\n\n")[0]
DOCS_IMAGES = Path(__file__).resolve().parents[2] / "docs" / "images"


def add_arguments(p) -> None:
    from characters.render import VIEWS
    p.add_argument("character", nargs="?", metavar="CHARACTER", help="character file or 'default'")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--pose", "-p", metavar="POSE", help="a pose file to apply")
    what.add_argument("--recording", "-r", metavar="REC",
                      help="a session to replay (recording, JSON lines, evemu / hid-recorder capture)")
    what.add_argument("--docs", action="store_true", help="redraw the documentation's pictures")
    p.add_argument("--at", type=float, default=None, metavar="T",
                   help="with --recording: seconds from the first event (default: the last pose)")
    p.add_argument("--out", "-o", metavar="PNG", help="the PNG to write (with --docs: the folder)")
    p.add_argument("--view", choices=sorted(VIEWS), default="front", help="camera view (default front)")
    p.add_argument("--size", type=int, default=512, metavar="N", help="width and height in pixels (default 512)")
    p.add_argument("--joints", action="store_true", help="draw the joints as dots (the root in blue)")
    p.add_argument("--assets", metavar="DIR",
                   help="with --docs: the shared test assets (Lee Perry-Smith, MakeHuman pictures)")
    add_session_options(p)
    add_take_options(p)


def run(args) -> int:
    from characters import load_character
    from characters.render import render_character, render_docs_images
    from sketchx.errors import CliError
    if not 16 <= args.size <= 4096:
        raise CliError(f"--size: expected 16..4096 pixels, got {args.size}")
    if args.docs:
        out = Path(args.out) if args.out else DOCS_IMAGES
        for path in render_docs_images(out, (args.size, args.size), assets=args.assets):
            print(path)
        return 0
    if args.character is None:
        raise CliError("give a CHARACTER (a character file or 'default'), or --docs")
    if not args.out or not str(args.out).lower().endswith(".png"):
        raise CliError(f"--out: expected a .png path, got {args.out!r}")
    if args.take:
        if args.recording or args.pose:
            raise CliError("give --take NAME or --recording / --pose, not both")
        args.recording = take_file(args)
    if args.at is not None and args.recording is None:
        raise CliError("--at needs --recording")
    character = load_character(args.character)
    positions = rotations = None
    what = "at rest"
    if args.pose:
        from .pose import apply_pose_file
        positions = apply_pose_file(args.pose, character)
        what = f"in pose {args.pose}"
    elif args.recording:
        from recordings.session import play
        imp = load(args.recording, args.input_format, character, args)
        take = play(imp.events, character, drawn_on=drawn_on_character(args, imp, character),
                    options=session_options(args), region_map=region_map(args))
        if take.note:
            print(f"render: note: {take.note}", file=sys.stderr)
        last = float(take.times.max() - take.start) if len(take.times) else 0.0
        at = last if args.at is None else args.at
        if not at >= 0:
            raise CliError(f"--at: expected a time >= 0, got {args.at}")
        positions = take.positions_at([at], character.rig.rest_positions)[0]
        from core.hinge import hinge_rotations       # as the export turns them: from the positions
        turned = hinge_rotations(character, positions[None])
        rotations = None if turned is None else turned[0]
        what = f"at {at:.3f} s of {args.recording} ({take.result.poses} poses, {last:.3f} s)"
    colours = None
    if args.character == "default":                  # the built-in head has its own paint
        from characters.default_head.paint import paint
        colours = paint(character.vertices)
    path = render_character(character, args.out, positions=positions, rotations=rotations, view=args.view,
                            size=args.size, joints=args.joints, colours=colours)
    print(f"wrote {path}: {character.name!r} {what}, {args.view} view, {args.size} px", file=sys.stderr)
    return 0
