"""``sketchx bridge``: the posing stream into other tools (``docs/integrations.md``).

- ``sketchx bridge vmc --server ENDPOINT_OR_READY_FILE --target HOST:PORT``: VMC over OSC/UDP
  (``service/bridges/vmc.py``): VSeeFace, Unity (EVMC4U), Warudo, the Godot example.
- ``sketchx bridge godot-rig --character C --out rig.json``: the Godot example's rig file.
- ``sketchx bridge blender-addon --out sketchx_live.zip``: the installable Blender add-on.
"""
from __future__ import annotations

import signal
import time

NAME = "bridge"
HELP = "stream poses into other tools: VMC/OSC (Unity, VSeeFace, Godot); build the Blender add-on"


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="bridge", metavar="BRIDGE")
    sub.required = True
    v = sub.add_parser("vmc", help="send a character's poses as VMC (OSC over UDP)",
                       description="Subscribe to a posing server and send each pose as VMC "
                       "/VMC/Ext/Bone/Pos messages (Unity axes: left-handed, Y up) to HOST:PORT.")
    v.add_argument("--server", default="tcp://127.0.0.1:5570", metavar="ENDPOINT_OR_READY_FILE",
                   help="the server's base endpoint, or the ready file 'sketchx serve --ready-file' wrote")
    v.add_argument("--target", default="127.0.0.1:39539", metavar="HOST:PORT",
                   help="where the VMC receiver listens (default 127.0.0.1:39539, the VMC default)")
    v.add_argument("--character", "-c", default="default", help="which character (default 'default')")
    v.add_argument("--rename", action="append", default=[], metavar="JOINT=BONE",
                   help="send JOINT under the receiver's bone name BONE (repeatable)")
    v.add_argument("--count", type=int, default=None, help="stop after this many pose frames")
    v.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    v.add_argument("--no-blend", action="store_true",
                   help="send no /VMC/Ext/Blend/Val + Apply (ARKit's 52 curves of each pose)")
    v.add_argument("--ready-file", metavar="FILE",
                   help="write one JSON line here once subscribed (the snapshot's pose is sent)")
    v.add_argument("--timeout", type=float, default=2.0, help="snapshot request timeout, seconds")
    g = sub.add_parser("godot-rig", help="write the rig file the Godot example's Skeleton is built from",
                       description="Write a character's rig (joint names, parents, rest transforms "
                       "relative to the parent) as the JSON service/bridges/godot/ reads.")
    g.add_argument("--character", "-c", default="default", help="a character file or 'default'")
    g.add_argument("--out", default="rig.json", help="the JSON to write (default rig.json)")
    b = sub.add_parser("blender-addon", help="build the Blender add-on's installable zip",
                       description="Write the Blender add-on (sketchx_live) as a zip to install "
                       "with Edit > Preferences > Add-ons > Install.")
    b.add_argument("--out", default="sketchx_live.zip", help="the zip to write (default sketchx_live.zip)")


def run(args) -> int:
    return {"vmc": _vmc, "godot-rig": _godot_rig, "blender-addon": _blender_addon}[args.bridge](args)


def _vmc(args) -> int:
    import json

    from service.bridges.vmc import BridgeError, VmcBridge, parse_target
    from service.client import Client, ServiceError, endpoints_of
    from sketchx.cli import CliError
    try:
        eps = endpoints_of(args.server)
        target = parse_target(args.target)
        rename = dict(_pair(r) for r in args.rename)
    except ValueError as e:          # --rename (EndpointError and BridgeError: the CLI prints them)
        raise CliError(str(e)) from None
    stop = []
    old = {s: signal.signal(s, lambda *a: stop.append(1)) for s in (signal.SIGINT, signal.SIGTERM)}
    client = Client(eps, timeout=args.timeout)
    try:
        try:
            bridge = VmcBridge(client, args.character, target, rename, blend=not args.no_blend)
        except (TimeoutError, ServiceError) as e:
            raise CliError(f"snapshot of {args.character!r} from {eps.commands}: {e}") from None
        except BridgeError as e:
            raise CliError(str(e)) from None
        line = json.dumps({"ready": True, "character": args.character, "target": f"{target[0]}:{target[1]}",
                           "joints": len(bridge.encoder.names)})
        print(line, flush=True)
        if args.ready_file:
            with open(args.ready_file, "w") as f:
                f.write(line + "\n")
        start = time.monotonic()
        while not stop:
            if args.duration is not None and time.monotonic() - start >= args.duration:
                break
            if args.count is not None and bridge.frames - 1 >= args.count and (  # the snapshot's is frame 0
                    args.no_blend or bridge.blend_frames >= args.count):   # and each pose's curves
                break
            bridge.step(timeout=0.2)
        print(json.dumps({"frames": bridge.frames, "blend_frames": bridge.blend_frames,
                          "datagrams": bridge.datagrams, "gaps": bridge.sub.gaps}),
              flush=True)
        bridge.close()
    except TimeoutError as e:
        raise CliError(str(e)) from None
    finally:
        client.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def _pair(text: str) -> tuple:
    joint, sep, bone = text.partition("=")
    if not sep or not joint or not bone:
        raise ValueError(f"--rename {text!r}: expected JOINT=BONE")
    return joint, bone


def _godot_rig(args) -> int:
    from characters import CharacterFileError, load_character
    from service.bridges.godot_rig import write_godot_rig
    from sketchx.cli import CliError
    try:
        character = load_character(args.character)
    except CharacterFileError as e:
        raise CliError(str(e)) from None
    path = write_godot_rig(args.out, character)
    print(f"wrote {path}")
    return 0


def _blender_addon(args) -> int:
    from service.bridges.blender.package import build_zip
    path = build_zip(args.out)
    print(f"wrote {path}")
    return 0
