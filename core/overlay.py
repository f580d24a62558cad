"""What a viewer draws over the 3D view of a posing session: curves and billboards in world space.

The pose state (``PosingSession.state``) keeps each region's curve in the space of the surface
it was drawn on (a canvas's [0, 1]^2, or normalised in the deformation space B), which is what
poses and animation need. A live 3D view needs the same curves where they act, in world
space, and the billboards (2.5D canvases, §4.2.2) as quads:

- a canvas curve's edit points go through the canvas map M onto the face, exactly as the
  joints they drive do (``mapping.canvas_to_joints``; a point whose ray misses the mesh takes
  the region's mean rest depth);
- mesh curves are world points on R_m already; billboard curves lie on the billboard plane.

Pure: reads the session, changes nothing.
"""
from __future__ import annotations

import numpy as np

from . import mapping


def world_edit_points(session, region: str) -> np.ndarray | None:
    """(k, 3) float64 world positions of ``region``'s curve's edit points, or None (no curve)."""
    m = session.model(region)
    s = session.region_state(m.name)
    if s.edit_points is None:
        return None
    ep = np.asarray(s.edit_points, dtype=np.float64)
    if s.surface == "canvas":
        frame = session.frame(s.canvas)
        a, f, rest_depth = session.canvas_map(m, s.canvas)
        depth = np.full(len(ep), float(np.mean(rest_depth)))
        return mapping.canvas_to_joints(session.caster, frame, a, f, ep, depth, session.near)
    return ep.copy()


def billboard(session, region: str) -> dict | None:
    """``{point, normal, right, up, size: [width, height]}`` (world, metres) of the region's
    billboard, or None. The quad is B's extent along the billboard's right and up axes."""
    m = session.model(region)
    bb = session.region_state(m.name).billboard
    if bb is None:
        return None
    box = session.deformation_space(m.name)
    extent = np.abs(box[1] - box[0])
    return {"point": bb.point.tolist(), "normal": bb.normal.tolist(), "right": bb.right.tolist(),
            "up": bb.up.tolist(),
            "size": [float(extent @ np.abs(bb.right)), float(extent @ np.abs(bb.up))]}


def overlay(session) -> dict:
    """``{"world_edit_points": {region: [[x, y, z], ...]}, "billboards": {region: {...}}}`` for
    every region with a curve / a billboard."""
    points, boards = {}, {}
    for name in session.regions:
        p = world_edit_points(session, name)
        if p is not None:
            points[name] = p.tolist()
        b = billboard(session, name)
        if b is not None:
            boards[name] = b
    return {"world_edit_points": points, "billboards": boards}
