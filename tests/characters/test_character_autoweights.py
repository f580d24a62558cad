"""Automatic skin weights and plain-mesh import (generated meshes; the Lee Perry-Smith GLB,
CC-BY 3.0, for a GLB without a skin; the MediaPipe canonical face OBJ, Apache-2.0)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from characters import CharacterFileError, load_character
from characters.autoweights import auto_weights, edge_graph, joint_radii
from characters.mesh_import import read_mesh


@pytest.fixture(scope="module")
def strip():
    """A long thin grid along X (x in [0, 1]), 101 x 5 vertices."""
    xs, ys = np.linspace(0, 1, 101), np.linspace(0, 0.04, 5)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    v = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(X.size).reshape(X.shape)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return v, f


def test_rows_sum_to_one_and_the_root_takes_the_rest(strip):
    v, f = strip
    joints = np.array([[0.5, 0.02, 0], [0.3, 0.02, 0], [0.7, 0.02, 0]])
    w = auto_weights(v, f, joints, [-1, 0, 0], radii={"a": 0.05, "b": 0.05}, names=["r", "a", "b"]).toarray()
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    far = v[:, 0] < 0.3 - 3.7 * 0.05 - 0.005        # beyond the Gaussian's cutoff
    np.testing.assert_allclose(w[far, 0], 1.0)
    near = np.argmin(np.linalg.norm(v - joints[1], axis=1))
    assert w[near, 1] > 0.95


def test_weights_are_smooth_along_the_surface(strip):
    v, f = strip
    joints = np.array([[0.0, 0.02, 0], [0.4, 0.02, 0], [0.6, 0.02, 0]])
    w = auto_weights(v, f, joints, [-1, 0, 0]).toarray()
    row = np.flatnonzero(np.isclose(v[:, 1], 0.02))
    steps = np.abs(np.diff(w[row], axis=0))
    assert steps.max() < 0.1          # spacing 0.01 along a falloff of radius ~0.1
    assert (w[row, 1] > 0).sum() > 10  # a real falloff, not a hard assignment


def test_a_handle_patch_makes_the_weight_flat_at_the_joint(strip):
    """handle_scale: the surface within that fraction of the joint spacing holds 1 (the skin
    that moves with the joint), so the steepest slope next to the joint is gone and the
    falloff beyond stays smooth."""
    v, f = strip
    joints = np.array([[0.0, 0.02, 0], [0.4, 0.02, 0], [0.6, 0.02, 0]])
    row = np.flatnonzero(np.isclose(v[:, 1], 0.02))
    point = auto_weights(v, f, joints, [-1, 0, 0], handle_scale=0.0).toarray()
    patch = auto_weights(v, f, joints, [-1, 0, 0], handle_scale=0.15).toarray()
    near = np.abs(v[row, 0] - 0.4) <= 0.025                    # within 0.15 x the spacing 0.2
    assert near.sum() == 5
    np.testing.assert_array_equal(patch[row[near], 1], 1.0)
    assert point[row[near], 1].min() < 0.95                   # one vertex peaked
    next_to = np.abs(v[row, 0] - 0.4) <= 0.011                 # the joint's vertex and its neighbours
    assert np.abs(np.diff(patch[row[next_to], 1])).max() == 0.0
    assert np.abs(np.diff(patch[row, 1])).max() < 0.1


def test_distance_follows_the_surface_not_straight_lines():
    """A hairpin strip whose two arms are 1 mm apart (like closed lips): a joint on the lower arm
    moves the lower arm only; a separate piece (an eyeball) is not moved at all."""
    t = np.linspace(0.0, 2.0, 201)
    ys = np.linspace(0.0, 0.04, 5)
    T, Y = np.meshgrid(t, ys, indexing="ij")
    x = np.where(T <= 1.0, T, 2.0 - T)
    z = np.where(T <= 1.0, 0.0, 0.001)
    v = np.column_stack([x.ravel(), Y.ravel(), z.ravel()])
    idx = np.arange(T.size).reshape(T.shape)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    ball = trimesh.creation.icosphere(1, radius=0.01)
    v2 = np.concatenate([v, ball.vertices + [0.2, 0.02, 0.02]])
    f2 = np.concatenate([f, ball.faces + len(v)])
    joints = np.array([[0.0, 0.0, -10.0], [0.2, 0.02, 0.0]])
    w = auto_weights(v2, f2, joints, [-1, 0], radii={"lip": 0.05}, names=["root", "lip"]).toarray()
    lower = (T.ravel() < 1.0) & (np.abs(x.ravel() - 0.2) < 0.005)
    upper = (T.ravel() > 1.0) & (np.abs(x.ravel() - 0.2) < 0.005)
    assert w[:len(v)][lower, 1].min() > 0.5
    assert w[:len(v)][upper, 1].max() == 0.0
    assert w[len(v):, 1].max() == 0.0


def test_radii_from_joint_spacing():
    pos = np.array([[0, 0, 0], [1, 0, 0], [1.1, 0, 0], [5, 0, 0]], float)
    r = joint_radii(pos, [-1, 0, 0, 0], radius_scale=1.0)
    np.testing.assert_allclose(r[1:], [0.1, 0.1, 3.9])
    assert r[0] == pytest.approx(np.median(r[1:]))
    r = joint_radii(pos, [-1, 0, 0, 0], radii={"d": 0.5}, names=["a", "b", "c", "d"])
    assert r[3] == 0.5


def test_edge_graph_is_symmetric(strip):
    g = edge_graph(*strip)
    assert abs(g - g.T).max() == 0 and g.nnz > 0


def test_bad_shapes_are_value_errors(strip):
    with pytest.raises(ValueError):
        auto_weights(strip[0], strip[1], np.zeros((2, 2)), [-1, 0])
    with pytest.raises(ValueError):
        auto_weights(strip[0], strip[1], np.zeros((2, 3)), [-1])


# -- mesh import ----------------------------------------------------------------------------

def test_read_mesh_keeps_vertex_order(tmp_path, shared_assets):
    """MediaPipe canonical face (Apache-2.0): OBJ vertex i is landmark i."""
    v, f = read_mesh(shared_assets / "mediapipe" / "canonical_face_model.obj")
    assert v.shape == (468, 3) and f.shape == (898, 3)
    first = [float(x) for x in next(l for l in open(shared_assets / "mediapipe" / "canonical_face_model.obj")
                                    if l.startswith("v ")).split()[1:4]]
    np.testing.assert_allclose(v[0], first)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "face.ply")
    v2, f2 = read_mesh(tmp_path / "face.ply")
    np.testing.assert_allclose(v2, v)
    np.testing.assert_array_equal(f2, f)


def test_read_mesh_errors(tmp_path):
    with pytest.raises(CharacterFileError, match="not found"):
        read_mesh(tmp_path / "none.obj")
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(CharacterFileError):
        read_mesh(tmp_path / "empty.obj")


def test_glb_without_skin_plus_manifest_joints_gets_auto_weights(tmp_path, lee_perry_smith_path):
    """Lee Perry-Smith head (CC-BY 3.0): a GLB with no skin, joints given in the manifest."""
    joints = [{"name": "head", "parent": None, "position": [0, 1, 0]},
              {"name": "nose", "parent": "head", "position": [-0.1, 1.1, 2.58]},
              {"name": "chin", "parent": "head", "position": [-0.1, -0.3, 2.2]}]
    setup = {"format": "sketchx-setup", "version": 1, "name": "two",
             "regions": [{"name": "nose", "joints": ["nose"], "displacement": [0.2, 0.2, 0.2]},
                         {"name": "chin", "joints": ["chin"], "displacement": [0.2, 0.2, 0.2]}]}
    (tmp_path / "two.setup.json").write_text(json.dumps(setup))
    (tmp_path / "lps.character.json").write_text(json.dumps({
        "format": "sketchx-character", "version": 1, "name": "lps",
        "mesh": {"path": str(lee_perry_smith_path)}, "rig": {"joints": joints},
        "weights": "auto", "setup": "two.setup.json"}))
    c = load_character(tmp_path / "lps.character.json")
    assert c.vertices.shape == (9279, 3) and len(c.rig) == 3
    w = c.weights.toarray()
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-9)
    tip = np.argmin(np.linalg.norm(c.vertices - [-0.1, 1.1, 2.58], axis=1))
    assert w[tip, 1] > 0.5 and w[tip, 1] > 10 * w[tip, 2]
    back = c.vertices[:, 2] < -1.0
    np.testing.assert_allclose(w[back, 0], 1.0)
    # the manifest's auto options reach auto_weights: handle_scale 0 holds the joint's vertex alone
    (tmp_path / "lps.character.json").write_text(json.dumps({
        "format": "sketchx-character", "version": 1, "name": "lps",
        "mesh": {"path": str(lee_perry_smith_path)}, "rig": {"joints": joints},
        "weights": {"auto": {"handle_scale": 0.0}}, "setup": "two.setup.json"}))
    point = load_character(tmp_path / "lps.character.json").weights.toarray()
    np.testing.assert_array_equal(point, auto_weights(c.vertices, c.faces, c.rig.rest_positions, c.rig.parents,
                                                      names=c.rig.joint_names, handle_scale=0.0).toarray())
