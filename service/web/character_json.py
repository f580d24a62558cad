"""``GET /api/character/<name>``: what the page needs to draw and skin a character on the GPU.

One JSON document (``docs/studio.md``): the rig (joint names, parents, rest positions), the
regions with their joints and canvas, the canvas layout (boxes in layout units, y up), and the
rest mesh as base64 little-endian arrays with the top-4 skin influences per vertex (the same
reduction the glTF export writes: ``gltf_build.skin_influences``) and its reduced levels of
detail (``mesh_lod``: quadric simplifications with the skin weights and normals carried over),
each as the same arrays. Built once per character
(load-time work) and cached by the gateway.
"""
from __future__ import annotations

import base64

import numpy as np

from characters.gltf_build import skin_influences, vertex_normals
from core.poses import side_of

from .mesh_lod import INSIDE_FRACTION, MIN_TRIANGLES, reduced_level, reduced_levels


def _b64(a, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _level(lv) -> dict:
    """A reduced level of detail (``mesh_lod.Level``) as the mesh's own arrays."""
    joints4, weights4 = skin_influences(lv.weights, 4)
    return {"positions": _b64(lv.vertices, "<f4"), "normals": _b64(lv.normals, "<f4"),
            "indices": _b64(lv.faces, "<u4"), "joints4": _b64(joints4, "<u2"), "weights4": _b64(weights4, "<f4"),
            "vertices": int(len(lv.vertices)), "triangles": int(len(lv.faces))}


def describe(name: str, character) -> dict:
    """The ``/api/character/<name>`` document of a core ``Character`` posed as ``name``."""
    rig, setup = character.rig, character.setup
    canvas_of = {}
    for c in setup.canvases:
        canvas_of.setdefault(c.region, c.name)
    regions = {r.name: {"joints": [int(i) for i in character.region_joint_indices(r.name)],
                        "canvas": canvas_of.get(r.name), "side": side_of(r.name)} for r in setup.regions}
    canvases = [{"name": c.name, "region": c.region, "box": list(c.rect)} for c in setup.canvases]
    joints4, weights4 = skin_influences(character.weights, 4)
    v = character.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = (lo + hi) / 2
    layout = character.metadata.get("layout") if isinstance(character.metadata, dict) else None
    aspect = layout.get("aspect", 1.0) if isinstance(layout, dict) else 1.0
    out = {"name": name, "joints": list(rig.joint_names), "parents": [int(p) for p in rig.parents],
           "rest": rig.rest_positions.tolist(), "regions": regions, "canvases": canvases,
           "layout_aspect": float(aspect),
           "mesh": {"positions": _b64(v, "<f4"),
                    "normals": _b64(vertex_normals(v, character.faces), "<f4"),
                    "indices": _b64(character.faces, "<u4"),
                    "lods": [_level(lv) for lv in reduced_levels(v, character.faces, character.weights)],
                    # the level an open mesh's inside is drawn from while things move (or null)
                    "inside": (_level(reduced_level(v, character.faces, character.weights, INSIDE_FRACTION))
                               if INSIDE_FRACTION * len(character.faces) >= MIN_TRIANGLES else None),
                    "joints4": _b64(joints4, "<u2"), "weights4": _b64(weights4, "<f4"),
                    "vertices": int(len(v)), "triangles": int(len(character.faces)),
                    "center": centre.tolist(), "radius": float(np.linalg.norm(hi - lo) / 2)}}
    out["units_per_metre"] = 1.0 / character.metres_per_unit      # the manifest's metres_per_unit
    return out
