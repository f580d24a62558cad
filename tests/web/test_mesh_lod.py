"""The reduced levels of detail the studio page draws while a stroke is live
(``service/web/mesh_lod.py``): index lists into the full mesh's own vertices, about the asked
share of its triangles, with the same open border (no cracks) and no folded slivers."""
from __future__ import annotations

import base64

import numpy as np
import pytest

from service.web.mesh_lod import FRACTIONS, boundary_edges, reduced_level, reduced_levels


@pytest.fixture(scope="module")
def head():
    from characters import load_character
    return load_character("default")


@pytest.fixture(scope="module")
def levels(head):
    return reduced_levels(head.vertices, head.faces)


def test_levels_index_the_full_mesh_and_keep_its_border(head, levels):
    """Each level: valid indices into the full mesh's vertices (so every vertex keeps its own
    normal and skin weights), about its fraction of the triangles, no degenerate or repeated
    triangle, and the full mesh's open border (the lip seam, the neck) and no new one."""
    full = len(head.faces)
    assert len(levels) == len(FRACTIONS)
    border = boundary_edges(head.faces)
    assert border > 0                      # the default head is open (a lip seam)
    for fraction, ix in zip(FRACTIONS, levels):
        assert ix.dtype == np.uint32 and ix.ndim == 2 and ix.shape[1] == 3
        assert ix.max() < len(head.vertices)
        assert abs(len(ix) / full - fraction) < 0.02 * fraction + 2 / full, (fraction, len(ix))
        assert np.all((ix[:, 0] != ix[:, 1]) & (ix[:, 1] != ix[:, 2]) & (ix[:, 0] != ix[:, 2]))
        assert len(np.unique(np.sort(ix, axis=1), axis=0)) == len(ix)
        assert boundary_edges(ix) == border, fraction


def test_levels_stay_on_the_surface(head, levels):
    """A level is the same face: every kept vertex is a vertex of the full mesh, the triangles
    wind as the full mesh's (outward), and the level spans the full mesh's bounding box."""
    v = np.asarray(head.vertices, dtype=float)
    size = np.ptp(v, axis=0).max()
    centre = v.mean(axis=0)
    for ix in levels:
        used = np.unique(ix)
        assert np.allclose(v[used].min(axis=0), v.min(axis=0), atol=0.05 * size)
        assert np.allclose(v[used].max(axis=0), v.max(axis=0), atol=0.05 * size)
        a, b, c = (v[ix[:, k]] for k in range(3))
        n = np.cross(b - a, c - a)
        outward = np.einsum("ij,ij->i", n, (a + b + c) / 3 - centre) > 0
        assert outward.mean() > 0.8 * _outward_share(v, head.faces, centre)


def _outward_share(v, faces, centre):
    f = np.asarray(faces)
    a, b, c = (v[f[:, k]] for k in range(3))
    return (np.einsum("ij,ij->i", np.cross(b - a, c - a), (a + b + c) / 3 - centre) > 0).mean()


def test_character_document_serves_the_levels(head, levels):
    """``/api/character``'s mesh carries the levels (base64 uint32, with their triangle count)."""
    from service.web.character_json import describe
    mesh = describe("default", head)["mesh"]
    assert [l["triangles"] for l in mesh["lods"]] == [len(ix) for ix in levels]
    for served, ix in zip(mesh["lods"], levels):
        assert np.array_equal(np.frombuffer(base64.b64decode(served["indices"]), "<u4").reshape(-1, 3), ix)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="fraction"):
        reduced_level(np.zeros((3, 3)), np.array([[0, 1, 2]]), 1.5)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        reduced_level(np.zeros((3, 2)), np.array([[0, 1, 2]]), 0.5)
