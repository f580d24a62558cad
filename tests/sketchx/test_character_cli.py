"""``sketchx character check / show / init``, in-process through ``sketchx.cli.main`` and once as
a real subprocess. Assets: Lee Perry-Smith head (CC-BY 3.0), Fox.glb (CC0 mesh / CC-BY 4.0 rig),
MediaPipe canonical face (Apache-2.0)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from characters import load_character
from sketchx.cli import main

CONTRACT = {"name", "mesh", "joints", "regions", "canvases"}


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("SKETCHX_CACHE_DIR", str(d))
    return d


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_check_default(capsys):
    rc, out, _ = run(capsys, "character", "check", "default")
    assert rc == 0
    assert "default: ok" in out and "29 (roots: head; 28 in regions)" in out
    assert "regions    11: brow_r(3)" in out and "canvases   12" in out and "triangles" in out and "bounds" in out


def test_check_a_skinned_glb(capsys, shared_assets):
    rc, out, _ = run(capsys, "character", "check", str(shared_assets / "gltf-skins" / "Fox.glb"))
    assert rc == 0 and "24 (roots: _rootJoint" in out and "576 triangles" in out


def test_show_json_contract_for_the_default(capsys, cache, default_character):
    rc, out, _ = run(capsys, "character", "show", "default", "--json")
    assert rc == 0
    d = json.loads(out)
    assert CONTRACT <= set(d) and d["name"] == "default"
    c = default_character
    mesh = trimesh.load(d["mesh"]["path"], process=False)
    assert d["mesh"]["path"].startswith(str(cache))
    assert d["mesh"]["triangles"] == len(c.faces) == len(mesh.faces)
    np.testing.assert_array_equal(np.asarray(mesh.vertices), c.vertices)
    assert [j["name"] for j in d["joints"]] == list(c.rig.joint_names)
    assert d["joints"][0]["parent"] is None and d["joints"][1]["parent"] == "head"
    np.testing.assert_allclose([j["rest"] for j in d["joints"]], c.rig.rest_positions)
    for r, region in zip(d["regions"], c.setup.regions):
        assert set(r) >= {"name", "joints", "displacement", "rest_box", "deformation_space"}
        assert r["joints"] == list(region.joints)
        rest = c.rig.rest_positions[c.region_joint_indices(region.name)]
        np.testing.assert_allclose(r["rest_box"], [rest.min(axis=0), rest.max(axis=0)])
        np.testing.assert_allclose(r["deformation_space"],
                                   [np.array(r["rest_box"][0]) - r["displacement"],
                                    np.array(r["rest_box"][1]) + r["displacement"]])
    front = [cv for cv in d["canvases"] if cv["name"] == "brow_r"][0]
    assert front["view"] == [0.0, 0.0, -1.0] and front["region"] == "brow_r" and len(front["rect"]) == 4
    # deterministic: the same mesh gives the same cache file
    rc, again, _ = run(capsys, "character", "show", "default", "--json")
    assert json.loads(again)["mesh"]["path"] == d["mesh"]["path"]


def test_show_table(capsys):
    rc, out, _ = run(capsys, "character", "show", "default")
    assert rc == 0 and "joints:" in out and "brow_r_outer" in out and "regions:" in out


def test_init_auto_face_rig_then_check_and_show(capsys, tmp_path, lee_perry_smith_path):
    out_dir = tmp_path / "lps"
    rc, out, _ = run(capsys, "character", "init", str(lee_perry_smith_path), "--out", str(out_dir),
                     "--name", "lee-perry-smith")
    assert rc == 0 and "auto_face_rig" in out
    manifest = out_dir / "lee-perry-smith.character.json"
    assert manifest.is_file() and (out_dir / "lee-perry-smith-face.setup.json").is_file()
    doc = json.loads(manifest.read_text())
    assert doc["weights"]["auto"]["radii"]["jaw"] > 0 and not os.path.isabs(doc["mesh"]["path"])
    rc, out, _ = run(capsys, "character", "check", str(manifest))
    assert rc == 0 and "17684 triangles" in out and "regions    11" in out
    rc, out, _ = run(capsys, "character", "show", str(manifest), "--json")
    d = json.loads(out)
    assert [r["name"] for r in d["regions"]][:3] == ["brow_r", "brow_l", "lid_r"]
    # the written files describe the same character auto_face_rig builds
    from characters.autorig import lee_perry_smith_character
    c, ref = load_character(manifest), lee_perry_smith_character(lee_perry_smith_path)
    np.testing.assert_allclose(c.rig.rest_positions, ref.rig.rest_positions)
    assert abs(c.weights - ref.weights).max() < 1e-12
    # refuses to overwrite without --force
    rc, _, err = run(capsys, "character", "init", str(lee_perry_smith_path), "--out", str(out_dir),
                     "--name", "lee-perry-smith")
    assert rc == 2 and "exists" in err
    rc, _, _ = run(capsys, "character", "init", str(lee_perry_smith_path), "--out", str(out_dir),
                   "--name", "lee-perry-smith", "--force")
    assert rc == 0


def test_init_with_joints_proposes_regions(capsys, tmp_path, shared_assets, default_character):
    joints = {"joints": [{"name": n, "parent": None if p < 0 else default_character.rig.joint_names[p],
                          "position": default_character.rig.rest_positions[k].tolist()}
                         for k, (n, p) in enumerate(zip(default_character.rig.joint_names,
                                                        default_character.rig.parents))]}
    (tmp_path / "joints.json").write_text(json.dumps(joints))
    mesh = tmp_path / "head.ply"
    trimesh.Trimesh(default_character.vertices, default_character.faces, process=False).export(mesh)
    rc, out, _ = run(capsys, "character", "init", str(mesh), "--joints", str(tmp_path / "joints.json"),
                     "--out", str(tmp_path / "out"))
    assert rc == 0 and "region mouth_corners    mouth_corner_r mouth_corner_l" in out
    c = load_character(tmp_path / "out" / "head.character.json")
    assert [(r.name, r.joints) for r in c.setup.regions] == \
           [(r.name, r.joints) for r in default_character.setup.regions]


def test_errors_are_one_line_naming_the_file(capsys, tmp_path):
    bad = tmp_path / "bad.character.json"
    bad.write_text('{"format": "sketchx-character",\n "version": 1\n "name": "x"}')
    rc, out, err = run(capsys, "character", "check", str(bad))
    assert rc == 2 and str(bad) in err and "line 3" in err and len(err.strip().splitlines()) == 1
    rc, _, err = run(capsys, "character", "show", str(tmp_path / "missing.json"), "--json")
    assert rc == 2 and "missing.json" in err and "not found" in err
    rc, _, err = run(capsys, "character", "init", str(tmp_path / "none.obj"))
    assert rc == 2 and "none.obj" in err


def test_show_json_as_a_real_subprocess(tmp_path, cache):
    env = dict(os.environ, SKETCHX_CACHE_DIR=str(cache))
    p = subprocess.run([sys.executable, "-m", "sketchx.cli", "character", "show", "default", "--json"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert CONTRACT <= set(d) and len(d["joints"]) == 29 and len(d["regions"]) == 11
    assert os.path.isfile(d["mesh"]["path"])


def test_init_makehuman_face(capsys, tmp_path, shared_assets):
    """MakeHuman base mesh + default rig (CC0): init builds the face character and saves it."""
    mh = shared_assets / "makehuman"
    rc, out, _ = run(capsys, "character", "init", str(mh / "base.obj"), "--joints", str(mh / "rig.default.json"),
                     "--out", str(tmp_path / "mh"))
    assert rc == 0 and "MakeHuman face bones" in out and "region lip_upper        oris03.R oris05 oris03.L" in out
    names = sorted(p.name for p in (tmp_path / "mh").iterdir())
    assert names == ["makehuman-face.character.json", "makehuman-face.ply", "makehuman-face.setup.json",
                     "makehuman-face.weights.npz"]
    from characters.makehuman import makehuman_face
    c, ref = load_character(tmp_path / "mh" / "makehuman-face.character.json"), makehuman_face(mh)
    assert c.rig_hash() == ref.rig_hash() and c.setup_hash() == ref.setup_hash()
    rc, out, _ = run(capsys, "character", "check", str(tmp_path / "mh" / "makehuman-face.character.json"))
    assert rc == 0 and "regions    11: brow_r(2)" in out


def test_init_on_a_skinned_gltf_keeps_its_skin_and_proposes_regions_from_its_bones(tmp_path, shared_assets, capsys):
    """Every Khronos sample skin (CesiumMan, Fox, RiggedSimple: CC-BY 4.0; SimpleSkin: CC0):
    ``character init --bones`` writes ``"rig": {"from": "skin"}`` and the skin's weights, and
    regions proposed from the bones' names and positions; the character loads with the file's
    own rig. (Without ``--bones`` a body gets a face or a refusal: tests/characters/test_bodyrig.py.)"""
    for path in sorted((shared_assets / "gltf-skins").glob("*.gl*")):
        out = tmp_path / path.stem
        assert main(["character", "init", str(path), "--out", str(out), "--bones"]) == 0
        said = capsys.readouterr().out
        assert "the file's own skin kept" in said
        manifest = out / f"{path.stem}.character.json"
        doc = json.loads(manifest.read_text())
        assert doc["rig"] == {"from": "skin"} and doc["weights"] == {"from": "skin"}
        made, bare = load_character(manifest), load_character(path)
        assert made.rig.joint_names == bare.rig.joint_names
        assert np.array_equal(made.rig.rest_world, bare.rig.rest_world)
        assert np.array_equal(made.vertices, bare.vertices)
        assert (made.weights != bare.weights).nnz == 0
        assert made.setup.regions and all(j in made.rig.joint_names for r in made.setup.regions for j in r.joints)
        assert main(["character", "check", str(manifest)]) == 0
        capsys.readouterr()
    cesium = load_character(tmp_path / "CesiumMan" / "CesiumMan.character.json")
    names = {r.name: r.joints for r in cesium.setup.regions}
    assert "skeleton_arm_joint_r" in names and "skeleton_arm_joint_l" in names     # sides by name
