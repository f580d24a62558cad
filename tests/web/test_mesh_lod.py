"""The reduced levels of detail the studio page draws while a stroke is live
(``service/web/mesh_lod.py``): quadric simplifications with about the asked share of the
triangles (plus the rings along the border, kept whole), the full mesh's open border kept and none added (no cracks), no folded slivers,
and skin weights carried to the reduced vertices."""
from __future__ import annotations

import base64

import numpy as np
import pytest
import scipy.sparse

from core.deformation import border_edges
from service.web.mesh_lod import FRACTIONS, reduced_level, reduced_levels


@pytest.fixture(scope="module")
def head():
    from characters import load_character
    return load_character("default")


@pytest.fixture(scope="module")
def levels(head):
    return reduced_levels(head.vertices, head.faces, head.weights)


def test_levels_keep_the_border_and_add_no_crack(head, levels):
    """Each level: about its fraction of the triangles, valid indices, no degenerate or
    repeated triangle, every edge shared by at most two triangles, and exactly the full mesh's
    open border (the lip seam): no crack, no hole."""
    full = len(head.faces)
    assert len(levels) == len(FRACTIONS)
    border = len(border_edges(head.faces))
    assert border > 0                      # the default head is open (a lip seam)
    for fraction, lv in zip(FRACTIONS, levels):
        ix = lv.faces
        assert ix.dtype == np.uint32 and ix.ndim == 2 and ix.shape[1] == 3
        assert ix.max() < len(lv.vertices)
        # the fraction of the simplified part, plus the rings along the border kept whole
        assert fraction - 0.01 < len(ix) / full < fraction + 0.05, (fraction, len(ix))
        assert np.all((ix[:, 0] != ix[:, 1]) & (ix[:, 1] != ix[:, 2]) & (ix[:, 0] != ix[:, 2]))
        assert len(np.unique(np.sort(ix, axis=1), axis=0)) == len(ix)
        e = np.sort(np.concatenate([ix[:, [0, 1]], ix[:, [1, 2]], ix[:, [2, 0]]]), axis=1)
        assert np.unique(e, axis=0, return_counts=True)[1].max() == 2, fraction
        assert len(border_edges(ix)) == border, fraction


def test_levels_stay_on_the_surface(head, levels):
    """A level is the same face: its vertices lie within 2 % of the head's size of the full
    mesh's surface (its nearest vertex, a bound), and it spans the same box."""
    from scipy.spatial import cKDTree
    v = np.asarray(head.vertices, dtype=float)
    size = np.ptp(v, axis=0).max()
    tree = cKDTree(v)
    for lv in levels:
        d, _ = tree.query(lv.vertices)
        assert np.percentile(d, 99) < 0.02 * size, np.percentile(d, 99) / size
        assert np.allclose(lv.vertices.min(axis=0), v.min(axis=0), atol=0.02 * size)
        assert np.allclose(lv.vertices.max(axis=0), v.max(axis=0), atol=0.02 * size)


def test_skin_weights_carried_to_the_reduced_vertices(head, levels):
    """Every reduced vertex has weights summing to 1 over the rig's joints, and its strongest
    joint is one that moves the full mesh's vertices nearest it."""
    from scipy.spatial import cKDTree
    w = scipy.sparse.csr_matrix(head.weights)
    tree = cKDTree(np.asarray(head.vertices, dtype=float))
    for lv in levels:
        assert lv.weights.shape == (len(lv.vertices), w.shape[1])
        sums = np.asarray(lv.weights.sum(axis=1)).ravel()
        used = np.unique(lv.faces)
        assert np.allclose(sums[used], 1.0)
        _, near = tree.query(lv.vertices[used], k=8)
        top = np.asarray(lv.weights[used].argmax(axis=1)).ravel()
        near_w = np.stack([w[near[:, k]].toarray()[np.arange(len(used)), top] for k in range(8)], axis=1)
        assert (near_w.max(axis=1) > 0).mean() > 0.98


def test_character_document_serves_the_levels(head, levels):
    """``/api/character``'s mesh carries each level as the mesh's own arrays (base64)."""
    from service.web.character_json import describe
    mesh = describe("default", head)["mesh"]
    assert [(l["vertices"], l["triangles"]) for l in mesh["lods"]] == [(len(lv.vertices), len(lv.faces)) for lv in levels]
    for served, lv in zip(mesh["lods"], levels):
        ix = np.frombuffer(base64.b64decode(served["indices"]), "<u4").reshape(-1, 3)
        assert np.array_equal(ix, lv.faces)
        w4 = np.frombuffer(base64.b64decode(served["weights4"]), "<f4").reshape(-1, 4)
        assert np.allclose(w4[np.unique(ix)].sum(axis=1), 1.0, atol=1e-5)
        assert len(np.frombuffer(base64.b64decode(served["positions"]), "<f4")) == 3 * len(lv.vertices)


def test_the_inside_level(head):
    """``mesh.inside``: the coarse level an open mesh's inside is drawn from while things move,
    with the same border (no crack)."""
    from service.web.character_json import describe
    from service.web.mesh_lod import INSIDE_FRACTION
    inside = describe("default", head)["mesh"]["inside"]
    assert INSIDE_FRACTION - 0.01 < inside["triangles"] / len(head.faces) < INSIDE_FRACTION + 0.05
    ix = np.frombuffer(base64.b64decode(inside["indices"]), "<u4").reshape(-1, 3)
    assert len(border_edges(ix)) == len(border_edges(head.faces))


def test_bad_input_is_named():
    one = np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match="fraction"):
        reduced_level(np.zeros((3, 3)), one, np.eye(3), 1.5)
    with pytest.raises(ValueError, match=r"\(V, 3\)"):
        reduced_level(np.zeros((3, 2)), one, np.eye(3), 0.5)
    with pytest.raises(ValueError, match="weights have 2 rows for 3 vertices"):
        reduced_level(np.zeros((3, 3)), one, np.eye(2), 0.5)
