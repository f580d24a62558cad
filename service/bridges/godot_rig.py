"""The rig file of the Godot example (``service/bridges/godot/``): what its Skeleton is built from.

``sketchx bridge godot-rig --character C --out rig.json`` writes::

    {"format": "sketchx-godot-rig", "version": 1, "character": "default", "rig": "<16 hex>",
     "joints": [{"name": "head", "parent": null,
                 "rest_translation": [x, y, z], "rest_rotation": [qx, qy, qz, qw]}, ...]}

Joints are listed parents first (Godot 3's ``Skeleton.set_bone_parent`` wants the parent
added before), each with its rest transform relative to its parent in glTF's axes, which are
Godot's (right-handed, Y up, metres): the ``rest_local`` of the protocol's rig description
(``core.transforms``), so ``rest * pose`` of a bone is the local transform VMC sends.
"""
from __future__ import annotations

import json
from pathlib import Path

from core.transforms import JointFrames

FORMAT = "sketchx-godot-rig"
VERSION = 1


def parents_first(parents) -> list:
    """Joint indices ordered so that every parent comes before its children."""
    parents = [int(p) for p in parents]
    order, placed = [], set()
    while len(order) < len(parents):
        before = len(order)
        for j, p in enumerate(parents):
            if j not in placed and (p < 0 or p in placed):
                order.append(j)
                placed.add(j)
        if len(order) == before:
            from .vmc import BridgeError
            raise BridgeError(f"rig.parents: a cycle among joints {sorted(set(range(len(parents))) - placed)}")
    return order


def godot_rig(character) -> dict:
    """The rig file's content for ``character`` (a ``core.character.Character``)."""
    from service.protocol import rig_hash16
    rig = character.rig
    t, q = JointFrames.of_rig(rig).rest_local
    joints = []
    for j in parents_first(rig.parents):
        p = int(rig.parents[j])
        joints.append({"name": rig.joint_names[j], "parent": rig.joint_names[p] if p >= 0 else None,
                       "rest_translation": [float(x) * character.metres_per_unit for x in t[j]],  # metres
                       "rest_rotation": [float(x) for x in q[j]]})
    return {"format": FORMAT, "version": VERSION, "character": character.name,
            "rig": rig_hash16(character.rig_hash()), "joints": joints}


def write_godot_rig(path, character) -> Path:
    path = Path(path)
    path.write_text(json.dumps(godot_rig(character), indent=1) + "\n")
    return path
