"""Blendshape curves in an export: glTF morph-target weights, or a CSV curves file beside it.

``sketchx export`` computes ARKit's 52 curves (``core.blendshapes``) for every frame it writes.
When the character's glTF has morph targets named after them (the mesh's
``extras.targetNames``, the convention three.js, Blender and UniVRM read and write), the export
gets a ``weights`` channel per mesh node using such a mesh, in the same animation and on the
same frame times as the joints (:func:`add_weight_channels`): each target named like a curve
follows it, the others stay at 0. Otherwise the curves go to a CSV file (:func:`write_curves_csv`):
a header ``time,<52 names>``, then one row per frame (seconds, then the weights), ``%.6g``.
"""
from __future__ import annotations

import numpy as np
import pygltflib

from core.blendshapes import ARKIT_NAMES

from files.atomic import write_bytes_atomic
from .gltf_build import _FLOAT, _Blob


def target_names(mesh) -> list:
    """A glTF mesh's morph target names (``extras.targetNames``), or []."""
    extras = mesh.extras if isinstance(mesh.extras, dict) else {}
    names = extras.get("targetNames") or []
    return [str(n) for n in names] if isinstance(names, list) else []


def matching_meshes(gltf: pygltflib.GLTF2) -> dict:
    """{mesh index: [target names]} of the meshes with at least one ARKit-named morph target."""
    out = {}
    for i, mesh in enumerate(gltf.meshes):
        names = target_names(mesh)
        count = len(mesh.primitives[0].targets or []) if mesh.primitives else 0
        if names and len(names) == count and any(n in ARKIT_NAMES for n in names):
            out[i] = names
    return out


def add_weight_channels(gltf: pygltflib.GLTF2, curves) -> list:
    """Add morph-target ``weights`` channels to the (last) animation of a built ``gltf`` from
    ``curves`` (F, 52) at that animation's frame times. Returns the names of the targets driven
    (empty: no mesh has ARKit-named targets; nothing changed)."""
    meshes = matching_meshes(gltf)
    if not meshes or not gltf.animations:
        return []
    anim = gltf.animations[-1]
    time_acc = anim.samplers[0].input
    curves = np.asarray(curves, dtype=np.float64)
    if curves.shape != (gltf.accessors[time_acc].count, len(ARKIT_NAMES)):
        raise ValueError(f"curves: expected ({gltf.accessors[time_acc].count}, 52), got {curves.shape}")
    blob = _Blob(gltf)
    old = gltf.binary_blob() or b""
    blob.add_bytes(old)
    gltf.buffers = []
    index = {n: k for k, n in enumerate(ARKIT_NAMES)}
    driven = []
    for node_index, node in enumerate(gltf.nodes):
        names = meshes.get(node.mesh) if node.mesh is not None else None
        if names is None:
            continue
        w = np.zeros((len(curves), len(names)))
        for t, n in enumerate(names):
            if n in index:
                w[:, t] = curves[:, index[n]]
        out = blob.add(w.reshape(-1, 1), _FLOAT, "SCALAR")
        anim.samplers.append(pygltflib.AnimationSampler(input=time_acc, output=out, interpolation="LINEAR"))
        anim.channels.append(pygltflib.AnimationChannel(
            sampler=len(anim.samplers) - 1, target=pygltflib.AnimationChannelTarget(node=node_index, path="weights")))
        driven += [n for n in names if n in index and n not in driven]
    gltf.set_binary_blob(blob.finish())
    return driven


def write_curves_csv(path, times, curves):
    """Write the curves (F, 52) at ``times`` (F,) as CSV (atomically). Returns the path."""
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    curves = np.asarray(curves, dtype=np.float64)
    if curves.shape != (len(times), len(ARKIT_NAMES)):
        raise ValueError(f"curves: expected ({len(times)}, 52), got {curves.shape}")
    lines = ["time," + ",".join(ARKIT_NAMES)]
    lines += [",".join(f"{x:.6g}" for x in (t, *row)) for t, row in zip(times, curves)]
    return write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())


def read_curves_csv(path) -> tuple:
    """``(times (F,), curves (F, 52))`` of a file :func:`write_curves_csv` wrote."""
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
        if header != ["time", *ARKIT_NAMES]:
            raise ValueError(f"{path}: not a curves file (header {header[:3]}...)")
        data = np.loadtxt(fh, delimiter=",", ndmin=2)
    return data[:, 0], data[:, 1:]


def frame_curves(character, positions) -> np.ndarray:
    """(F, 52) the curves of joint positions (F, J, 3) on ``character``."""
    from core.blendshapes import BlendRig
    rig = BlendRig(character)
    return np.stack([rig.curves(p) for p in np.asarray(positions, dtype=np.float64)])


def export_with_curves(path, character, times, positions, **kwargs) -> tuple:
    """Write the .glb of ``positions`` (:func:`characters.gltf_export.build`) with the curves as
    morph-target weights when its meshes have ARKit-named targets, else beside it as
    ``<stem>.curves.csv``. Returns (glb path, targets driven, CSV path or None)."""
    from pathlib import Path
    from .gltf_build import glb_bytes
    from .gltf_export import build
    gltf = build(character, times, positions, **kwargs)
    curves = frame_curves(character, positions)
    driven = add_weight_channels(gltf, curves)
    out = write_bytes_atomic(path, glb_bytes(gltf))
    csv = None
    if not driven:
        csv = write_curves_csv(Path(path).with_suffix(".curves.csv"), times, curves)
    return out, driven, csv
