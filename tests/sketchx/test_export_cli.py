"""``sketchx export SOURCE``: sessions (tablet captures, JSON lines, recordings) to glTF, keeping the
source document. Assets: the Lee Perry-Smith head (CC-BY 3.0), the Wacom PenPartner hid-recorder
capture (ODbL), the Intuos4 evemu capture (MIT), CesiumMan (CC-BY 4.0)."""
import json
import subprocess
import sys

import numpy as np
import pygltflib
import pytest

from characters.gltf_import import GltfDocument, read_joint_tracks
from sketchx.cli import main
from tests.characters.test_gltf_export import assert_valid, gltf_validator  # noqa: F401  (fixture)
from tests.conftest import ROOT

DEMO = ROOT / "sketchx" / "data" / "demo_session.jsonl"


@pytest.fixture(scope="module")
def lps_manifest(lee_perry_smith_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("lps")
    assert main(["character", "init", str(lee_perry_smith_path), "--out", str(out), "--name", "lps"]) == 0
    return out / "lps.character.json"


def _accessor_bytes(gltf, blob, index):
    return GltfDocument("<loaded>", gltf).accessor(index).tobytes()


def test_tablet_capture_to_lee_perry_smith_glb_in_one_command(tmp_path, shared_assets, lps_manifest,
                                                              lee_perry_smith_path, gltf_validator):
    """The "done when" of issue 11: a real tablet capture becomes a glTF animation on the Lee
    Perry-Smith head in one command (a real process), with the source's texture coordinates,
    normals, material and nodes kept and no validator error."""
    capture = shared_assets / "tablets" / "hid" / "Wacom-PenPartner.hidrecord.txt"
    out = tmp_path / "pen.glb"
    run = subprocess.run([sys.executable, "-m", "sketchx", "export", str(capture), "--character",
                          str(lps_manifest), "--out", str(out), "--fps", "24"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "sampled from" in run.stderr and "built from LeePerrySmith.glb" in run.stderr
    assert_valid(gltf_validator(out))

    src = pygltflib.GLTF2().load(str(lee_perry_smith_path))
    got = pygltflib.GLTF2().load(str(out))
    sblob, gblob = src.binary_blob(), got.binary_blob()
    sp, gp = src.meshes[0].primitives[0], got.meshes[0].primitives[0]
    for attr in ("POSITION", "NORMAL", "TEXCOORD_0"):
        assert getattr(gp.attributes, attr) is not None, attr
        assert _accessor_bytes(got, gblob, getattr(gp.attributes, attr)) == \
            _accessor_bytes(src, sblob, getattr(sp.attributes, attr)), attr
    assert _accessor_bytes(got, gblob, gp.indices) == _accessor_bytes(src, sblob, sp.indices)
    assert gp.material == sp.material and got.materials[0].to_dict() == src.materials[0].to_dict()
    assert [n.name for n in got.nodes[:3]] == ["Camera", "Lamp", "LeePerrySmith"]
    assert got.nodes[0].translation == src.nodes[0].translation
    assert got.nodes[2].skin == 0 and gp.attributes.JOINTS_0 is not None
    tracks = read_joint_tracks(out)
    assert tracks.channels == 29 and len(got.animations) == 1
    assert np.allclose(np.diff(tracks.times[:-1]), 1 / 24, atol=1e-6)
    moved = np.linalg.norm(tracks.positions - tracks.positions[0], axis=2).max(axis=0)
    assert (moved > 1e-3).sum() >= 3                       # the pen's strokes moved some regions


def test_session_keys_are_the_animation_else_the_pose_stream(tmp_path, capsys):
    """The demo session set no keys: its pose stream is sampled. The same session with two
    set_key commands exports those keys; --keys-only refuses a session without keys."""
    lines = DEMO.read_text().splitlines()
    out = tmp_path / "stream.glb"
    assert main(["export", str(DEMO), "--out", str(out), "--fps", "20"]) == 0
    assert "sampled from 456 poses" in capsys.readouterr().err
    stream = read_joint_tracks(out)
    assert len(stream.times) == 92 and stream.times[0] == 0.0       # 4.538 s at 20 fps, last pose kept

    assert main(["export", str(DEMO), "--out", str(tmp_path / "k.glb"), "--keys-only"]) == 2
    assert "set no keys" in capsys.readouterr().err

    def key(t, at):
        return json.dumps({"kind": "command", "command": "set_key", "time": at, "t": t})
    keyed = tmp_path / "keyed.jsonl"
    keyed.write_text("\n".join([key(0.0, 0.0), *lines, key(9.0, 2.0)]) + "\n")
    out = tmp_path / "keys.glb"
    assert main(["export", str(keyed), "--out", str(out), "--fps", "10", "--keys-only"]) == 0
    assert "from the session's 2 keys" in capsys.readouterr().err
    keys = read_joint_tracks(out)
    assert len(keys.times) == 21 and keys.times[-1] == pytest.approx(2.0)
    assert np.allclose(keys.positions[0], keys.node_positions)     # the first key is the rest pose
    assert np.allclose(keys.positions[-1], stream.positions[-1], atol=1e-5)


def test_evemu_capture_and_recording_export_validate(tmp_path, shared_assets, gltf_validator, capsys):
    capture = shared_assets / "tablets" / "evemu" / "Wacom-Intuos4-6x9.stylus-drag.events"
    rec = tmp_path / "drag.sxrec"
    assert main(["recording", "import", str(capture), "--character", "default", "--out", str(rec)]) == 0
    a, b = tmp_path / "a.glb", tmp_path / "b.glb"
    assert main(["export", str(capture), "--out", str(a)]) == 0
    assert main(["export", str(rec), "--out", str(b)]) == 0
    ta, tb = read_joint_tracks(a), read_joint_tracks(b)
    assert np.array_equal(ta.times, tb.times) and np.array_equal(ta.positions, tb.positions)
    assert np.abs(ta.positions - ta.positions[0]).max() > 1e-3
    reports = gltf_validator(a, b)
    assert_valid(reports[str(a)])


def test_world_strokes_drawn_on_an_unknown_character_are_refused(tmp_path, lps_manifest, capsys):
    events = [json.loads(x) for x in DEMO.read_text().splitlines()]
    for e in events:
        e["character"] = "bob"
    src = tmp_path / "bob.jsonl"
    src.write_text("\n".join(json.dumps(e) for e in events) + "\n")
    assert main(["export", str(src), "--character", str(lps_manifest), "--out", str(tmp_path / "x.glb")]) == 2
    err = capsys.readouterr().err
    assert "drawn as world rays on character 'bob'" in err and "stroke 7 (mesh" in err
    assert not (tmp_path / "x.glb").exists()
    assert main(["replay", str(src), "--character", str(lps_manifest), "--out", str(tmp_path / "p.jsonl")]) == 2
    assert "drawn as world rays on character 'bob'" in capsys.readouterr().err     # replay: the same rule
    assert main(["export", str(src), "--character", str(lps_manifest), "--drawn-on", "default",
                 "--out", str(tmp_path / "x.glb")]) == 0
    assert "retargeted from 'default'" in capsys.readouterr().err


def test_textured_skin_keeps_its_image(tmp_path, shared_assets, gltf_validator):
    """CesiumMan (a textured skin): exported from its own document, the image bytes, sampler,
    texture, material and UVs come back as they were; its skin's joint nodes are the joints."""
    from characters import load_character
    from characters.gltf_export import export_positions
    path = shared_assets / "gltf-skins" / "CesiumMan.glb"
    c = load_character(path)
    times = np.array([0.0, 0.5])
    pos = c.rig.rest_positions[None] + np.array([[0.0], [0.01]])[:, :, None] * np.ones(3)
    out = export_positions(tmp_path / "man.glb", c, times, pos)
    assert_valid(gltf_validator(out))
    src, got = pygltflib.GLTF2().load(str(path)), pygltflib.GLTF2().load(str(out))
    img = lambda g: (lambda v: g.binary_blob()[v.byteOffset or 0:(v.byteOffset or 0) + v.byteLength])(
        g.bufferViews[g.images[0].bufferView])
    assert img(got) == img(src) and got.images[0].mimeType == src.images[0].mimeType
    assert [t.to_dict() for t in got.textures] == [t.to_dict() for t in src.textures]
    assert got.materials[0].to_dict() == src.materials[0].to_dict()
    uv = lambda g: GltfDocument("<loaded>", g).accessor(g.meshes[0].primitives[0].attributes.TEXCOORD_0).tobytes()
    assert uv(got) == uv(src)
    assert got.skins[0].joints == src.skins[0].joints
    assert [n.name for n in got.nodes] == [n.name for n in src.nodes]
    tracks = read_joint_tracks(out)
    assert np.abs(tracks.positions - pos).max() < 1e-5
