"""Import a .glb into Blender (``bpy``, Blender as a Python module) and print what Blender made of it.

Run it as its own process (bpy's state is process-global and its import is slow)::

    python tests/gltf/blender_load.py FILE.glb [--vertices-out OUT.npz]

The scene is reset with ``read_factory_settings(use_empty=True)``, the file is imported with
the glTF importer's default options (what an artist gets from File > Import > glTF 2.0), the
scene is moved to the last frame of the first action and one JSON object is printed on stdout:

``blender``            Blender's version string
``armatures``          armature objects; ``bones``, ``bone_names``: the first armature's bones
``meshes``             mesh objects in the scene's collections other than the importer's own
                       ``glTF_not_exported`` (which holds its bone display shape)
``skinned_meshes``     mesh objects with an Armature modifier pointing at the first armature
``vertex_groups``      vertex group names of the first skinned mesh
``actions``            action count; ``action``: the first action's name;
``fcurves``            its F-curves as ``[[data_path, array_index, keyframe count], ...]``
``fps``, ``frame_range``  the scene's frame rate and the action's frame range
``last_frame``         the frame evaluated (the action's last frame, sub-frame included)
``bone_heads``         ``{bone: [x, y, z]}``: evaluated world-space heads at ``last_frame``
                       (armature ``matrix_world`` @ pose bone ``matrix``), Blender's Z-up axes

With ``--vertices-out``, an ``.npz`` with ``rest`` (the mesh's own vertex coordinates, world
space) and ``posed`` (the evaluated, skinned mesh at ``last_frame``, world space) is written.
Exits 1 (message on stderr) when the import fails.
"""
import argparse
import json
import sys


def action_fcurves(action):
    """The F-curves of an action: slotted actions (Blender >= 4.4) and legacy ones."""
    if getattr(action, "layers", None) and len(action.layers):
        curves = []
        for layer in action.layers:
            for strip in layer.strips:
                for slot in action.slots:
                    bag = strip.channelbag(slot)
                    if bag is not None:
                        curves.extend(bag.fcurves)
        return curves
    return list(getattr(action, "fcurves", ()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("file")
    parser.add_argument("--vertices-out")
    args = parser.parse_args(argv)

    import bpy
    import numpy as np

    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        result = bpy.ops.import_scene.gltf(filepath=args.file)
    except RuntimeError as e:
        print(f"glTF import of {args.file} failed: {e}", file=sys.stderr)
        return 1
    if "FINISHED" not in result:
        print(f"glTF import of {args.file} did not finish: {sorted(result)}", file=sys.stderr)
        return 1

    scene = bpy.context.scene
    hidden = bpy.data.collections.get("glTF_not_exported")
    in_scene = [o for o in scene.objects if hidden is None or o.name not in hidden.all_objects]
    armatures = [o for o in in_scene if o.type == "ARMATURE"]
    meshes = [o for o in in_scene if o.type == "MESH"]
    arm = armatures[0] if armatures else None
    skinned = [o for o in meshes
               if arm is not None and any(m.type == "ARMATURE" and m.object == arm for m in o.modifiers)]
    actions = list(bpy.data.actions)
    action = actions[0] if actions else None
    curves = action_fcurves(action) if action else []

    report = {
        "blender": bpy.app.version_string,
        "armatures": len(armatures),
        "bones": len(arm.data.bones) if arm else 0,
        "bone_names": [b.name for b in arm.data.bones] if arm else [],
        "meshes": len(meshes),
        "skinned_meshes": len(skinned),
        "vertex_groups": [g.name for g in skinned[0].vertex_groups] if skinned else [],
        "actions": len(actions),
        "action": action.name if action else None,
        "fcurves": [[c.data_path, c.array_index, len(c.keyframe_points)] for c in curves],
        "fps": scene.render.fps / scene.render.fps_base,
        "frame_range": list(action.frame_range) if action else None,
        "last_frame": None,
        "bone_heads": {},
    }
    if arm is not None and action is not None:
        last = float(action.frame_range[1])
        whole = int(np.floor(last))
        scene.frame_set(whole, subframe=last - whole)
        report["last_frame"] = scene.frame_current + scene.frame_subframe
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = arm.evaluated_get(depsgraph)
        to_world = evaluated.matrix_world
        report["bone_heads"] = {pb.name: list((to_world @ pb.matrix).translation)
                                for pb in evaluated.pose.bones}
        if args.vertices_out and skinned:
            mesh_obj = skinned[0]
            rest = np.array([tuple(mesh_obj.matrix_world @ v.co) for v in mesh_obj.data.vertices])
            ev = mesh_obj.evaluated_get(depsgraph)
            posed_mesh = ev.to_mesh()
            posed = np.array([tuple(ev.matrix_world @ v.co) for v in posed_mesh.vertices])
            ev.to_mesh_clear()
            np.savez(args.vertices_out, rest=rest, posed=posed)
    sys.stdout.write(json.dumps(report) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
