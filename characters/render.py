"""A small headless software renderer: triangles -> PNG (no display, no GPU).

Draws any character in any pose (``sketchx render``) and the pictures in ``docs/images/``
(:func:`render_docs_images`, run by ``sketchx render --docs``; never by default). A pinhole (or
orthographic) camera frames the mesh from one of :data:`VIEWS` (default the front, looking
along -Z at the face); triangles are rasterised with numpy into a z-buffer with smooth Lambert
shading (per vertex, interpolated) from two lights that follow the camera; per-vertex colours
are optional; joints can be drawn as dots on top; the image is supersampled, then averaged down
for smooth edges. The PNG is written by Pillow.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from core.deformation import border_edges

from .errors import RigError

BACKGROUND = (0.93, 0.94, 0.96)
SKIN = (0.86, 0.68, 0.58)
#: The inside of the surface, where a slit shows it (an open mouth): back faces, drawn flat.
INSIDE = (0.22, 0.07, 0.07)
JOINT_COLOUR = (0.85, 0.12, 0.10)
ROOT_COLOUR = (0.15, 0.35, 0.85)
LIGHTS = (  # (direction towards the light in camera axes: right, up, towards the camera; intensity)
    (np.array([-0.45, 0.55, 0.70]), 0.75),
    (np.array([0.60, 0.10, 0.50]), 0.30),
)
AMBIENT = 0.18


#: Named camera views: (direction the camera looks along, up). The face looks along +Z, so the
#: front view looks along -Z; ``side`` is from the character's left (+X), ``three-quarter``
#: from halfway between the front and the left.
VIEWS = {
    "front": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "side": ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "three-quarter": ((-0.7071067811865476, 0.0, -0.7071067811865476), (0.0, 1.0, 0.0)),
}


def write_png(path, rgb: np.ndarray) -> Path:
    """Write an 8-bit RGB image as PNG (Pillow; temporary file, then rename).

    Parameters
    ----------
    path : str or Path
    rgb : (H, W, 3) uint8
    """
    from PIL import Image

    from files.atomic import write_bytes_atomic
    rgb = np.ascontiguousarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    buf = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(buf, format="PNG", optimize=True)
    return write_bytes_atomic(path, buf.getvalue())


def look_at_camera(vertices: np.ndarray, view=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0),
                   fov_deg: float = 28.0, margin: float = 1.12):
    """A pinhole camera looking along ``view`` at the mesh's bounding box, framing it fully.

    Returns
    -------
    eye : (3,) float, camera position
    basis : (3, 3) float, rows right, up, forward
    focal : float, focal length in units of half the image height
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    fwd = np.asarray(view, dtype=np.float64)
    fwd = fwd / np.linalg.norm(fwd)
    upv = np.asarray(up, dtype=np.float64)
    upv = upv - fwd * (upv @ fwd)
    upv /= np.linalg.norm(upv)
    right = np.cross(fwd, upv)
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    radius = float(np.max(np.linalg.norm(vertices - centre, axis=1)))
    focal = 1.0 / np.tan(np.radians(fov_deg) / 2.0)
    distance = radius * margin * focal + radius
    return centre - fwd * distance, np.stack([right, upv, fwd]), focal


def _vertex_shade(vertices, faces, basis):
    """(V,) Lambert intensity at each vertex from its area-weighted normal; lights follow the
    camera (``basis`` rows: right, up, forward)."""
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    s = np.full(len(vertices), AMBIENT)
    for direction, intensity in LIGHTS:
        d = direction[0] * basis[0] + direction[1] * basis[1] - direction[2] * basis[2]
        d = d / np.linalg.norm(d)
        s += intensity * np.clip(n @ d, 0.0, None)
    return np.clip(s, 0.0, 1.2)


def render_rgb(vertices, faces, *, joints=None, size=(512, 512), supersample: int = 2,
               view=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), colours=None, joint_radius_px: float = 4.0,
               orthographic: bool = False, frame=None, margin: float = 1.12):
    """Rasterise a mesh to an RGB image.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int, counter-clockwise seen from outside (back faces are culled)
    joints : (J, 3) float or None, drawn as dots on top (the first one in blue: the root)
    size : (width, height) in pixels
    colours : (V, 3) float in [0, 1] or None (skin colour)
    view, up : (3,) the camera's viewing direction and up vector; it frames the whole mesh
    supersample : rendered at this many times the size, then averaged down (anti-aliasing)
    orthographic : parallel projection instead of the pinhole camera
    frame : (n, 3) float or None, the points the camera frames (default: the mesh itself), e.g.
        the rest mesh, so posed pictures share one camera
    margin : how much room the camera leaves around the framed points

    Returns
    -------
    (H, W, 3) uint8
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices: expected (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces: expected (F, 3), got {f.shape}")
    width, height = (int(size[0]) * supersample, int(size[1]) * supersample)
    framed = v if frame is None else np.asarray(frame, dtype=np.float64).reshape(-1, 3)
    camera = _Camera(framed, view, up, width, height, orthographic, margin)
    xy, depth = camera.project(v)
    image = np.empty((height, width, 3))
    image[:] = BACKGROUND
    _rasterise(image, xy, depth, f, _vertex_colours(v, f, camera.basis, colours))
    if joints is not None:
        jxy, _ = camera.project(np.asarray(joints, dtype=np.float64).reshape(-1, 3))
        _draw_joints(image, jxy, joint_radius_px * supersample, supersample)
    image = image.reshape(height // supersample, supersample, width // supersample, supersample, 3)
    image = image.mean(axis=(1, 3))
    return np.rint(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


class _Camera:
    """The camera framing points ``v`` (the mesh, or what ``frame`` gives) from ``view``: world
    points -> pixels and depth."""

    def __init__(self, v, view, up, width: int, height: int, orthographic: bool, margin: float = 1.12):
        self.eye, self.basis, self.focal = look_at_camera(v, view, up, margin=margin)
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        self.distance = float(np.linalg.norm(centre - self.eye))
        self.width, self.height, self.orthographic = width, height, orthographic

    def project(self, p):
        """((n, 2) pixel x, y (y down), (n,) depth) of world points ``p``."""
        c = (p - self.eye) @ self.basis.T             # camera coordinates: x right, y up, z depth
        half = self.height / 2.0
        scale = self.focal * half / (np.full(len(c), self.distance) if self.orthographic else c[:, 2])
        px = self.width / 2.0 + scale * c[:, 0]
        py = self.height / 2.0 - scale * c[:, 1]
        return np.stack([px, py], axis=1), c[:, 2]


def _vertex_colours(v, f, basis, colours) -> np.ndarray:
    """(V, 3) shaded vertex colours: the skin colour (or ``colours``) times the lighting."""
    shade = _vertex_shade(v, f, basis)
    if colours is None:
        base = np.broadcast_to(np.asarray(SKIN), (len(v), 3))
    else:
        base = np.asarray(colours, dtype=np.float64)
        if base.shape != (len(v), 3):
            raise ValueError(f"colours: expected ({len(v)}, 3), got {base.shape}")
    return np.clip(base * shade[:, None], 0.0, 1.0)


def _rasterise(image, xy, depth, f, vertex_rgb) -> None:
    """Draw the triangles into ``image`` with a z-buffer: front faces with their colours
    interpolated; on a mesh with a boundary (a slit: an open mouth) the back faces too, flat
    ``INSIDE`` (a closed mesh hides every back face behind a front one, so they are skipped)."""
    height, width = image.shape[:2]
    zbuf = np.full((height, width), np.inf)
    tri = xy[f]                                      # (F, 3, 2)
    area = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
            - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0]))
    visible = np.flatnonzero(area < 0)               # screen y points down: front faces are < 0
    if _has_boundary(f):
        inside = np.asarray(INSIDE, dtype=np.float64)
        back = f[area > 0]
        _fill(image, zbuf, tri[area > 0], area[area > 0], depth, back,
              np.broadcast_to(inside, (len(vertex_rgb), 3)), np.arange(len(back)))
    _fill(image, zbuf, tri, area, depth, f, vertex_rgb, visible)


def _has_boundary(f) -> bool:
    """Whether some edge of ``f`` belongs to one triangle only."""
    return len(border_edges(f)) > 0


#: Fragments (pixel, triangle) rasterised at once: bounds the memory of :func:`_fill`.
_FRAGMENTS = 1 << 20


def _fill(image, zbuf, tri, area, depth, f, vertex_rgb, visible) -> None:
    """Draw the triangles ``visible`` (in that order) into ``image`` with the z-buffer: each
    pixel takes the nearest fragment, the first drawn of equally near ones (what drawing them
    one by one with a strict ``z < zbuf`` test gives), in batches of whole triangles."""
    height, width = image.shape[:2]
    visible = np.asarray(visible, dtype=np.int64)
    lo = np.floor(tri[visible].min(axis=1)).astype(np.int64)
    hi = np.ceil(tri[visible].max(axis=1)).astype(np.int64)
    x0, y0 = np.maximum(lo[:, 0], 0), np.maximum(lo[:, 1], 0)
    x1, y1 = np.minimum(hi[:, 0], width - 1), np.minimum(hi[:, 1], height - 1)
    keep = (x1 >= x0) & (y1 >= y0)
    ids, x0, y0 = visible[keep], x0[keep], y0[keep]
    w, h = x1[keep] - x0 + 1, y1[keep] - y0 + 1
    ends = np.cumsum(w * h)
    start = 0
    while start < len(ids):
        base = ends[start - 1] if start else 0
        stop = max(start + 1, int(np.searchsorted(ends, base + _FRAGMENTS, side="right")))
        _fill_batch(image, zbuf, tri, area, depth, f, vertex_rgb, ids[start:stop], x0[start:stop],
                    y0[start:stop], w[start:stop], w[start:stop] * h[start:stop])
        start = stop


def _fill_batch(image, zbuf, tri, area, depth, f, vertex_rgb, ids, x0, y0, w, n) -> None:
    """The fragments of triangles ``ids`` (bounding boxes at ``x0, y0``, ``w`` wide, ``n``
    pixels) that are inside them and nearer than the z-buffer, written."""
    width = image.shape[1]
    k = np.repeat(np.arange(len(ids)), n)                 # fragment -> its triangle (in order)
    j = np.arange(len(k)) - np.repeat(np.cumsum(n) - n, n)  # its pixel in the triangle's box
    px, py = x0[k] + j % w[k], y0[k] + j // w[k]
    gx, gy = px + 0.5, py + 0.5
    t = ids[k]
    ax, ay, bx, by, cx, cy = (tri[t, v, d] for v in range(3) for d in range(2))
    w0 = ((bx - gx) * (cy - gy) - (by - gy) * (cx - gx)) / area[t]
    w1 = ((cx - gx) * (ay - gy) - (cy - gy) * (ax - gx)) / area[t]
    w2 = 1.0 - w0 - w1
    inside = np.flatnonzero((w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9))
    w0, w1, w2, t = w0[inside], w1[inside], w2[inside], t[inside]
    pixel = (py * width + px)[inside]
    a, b, c = f[t, 0], f[t, 1], f[t, 2]
    z = w0 * depth[a] + w1 * depth[b] + w2 * depth[c]
    order = np.lexsort((np.arange(len(z)), z, pixel))     # by pixel, nearest first, then drawn first
    first = order[np.r_[True, pixel[order[1:]] != pixel[order[:-1]]]] if len(order) else order
    flat = zbuf.reshape(-1)
    first = first[z[first] < flat[pixel[first]]]
    flat[pixel[first]] = z[first]
    s = first[:, None]
    rgb = w0[s] * vertex_rgb[a[first]] + w1[s] * vertex_rgb[b[first]] + w2[s] * vertex_rgb[c[first]]
    image.reshape(-1, 3)[pixel[first]] = rgb


def _draw_joints(image, jxy, r: float, supersample: int) -> None:
    """Joint dots on top, white-ringed; the first (the root) in blue."""
    height, width = image.shape[:2]
    yy, xx = np.mgrid[0:height, 0:width]
    for k, (px, py) in enumerate(jxy):
        colour = ROOT_COLOUR if k == 0 else JOINT_COLOUR
        x0, x1 = int(max(px - r - 2, 0)), int(min(px + r + 2, width - 1))
        y0, y1 = int(max(py - r - 2, 0)), int(min(py + r + 2, height - 1))
        if x1 < x0 or y1 < y0:
            continue
        d2 = (xx[y0:y1 + 1, x0:x1 + 1] + 0.5 - px) ** 2 + (yy[y0:y1 + 1, x0:x1 + 1] + 0.5 - py) ** 2
        patch = image[y0:y1 + 1, x0:x1 + 1]
        patch[d2 <= (r + 1.5 * supersample) ** 2] = (1.0, 1.0, 1.0)
        patch[d2 <= r * r] = colour


def render_png(vertices, faces, path, *, joints=None, size=(512, 512), **options) -> Path:
    """Render a mesh (and optionally joint dots) to a PNG file; see :func:`render_rgb`.

    Returns
    -------
    Path of the written file
    """
    write_png(path, render_rgb(vertices, faces, joints=joints, size=size, **options))
    return Path(path)


def render_character(character, path, *, positions=None, rotations=None, view: str = "front",
                     size: int = 512, joints: bool = False, colours=None) -> Path:
    """A PNG of ``character`` posed at joint ``positions`` (J, 3) (default: rest) with optional
    ``rotations`` (J, 4), seen from ``view`` (a name of :data:`VIEWS`), ``size`` pixels square;
    ``joints`` draws the joints as dots (the root in blue)."""
    from core import skinning
    if view not in VIEWS:
        raise RigError(f"view: {view!r} is not one of {list(VIEWS)}")
    if positions is None:
        positions = character.rig.rest_positions
    vertices = skinning.skin(character, positions, rotations)
    direction, up = VIEWS[view]
    return render_png(vertices, character.faces, path, joints=positions if joints else None,
                      size=(int(size), int(size)), view=direction, up=up, colours=colours)


def render_docs_images(out_dir, size=(512, 512), assets=None) -> list:
    """Draw the documentation pictures into ``out_dir`` (no default: ``sketchx render --docs``
    passes the checkout's ``docs/images``): ``default-character.png`` (rest, joints as dots, the
    root ``head`` in blue), ``default-posed.png`` and ``default-posed-joints.png`` (posed by
    strokes through the real posing session, see :mod:`characters.default_head.demo_pose`),
    ``default-side.png`` (rest, from the character's left); with ``assets`` (the shared test
    assets folder) also ``lee-perry-smith-rig.png`` / ``-posed.png`` and ``makehuman-face-rig.png``
    / ``-posed.png``, posed with the default's example expression retargeted by pose state.
    Returns the written paths."""
    from characters import load_character
    from characters.default_head.demo_pose import example_session, posed_example
    from characters.default_head.paint import paint
    from core.posing import PosingSession

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ch = load_character("default")
    colours = paint(ch.vertices)
    rest = ch.rig.rest_positions
    vertices, positions = posed_example(ch)
    written = [
        render_png(ch.vertices, ch.faces, out / "default-character.png", joints=rest, size=size,
                   colours=colours),
        render_png(vertices, ch.faces, out / "default-posed.png", size=size, colours=colours),
        render_png(vertices, ch.faces, out / "default-posed-joints.png", joints=positions, size=size,
                   colours=colours),
        render_png(ch.vertices, ch.faces, out / "default-side.png", size=size, colours=colours,
                   view=(-1.0, 0.0, 0.0)),
    ]
    if assets is not None:
        from characters.autorig import lee_perry_smith_character
        from characters.makehuman import makehuman_face
        posed_state = example_session(ch).state()
        for name, other in (("lee-perry-smith", lee_perry_smith_character(Path(assets) / "lee-perry-smith" / "LeePerrySmith.glb")),
                            ("makehuman-face", makehuman_face(Path(assets) / "makehuman"))):
            written.append(render_character(other, out / f"{name}-rig.png", joints=True, size=size[0]))
            s = PosingSession(other)
            shared = {r: e for r, e in posed_state["regions"].items() if r in s.regions}
            pose = s.load_state({"version": posed_state["version"], "regions": shared})
            written.append(render_character(other, out / f"{name}-posed.png", positions=pose.positions,
                                            rotations=pose.rotations, size=size[0]))
    return written
