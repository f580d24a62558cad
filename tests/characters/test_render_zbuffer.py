"""The renderer's z-buffer (``characters/render.py``): triangles filled in batches give the
pixels that drawing them one by one with a strict ``z < zbuf`` test gives, bit for bit -- the
nearest fragment, the first drawn of equally near ones -- whatever the batch size."""
from __future__ import annotations

import numpy as np
import pytest

from characters import render


def one_by_one(image, zbuf, tri, area, depth, f, vertex_rgb, visible) -> None:
    """The readable rule: each triangle's box, its inside pixels, the nearer ones written."""
    height, width = image.shape[:2]
    lo = np.floor(tri.min(axis=1)).astype(np.int64)
    hi = np.ceil(tri.max(axis=1)).astype(np.int64)
    for i in visible:
        x0, y0 = max(lo[i, 0], 0), max(lo[i, 1], 0)
        x1, y1 = min(hi[i, 0], width - 1), min(hi[i, 1], height - 1)
        if x1 < x0 or y1 < y0:
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        (ax, ay), (bx, by), (cx, cy) = tri[i]
        w0 = ((bx - gx) * (cy - gy) - (by - gy) * (cx - gx)) / area[i]
        w1 = ((cx - gx) * (ay - gy) - (cy - gy) * (ax - gx)) / area[i]
        w2 = 1.0 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        a, b, c = f[i]
        z = w0 * depth[a] + w1 * depth[b] + w2 * depth[c]
        window = zbuf[y0:y1 + 1, x0:x1 + 1]
        closer = inside & (z < window)
        window[closer] = z[closer]
        image[y0:y1 + 1, x0:x1 + 1][closer] = (w0[closer, None] * vertex_rgb[a] + w1[closer, None] * vertex_rgb[b]
                                               + w2[closer, None] * vertex_rgb[c])


def _soup(rng, n=300, size=40):
    """Overlapping triangles, some off the image, depths on a coarse grid (many exact ties)."""
    v = np.concatenate([rng.uniform(-5, size + 5, size=(3 * n, 2)), rng.integers(1, 4, size=(3 * n, 1))], axis=1)
    f = np.arange(3 * n).reshape(n, 3)
    return v, f


@pytest.mark.parametrize("fragments", [1, 37, 1 << 20])
def test_batches_draw_the_pixels_one_by_one_drawing_draws(fragments, monkeypatch):
    monkeypatch.setattr(render, "_FRAGMENTS", fragments)
    rng = np.random.default_rng(25)
    v, f = _soup(rng)
    xy, depth = v[:, :2], v[:, 2]
    rgb = rng.uniform(0, 1, size=(len(v), 3))
    tri = xy[f]
    area = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
            - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0]))
    visible = np.flatnonzero(area != 0)
    want, got = np.zeros((40, 48, 3)), np.zeros((40, 48, 3))
    zw, zg = np.full((40, 48), np.inf), np.full((40, 48), np.inf)
    one_by_one(want, zw, tri, area, depth, f, rgb, visible)
    render._fill(got, zg, tri, area, depth, f, rgb, visible)
    assert np.array_equal(zw, zg) and np.array_equal(want, got)
    assert np.isfinite(zw).mean() > 0.5                      # the soup covers the image


def test_the_default_head_renders_as_drawn_one_by_one(default_character, monkeypatch):
    ch = default_character
    fast = render.render_rgb(ch.vertices, ch.faces, size=(40, 40), view=(0.6, -0.2, -0.8))
    monkeypatch.setattr(render, "_fill", one_by_one)
    assert np.array_equal(fast, render.render_rgb(ch.vertices, ch.faces, size=(40, 40), view=(0.6, -0.2, -0.8)))
