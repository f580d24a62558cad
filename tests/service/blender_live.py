"""Drive the Blender add-on ``sketchx_live`` headless (``bpy``), as its own process::

    python tests/service/blender_live.py --addon sketchx_live.zip --glb character.glb \
        --server READY_FILE --frames N --ready FILE --out report.json [--deps DIR]

Installs the zip with ``preferences.addon_install`` and enables it, runs its "Install
dependencies" operator (pyzmq and msgpack into ``--deps``), imports the glTF, connects
(``sketchx_live.connect``) and starts recording, writes ``--ready``, then calls the add-on's
``receive_step(max_frames=1)`` itself (timers do not fire headless) until N stream frames were
applied, recording after each the armature's evaluated bone heads (world, Blender axes). Then
``sketchx_live.bake``, the baked Action's F-curves and the heads at every baked scene frame;
then Disconnect / Connect again (the snapshot's pose). One JSON report on stdout's last line.
"""
import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gltf"))
from blender_load import action_fcurves  # noqa: E402  (the one reader of an Action's F-curves)


def heads(bpy, arm, names):
    bpy.context.view_layer.update()
    return [list(arm.matrix_world @ arm.pose.bones[n].head) for n in names]


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--addon", required=True)
    p.add_argument("--glb", required=True)
    p.add_argument("--server", required=True)
    p.add_argument("--character", default="default")
    p.add_argument("--frames", type=int, required=True)
    p.add_argument("--ready", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--deps", default="")
    p.add_argument("--timeout", type=float, default=60.0)
    p.add_argument("--quiet", default="", help="write this file, then wait for the panel to say the server went quiet")
    args = p.parse_args(argv)

    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_install(filepath=args.addon, overwrite=True)
    bpy.ops.preferences.addon_enable(module="sketchx_live")
    import sketchx_live
    report = {"blender": bpy.app.version_string, "addon": list(sketchx_live.bl_info["version"])}
    t0 = time.monotonic()
    assert "FINISHED" in bpy.ops.sketchx_live.install_dependencies(target=args.deps)
    report["deps"] = sketchx_live.state["status"]
    report["deps_seconds"] = time.monotonic() - t0
    assert "FINISHED" in bpy.ops.import_scene.gltf(filepath=args.glb)
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    settings = bpy.context.scene.sketchx_live
    settings.server, settings.character, settings.armature = args.server, args.character, arm
    assert "FINISHED" in bpy.ops.sketchx_live.connect(), sketchx_live.state["status"]
    report["connected"] = sketchx_live.state["status"]
    report["unassigned"] = sketchx_live.state["unassigned"]
    report["action_after_connect"] = arm.animation_data.action.name if arm.animation_data and arm.animation_data.action else None
    bonemap = sketchx_live.state["map"]
    names = [b for _, b in sorted(bonemap.pairs)]
    report["bones"] = names
    report["unmatched"] = bonemap.unmatched
    scene0 = bpy.context.scene
    scene0.frame_set(scene0.frame_start + 3)         # a frame change: an assigned Action would win
    report["snapshot_heads"] = heads(bpy, arm, names)
    assert "FINISHED" in bpy.ops.sketchx_live.record()
    with open(args.ready, "w") as f:
        f.write("ready\n")

    frames, seqs, times = [], [], []
    link = sketchx_live.state["link"]
    deadline = time.monotonic() + args.timeout
    while len(frames) < args.frames:
        if time.monotonic() > deadline:
            report["error"] = f"only {len(frames)} of {args.frames} frames within {args.timeout} s"
            break
        if sketchx_live.receive_step(max_frames=1) == 0:
            time.sleep(0.001)
            continue
        frames.append(heads(bpy, arm, names))
        seqs.append(link.seq)
        times.append(sketchx_live.state["recording"][-1]["t"])
    report.update(frames=frames, seqs=seqs, times=times, gaps=link.gaps, status=sketchx_live.state["status"])

    scene = bpy.context.scene
    assert "FINISHED" in bpy.ops.sketchx_live.bake()
    action = arm.animation_data.action
    curves = action_fcurves(action)
    report["bake"] = {
        "action": action.name, "fps": scene.render.fps / scene.render.fps_base, "frame_start": scene.frame_start,
        "fcurves": [[c.data_path, c.array_index, len(c.keyframe_points)] for c in curves],
        "key_frames": sorted({round(k.co[0], 6) for c in curves for k in c.keyframe_points}),
    }
    baked = []
    for f in report["bake"]["key_frames"]:
        scene.frame_set(int(f))
        baked.append(heads(bpy, arm, names))
    report["bake"]["heads"] = baked

    # reconnect without restarting: disconnect, connect again, the snapshot's pose is applied
    assert "FINISHED" in bpy.ops.sketchx_live.disconnect()
    arm.animation_data.action = None
    from mathutils import Matrix
    for pb in arm.pose.bones:
        pb.matrix_basis = Matrix.Identity(4)
    report["rest_heads"] = heads(bpy, arm, names)
    assert "FINISHED" in bpy.ops.sketchx_live.connect(), sketchx_live.state["status"]
    report["reconnected"] = sketchx_live.state["status"]
    report["reconnect_heads"] = heads(bpy, arm, names)
    report["reconnect_seq"] = sketchx_live.state["link"].seq
    if args.quiet:
        # the test stops the server now: the panel says so, and the add-on tries to reconnect
        sketchx_live.state["link"].quiet_after = 0.5
        with open(args.quiet, "w") as f:
            f.write("connected\n")
        deadline = time.monotonic() + args.timeout
        while "has said nothing" not in sketchx_live.state["status"] and time.monotonic() < deadline:
            sketchx_live.receive_step()
            time.sleep(0.05)
        report["quiet_status"] = sketchx_live.state["status"]
    bpy.ops.sketchx_live.disconnect()
    with open(args.out, "w") as f:
        json.dump(report, f)
    print(json.dumps({"ok": "error" not in report, "frames": len(frames)}))
    return 0 if "error" not in report else 1


if __name__ == "__main__":
    sys.exit(main())
