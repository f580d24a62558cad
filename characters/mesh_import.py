"""Plain meshes (OBJ, PLY, STL, OFF, GLB/glTF without a skin, ...) rigged from given joints.

:func:`read_mesh` returns the triangles of any file trimesh reads, in file order (no vertex
merging or reordering, so vertex indices in a weights file or a MakeHuman rig keep their
meaning). glTF files go through :mod:`~characters.gltf_import` (the default scene's
node transforms applied). Scenes are flattened with their node transforms.

:func:`rig_mesh` skins such a mesh to a rig with :func:`~characters.autoweights.auto_weights`.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from core.character import Rig

from .errors import CharacterFileError
from .autoweights import auto_weights

GLTF_SUFFIXES = (".glb", ".gltf")


def read_mesh(path) -> tuple:
    """Read a triangle mesh.

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    """
    path = Path(path)
    if not path.is_file():
        raise CharacterFileError(path, "mesh file not found")
    if path.suffix.lower() in GLTF_SUFFIXES:
        from .gltf_import import read_gltf_mesh
        return read_gltf_mesh(path)
    import trimesh

    try:
        with warnings.catch_warnings():  # texture/UV chatter is irrelevant to geometry
            warnings.simplefilter("ignore", RuntimeWarning)
            loaded = trimesh.load(str(path), process=False, maintain_order=True, skip_materials=True)
    except Exception as e:  # trimesh raises many kinds (ValueError, KeyError, its own)
        raise CharacterFileError(path, f"trimesh cannot read this mesh ({type(e).__name__}: {e})") from None
    parts = []
    if isinstance(loaded, trimesh.Trimesh):
        parts.append((np.asarray(loaded.vertices), np.asarray(loaded.faces)))
    elif isinstance(loaded, trimesh.Scene):
        for node in loaded.graph.nodes_geometry:
            matrix, geom = loaded.graph[node]
            g = loaded.geometry[geom]
            if isinstance(g, trimesh.Trimesh):
                v = np.asarray(g.vertices) @ matrix[:3, :3].T + matrix[:3, 3]
                parts.append((v, np.asarray(g.faces)))
    verts, faces, base = [], [], 0
    for v, f in parts:
        if len(f):
            verts.append(v), faces.append(f + base)
            base += len(v)
    if not faces:
        raise CharacterFileError(path, "the file holds no triangles")
    return np.concatenate(verts).astype(np.float64), np.concatenate(faces).astype(np.int64)


def rig_mesh(vertices, faces, rig: Rig, **auto_options):
    """(V, J) automatic skin weights of a mesh for ``rig`` (options: see ``auto_weights``)."""
    return auto_weights(vertices, faces, rig.rest_positions, rig.parents,
                        names=rig.joint_names, **auto_options)
