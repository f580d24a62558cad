"""Dropping a written glTF's unused accessors and bufferViews (the data an export replaced).

An export from a source file (``characters/gltf_export.py``) keeps the source's bufferViews and
replaces its skin weights (``JOINTS_n`` / ``WEIGHTS_n``), often its inverse bind matrices, and its
animations: the old data would stay in the file, referenced by nothing (the Khronos validator's
``UNUSED_OBJECT``; a body glb grew by a fifth). :func:`prune_unused` keeps only the accessors
something refers to (primitive attributes, indices and morph targets, skins' inverse bind
matrices, animation samplers) and the bufferViews those accessors and the images use, renumbers
them and rewrites the one binary chunk. A document using an extension that may refer to
accessors or bufferViews by itself (Draco, meshopt, GPU instancing, ...) is left as it is.
"""
from __future__ import annotations

import pygltflib

#: Extensions known not to refer to accessors or bufferViews.
SAFE_EXTENSIONS = ("KHR_materials_", "KHR_texture_transform", "KHR_mesh_quantization",
                   "KHR_lights_punctual", "KHR_texture_basisu", "EXT_texture_webp")


def _attr_items(attrs):
    if attrs is None:
        return []
    d = attrs if isinstance(attrs, dict) else vars(attrs)
    return [(k, v) for k, v in d.items() if isinstance(v, int) and not isinstance(v, bool)]


def _set_attr(attrs, key, value):
    if isinstance(attrs, dict):
        attrs[key] = value
    else:
        setattr(attrs, key, value)


def prune_unused(gltf: pygltflib.GLTF2) -> tuple:
    """Drop unreferenced accessors and bufferViews of ``gltf`` (one buffer, its binary blob).

    Returns
    -------
    (accessors dropped, bufferViews dropped); (0, 0) when an extension forbids it.
    """
    used_ext = list(gltf.extensionsUsed or [])
    if any(not e.startswith(SAFE_EXTENSIONS) for e in used_ext) or len(gltf.buffers) != 1:
        return 0, 0
    refs = []                                   # (object, key, kind) holding an accessor index
    for mesh in gltf.meshes:
        for prim in mesh.primitives:
            refs += [(prim.attributes, k, "attr") for k, _ in _attr_items(prim.attributes)]
            if prim.indices is not None:
                refs.append((prim, "indices", "field"))
            for target in prim.targets or []:
                refs += [(target, k, "attr") for k, _ in _attr_items(target)]
    for skin in gltf.skins:
        if skin.inverseBindMatrices is not None:
            refs.append((skin, "inverseBindMatrices", "field"))
    for anim in gltf.animations:
        for sampler in anim.samplers:
            refs += [(sampler, "input", "field"), (sampler, "output", "field")]

    def get(obj, key, kind):
        return (obj[key] if isinstance(obj, dict) else getattr(obj, key))

    used = sorted({get(*r) for r in refs})
    acc_map = {old: new for new, old in enumerate(used)}
    for obj, key, kind in refs:
        if kind == "attr":
            _set_attr(obj, key, acc_map[get(obj, key, kind)])
        else:
            setattr(obj, key, acc_map[getattr(obj, key)])
    dropped_acc = len(gltf.accessors) - len(used)
    gltf.accessors = [gltf.accessors[i] for i in used]

    view_refs = []
    for acc in gltf.accessors:
        if acc.bufferView is not None:
            view_refs.append((acc, None))
        if acc.sparse is not None:
            view_refs += [(acc.sparse.indices, None), (acc.sparse.values, None)]
    for image in gltf.images or []:
        if image.bufferView is not None:
            view_refs.append((image, None))
    views = sorted({o.bufferView for o, _ in view_refs})
    view_map = {old: new for new, old in enumerate(views)}
    blob = gltf.binary_blob() or b""
    parts, size = [], 0
    new_views = []
    for old in views:
        v = gltf.bufferViews[old]
        start = v.byteOffset or 0
        data = blob[start:start + v.byteLength]
        pad = (-size) % 4
        parts.append(b"\0" * pad)
        size += pad
        v.byteOffset, v.buffer = size, 0
        parts.append(data)
        size += len(data)
        new_views.append(v)
    for o, _ in view_refs:
        o.bufferView = view_map[o.bufferView]
    dropped_views = len(gltf.bufferViews) - len(new_views)
    gltf.bufferViews = new_views
    out = b"".join(parts) + b"\0" * ((-size) % 4)
    gltf.buffers[0].byteLength = len(out)
    gltf.set_binary_blob(out)
    return dropped_acc, dropped_views
