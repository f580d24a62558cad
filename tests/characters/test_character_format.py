"""The character format: manifest + setup reader and writer, round trips and every bad input.

Uses a small generated sphere (no third-party assets) and the built-in default character.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse
import trimesh

from core.character import Character, Rig, Setup
from characters import CharacterFileError, load_character
from characters import format as fmt


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    return np.asarray(m.vertices), np.asarray(m.faces)


JOINTS = [
    {"name": "root", "parent": None, "position": [0.0, 0.0, 0.0]},
    {"name": "a_r", "parent": "root", "position": [-0.05, 0.05, 0.08]},
    {"name": "a_l", "parent": "root", "position": [0.05, 0.05, 0.08]},
    {"name": "b", "parent": "root", "matrix": [[1, 0, 0, 0], [0, 1, 0, -0.05], [0, 0, 1, 0.08], [0, 0, 0, 1]]},
]
SETUP = {
    "format": "sketchx-setup", "version": 1, "name": "tiny",
    "regions": [{"name": "top", "joints": ["a_r", "a_l"], "displacement": [0.01, 0.01, 0.01]},
                {"name": "bottom", "joints": ["b"], "displacement": [0.02, 0.02, 0.0]}],
    "canvases": [{"name": "top", "region": "top", "rect": [0.1, 0.5, 0.9, 0.9], "view": [0, 0, -1], "up": [0, 1, 0]},
                 {"name": "bottom", "region": "bottom", "rect": [0.3, 0.1, 0.7, 0.4]}],
    "layout": {"aspect": 1.0},
}


def write_tiny(tmp_path, sphere, *, manifest=None, setup=None, weights="auto"):
    """A sphere OBJ + manifest + setup in tmp_path; returns the manifest path."""
    v, f = sphere
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "ball.obj")
    doc = {"format": "sketchx-character", "version": 1, "name": "tiny", "mesh": {"path": "ball.obj"},
           "rig": {"joints": JOINTS}, "weights": weights, "setup": "tiny.setup.json"}
    doc.update(manifest or {})
    (tmp_path / "tiny.setup.json").write_text(json.dumps(setup or SETUP))
    p = tmp_path / "tiny.character.json"
    p.write_text(json.dumps(doc))
    return p


def test_reads_a_manifest_with_an_obj_inline_joints_and_auto_weights(tmp_path, sphere):
    c = load_character(write_tiny(tmp_path, sphere))
    assert c.name == "tiny" and len(c.vertices) == len(sphere[0]) and len(c.faces) == len(sphere[1])
    assert c.rig.joint_names == ("root", "a_r", "a_l", "b")
    assert c.rig.parents.tolist() == [-1, 0, 0, 0]
    np.testing.assert_allclose(c.rig.rest_positions[3], [0, -0.05, 0.08])
    np.testing.assert_allclose(np.asarray(c.weights.sum(axis=1)).ravel(), 1.0, atol=1e-9)
    assert [r.name for r in c.setup.regions] == ["top", "bottom"]
    assert c.setup.region("top").joints == ("a_r", "a_l")
    np.testing.assert_allclose(c.setup.canvas("bottom").view, [0, 0, -1])
    assert c.metadata["layout"] == {"aspect": 1.0}


def test_save_then_load_round_trips_exactly(tmp_path, sphere):
    (tmp_path / "src").mkdir()
    c = load_character(write_tiny(tmp_path / "src", sphere))
    manifest = fmt.save_character(c, tmp_path / "out")
    assert manifest == tmp_path / "out" / "tiny.character.json"
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["tiny.character.json", "tiny.ply", "tiny.setup.json", "tiny.weights.npz"]
    d = load_character(manifest)
    np.testing.assert_array_equal(d.vertices, c.vertices)
    np.testing.assert_array_equal(d.faces, c.faces)
    assert abs(d.weights - c.weights).max() == 0
    assert d.rig_hash() == c.rig_hash() and d.setup_hash() == c.setup_hash()
    np.testing.assert_array_equal(d.rig.rest_world, c.rig.rest_world)
    for r, s in zip(c.setup.regions, d.setup.regions):
        np.testing.assert_array_equal(r.displacement, s.displacement)
    assert d.metadata["layout"] == {"aspect": 1.0}
    # the mesh file is an ordinary PLY that trimesh reads vertex for vertex
    m = trimesh.load(tmp_path / "out" / "tiny.ply", process=False)
    np.testing.assert_array_equal(np.asarray(m.vertices), c.vertices)


def test_default_character_round_trips(tmp_path, default_character):
    manifest = fmt.save_character(default_character, tmp_path / "default.character.json")
    d = load_character(manifest)
    assert d.rig_hash() == default_character.rig_hash()
    assert d.setup_hash() == default_character.setup_hash()
    assert abs(d.weights - default_character.weights).max() == 0
    # a second character on the same setup shares the setup file
    assert (tmp_path / f"{default_character.setup.name}.setup.json").is_file()


def test_weights_from_an_npz_sidecar_and_inline(tmp_path, sphere):
    v, f = sphere
    V = len(v)
    w = scipy.sparse.csr_matrix((np.ones(V), (np.arange(V), np.zeros(V, dtype=int))), shape=(V, 4))
    fmt._write_npz(tmp_path / "w.npz", w, ("root", "a_r", "a_l", "b"))
    c = load_character(write_tiny(tmp_path, sphere, weights={"path": "w.npz"}))
    assert c.weights[:, 0].sum() == V
    inline = {"inline": {"vertex": list(range(V)) * 2, "joint": ["root"] * V + ["b"] * V, "weight": [0.5] * (2 * V)}}
    c = load_character(write_tiny(tmp_path, sphere, weights=inline))
    np.testing.assert_allclose(c.weights.toarray()[:, [0, 3]], 0.5)


def test_weights_auto_options(tmp_path, sphere):
    wide = load_character(write_tiny(tmp_path, sphere, weights={"auto": {"radii": {"b": 0.2}}}))
    narrow = load_character(write_tiny(tmp_path, sphere, weights={"auto": {"radii": {"b": 0.01}}}))
    assert wide.weights[:, 3].sum() > narrow.weights[:, 3].sum()


def _err(path) -> CharacterFileError:
    with pytest.raises(CharacterFileError) as e:
        load_character(path)
    return e.value


def test_malformed_json_names_line_and_column(tmp_path, sphere):
    p = write_tiny(tmp_path, sphere)
    p.write_text('{\n  "format": "sketchx-character",\n  "version": 1,,\n}')
    e = _err(p)
    assert e.path == str(p) and "line 3, column" in e.problem


def test_missing_mesh(tmp_path, sphere):
    e = _err(write_tiny(tmp_path, sphere, manifest={"mesh": {"path": "nope.obj"}}))
    assert e.field == "mesh.path" and "not found" in e.problem and "nope.obj" in e.problem


def test_wrong_format_and_version(tmp_path, sphere):
    e = _err(write_tiny(tmp_path, sphere, manifest={"version": 2}))
    assert e.field == "version" and "2" in e.problem
    e = _err(write_tiny(tmp_path, sphere, manifest={"format": "something"}))
    assert e.field == "format"
    e = _err(tmp_path / "tiny.setup.json")
    assert e.field == "format" and "setup file" in e.problem


def _setup_with(**change):
    s = json.loads(json.dumps(SETUP))
    for k, v in change.items():
        s[k] = v
    return s


@pytest.mark.parametrize("regions, field, words", [
    ([{"name": "top", "joints": ["a_r", "zz"], "displacement": [0, 0, 0]}], "regions[0].joints[1]", "unknown joint 'zz'"),
    ([{"name": "top", "joints": ["a_r", "a_l"], "displacement": [0, 0, 0]},
      {"name": "bottom", "joints": ["b", "a_l"], "displacement": [0, 0, 0]}], "regions[1].joints[1]", "two regions"),
    ([{"name": "top", "joints": [], "displacement": [0, 0, 0]}], "regions[0].joints", "empty"),
    ([{"name": "top", "joints": ["a_r"], "displacement": [0, -1, 0]}], "regions[0].displacement[1]", "must be >= 0"),
    ([{"name": "top", "joints": ["a_r"]}], "regions[0].displacement", "missing"),
])
def test_bad_regions_name_the_setup_file_and_field(tmp_path, sphere, regions, field, words):
    e = _err(write_tiny(tmp_path, sphere, setup=_setup_with(regions=regions, canvases=[])))
    assert e.path == str(tmp_path / "tiny.setup.json")
    assert e.field == field and words in e.problem


@pytest.mark.parametrize("canvas, field, words", [
    ({"name": "c", "rect": [0, 0, 1, 1]}, "canvases[0].region", "has no region"),
    ({"name": "c", "region": "elsewhere", "rect": [0, 0, 1, 1]}, "canvases[0].region", "does not define"),
    ({"name": "c", "region": "top", "rect": [0.5, 0, 0.2, 1]}, "canvases[0].rect", "x1 > x0"),
    ({"name": "c", "region": "top", "rect": [0, 0, 1, 1], "view": [0, 1, 0], "up": [0, 1, 0]}, "canvases[0]", "parallel"),
])
def test_bad_canvases(tmp_path, sphere, canvas, field, words):
    e = _err(write_tiny(tmp_path, sphere, setup=_setup_with(canvases=[canvas])))
    assert e.field == field and words in e.problem


def test_weights_that_do_not_sum_to_one(tmp_path, sphere):
    V = len(sphere[0])
    inline = {"inline": {"vertex": list(range(V)), "joint": ["root"] * V, "weight": [0.7] * V}}
    e = _err(write_tiny(tmp_path, sphere, weights=inline))
    assert e.field == "weights.inline" and "don't sum to 1" in e.problem and "vertex 0" in e.problem
    w = scipy.sparse.csr_matrix(np.full((V, 4), 0.3))
    fmt._write_npz(tmp_path / "w.npz", w, ("root", "a_r", "a_l", "b"))
    e = _err(write_tiny(tmp_path, sphere, weights={"path": "w.npz"}))
    assert e.path == str(tmp_path / "w.npz") and "don't sum to 1" in e.problem


def test_npz_with_other_joints_is_rejected(tmp_path, sphere):
    V = len(sphere[0])
    w = scipy.sparse.csr_matrix((np.ones(V), (np.arange(V), np.zeros(V, dtype=int))), shape=(V, 4))
    fmt._write_npz(tmp_path / "w.npz", w, ("root", "x", "y", "z"))
    e = _err(write_tiny(tmp_path, sphere, weights={"path": "w.npz"}))
    assert e.field == "joints"


def test_bad_rig_entries(tmp_path, sphere):
    bad = [dict(JOINTS[0]), {"name": "a_r", "parent": "ghost", "position": [0, 0, 0]}]
    e = _err(write_tiny(tmp_path, sphere, manifest={"rig": {"joints": bad}}))
    assert e.field == "rig.joints[1].parent" and "ghost" in e.problem
    bad = [dict(JOINTS[0]), {"name": "a_r", "parent": "root", "position": [0, float("nan"), 0]}]
    p = write_tiny(tmp_path, sphere, manifest={"rig": {"joints": bad}})
    e = _err(p)
    assert e.field == "rig.joints[1].position[1]" and e.problem == "not a finite number (nan)"
    bad = [dict(JOINTS[0]), {"name": "a_r", "parent": "root"}]
    assert _err(write_tiny(tmp_path, sphere, manifest={"rig": {"joints": bad}})).field == "rig.joints[1]"
    e = _err(write_tiny(tmp_path, sphere, manifest={"weights": {"from": "skin"}}))
    assert e.field == "weights" and "skin" in e.problem


def test_core_validation_errors_come_back_with_the_path(tmp_path, sphere):
    selfish = [{"name": "root", "parent": "root", "position": [0, 0, 0]}] + JOINTS[1:]
    e = _err(write_tiny(tmp_path, sphere, manifest={"rig": {"joints": selfish}}))
    assert e.path == str(tmp_path / "tiny.character.json") and "own parent" in e.problem


def test_a_failed_save_leaves_nothing_behind(tmp_path, sphere, monkeypatch):
    c = load_character(write_tiny(tmp_path, sphere))
    out = tmp_path / "out"

    def broken(path, *a):
        with open(path, "wb") as fh:
            fh.write(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(fmt, "_write_npz", broken)
    with pytest.raises(OSError):
        fmt.save_character(c, out)
    assert list(out.iterdir()) == []


def test_a_failed_save_keeps_the_previous_files(tmp_path, sphere, monkeypatch):
    c = load_character(write_tiny(tmp_path, sphere))
    manifest = fmt.save_character(c, tmp_path / "out")
    before = {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()}
    monkeypatch.setattr(fmt, "setup_to_dict", lambda *a: (_ for _ in ()).throw(OSError("boom")))
    with pytest.raises(OSError):
        fmt.save_character(c, manifest)
    assert {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()} == before


def test_setup_reader_and_writer_side_by_side(tmp_path):
    p = tmp_path / "s.setup.json"
    p.write_text(json.dumps(SETUP))
    setup, layout = fmt.load_setup_file(p)
    out = tmp_path / "again.setup.json"
    out.write_text(json.dumps(fmt.setup_to_dict(setup, layout)))
    again, layout2 = fmt.load_setup_file(out)
    assert fmt.setup_to_dict(again, layout2) == fmt.setup_to_dict(setup, layout)
    assert layout2 == {"aspect": 1.0}


def test_a_glb_without_a_skin_needs_the_manifest(shared_assets):
    """Lee Perry-Smith head (CC-BY 3.0) has no rig: loading the .glb alone is a clear error."""
    e = _err(shared_assets / "lee-perry-smith" / "LeePerrySmith.glb")
    assert e.field == "skins" and "no skinned mesh" in e.problem


def test_character_types_come_from_core(tmp_path, sphere):
    c = load_character(write_tiny(tmp_path, sphere))
    assert isinstance(c, Character) and isinstance(c.rig, Rig) and isinstance(c.setup, Setup)


def test_a_skinned_glb_round_trips_with_rotated_joints(tmp_path, shared_assets):
    """CesiumMan (CC-BY 4.0, Cesium): joints with rotations are written as matrices."""
    c = load_character(shared_assets / "gltf-skins" / "CesiumMan.glb")
    manifest = fmt.save_character(c, tmp_path)
    doc = json.loads(manifest.read_text())
    assert any("matrix" in j for j in doc["rig"]["joints"])
    d = load_character(manifest)
    np.testing.assert_array_equal(d.rig.rest_world, c.rig.rest_world)
    np.testing.assert_array_equal(d.vertices, c.vertices)
    assert d.rig.joint_names == c.rig.joint_names and (d.rig.parents == c.rig.parents).all()
    assert abs(d.weights - c.weights).max() == 0


def test_hinges_round_trip_with_the_default_character(tmp_path, default_character):
    manifest = fmt.save_character(default_character, tmp_path / "default.character.json")
    doc = json.loads((tmp_path / f"{default_character.setup.name}.setup.json").read_text())
    assert doc["hinges"][0]["joint"] == "jaw" and doc["hinges"][0]["limits"] == pytest.approx([-4.0, 28.0])
    assert doc["hinges"][0]["follows"] == ["mouth_corner_r", "mouth_corner_l"] and doc["hinges"][0]["follow"] == 0.3
    assert "follows" not in doc["hinges"][1]                     # a lid: nothing follows it
    h, again = default_character.setup.hinges[0], load_character(manifest).setup.hinges[0]
    assert (again.joint, again.carries, again.follows, again.follow) == (h.joint, h.carries, h.follows, h.follow)
    np.testing.assert_array_equal(again.pivot, h.pivot)
    np.testing.assert_array_equal(again.axis, h.axis)
    np.testing.assert_allclose(again.limits, h.limits, rtol=1e-15)


@pytest.mark.parametrize("hinge, field, words", [
    ({"joint": "zz", "pivot": [0, 0, 0], "axis": [1, 0, 0]}, "hinges[0].joint", "in no region"),
    ({"joint": "a_r", "axis": [1, 0, 0]}, "hinges[0].pivot", "expected [x, y, z]"),
    ({"joint": "a_r", "pivot": [0, 0, 0], "axis": [0, 0, 0]}, "hinges[0]", "zero-length"),
    ({"joint": "a_r", "pivot": [0, 0, 0], "axis": [1, 0, 0], "limits": [5, 30]}, "hinges[0].limits", "lo <= 0"),
    ({"joint": "a_r", "pivot": [0, 0, 0], "axis": [1, 0, 0], "carries": ["nope"]}, "hinges[0].carries[0]", "unknown joint"),
    ({"joint": "a_r", "pivot": [0, 0, 0], "axis": [1, 0, 0], "follows": ["nope"]}, "hinges[0].follows[0]", "unknown joint"),
    ({"joint": "a_r", "pivot": [0, 0, 0], "axis": [1, 0, 0], "follow": 1.5}, "hinges[0].follow", "in [0, 1]"),
    ({"joint": "a_r", "pivot": [0, 0, 0], "axis": [1, 0, 0], "follows": ["a_r"], "follow": 0.5}, "hinges[0]",
     "listed twice, carried or the hinge itself"),
])
def test_bad_hinges_name_the_field(tmp_path, sphere, hinge, field, words):
    e = _err(write_tiny(tmp_path, sphere, setup=_setup_with(hinges=[hinge])))
    assert e.field == field and words in e.problem, (e.field, e.problem)
