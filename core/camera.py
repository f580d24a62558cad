"""Screen samples -> world rays (paper §4.1: each screen sample is cast onto R_m).

A pixel plus the camera that drew it: the view and projection matrices and the viewport, as
WebGL, three.js and glTF give them:

- matrices are 4 × 4, column vectors (``clip = P · V · world``); on the wire as 16 numbers in
  **column-major** order (``Matrix4.elements`` in three.js, glTF's ``matrix``);
- OpenGL clip space (NDC z from −1 at the near plane to +1 at the far plane); perspective or
  orthographic;
- the viewport is ``(x, y, width, height)`` in pixels and pixel coordinates have their origin at
  the **top-left** corner with y down (browser pointer events' ``offsetX``/``offsetY``).
"""
from __future__ import annotations

import numpy as np

from .errors import CoreError


def matrix_from_column_major(values) -> np.ndarray:
    """(4, 4) from 16 numbers in column-major order."""
    m = np.asarray(values, dtype=np.float64).reshape(-1)
    if m.shape != (16,) or not np.all(np.isfinite(m)):
        raise CoreError(f"expected 16 finite numbers, got {m.size}")
    return m.reshape(4, 4).T


def pixel_ray(px: float, py: float, view, projection, viewport):
    """The world ray through pixel (px, py).

    Parameters
    ----------
    px, py : float, pixels, origin top-left, y down
    view, projection : (4, 4) float (world -> camera, camera -> clip)
    viewport : (4,) float, (x, y, width, height) in pixels

    Returns
    -------
    origin : (3,) float, on the near plane
    direction : (3,) float, unit, into the scene
    """
    vx, vy, w, h = (float(v) for v in viewport)
    if w <= 0 or h <= 0:
        raise CoreError(f"viewport: width and height must be > 0, got {w} x {h}")
    ndc_x = 2.0 * (px - vx) / w - 1.0
    ndc_y = 1.0 - 2.0 * (py - vy) / h
    pv = np.asarray(projection, dtype=np.float64) @ np.asarray(view, dtype=np.float64)
    try:
        inv = np.linalg.inv(pv)
    except np.linalg.LinAlgError:
        raise CoreError("camera: projection · view is singular") from None
    near = inv @ np.array([ndc_x, ndc_y, -1.0, 1.0])
    far = inv @ np.array([ndc_x, ndc_y, 1.0, 1.0])
    if near[3] == 0 or far[3] == 0:
        raise CoreError("camera: pixel does not unproject to a finite point")
    near, far = near[:3] / near[3], far[:3] / far[3]
    d = far - near
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0:
        raise CoreError("camera: degenerate ray")
    return near, d / n


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(4, 4) view matrix of a camera at ``eye`` looking at ``target`` (gluLookAt)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_degrees: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL perspective projection (gluPerspective)."""
    f = 1.0 / np.tan(np.radians(fov_y_degrees) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m
