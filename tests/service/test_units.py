"""Units (issue 11): the manifest states metres per unit (glTF: 1; OBJ/PLY: given or guessed and
printed); positions on the wire are character units and every pose frame and snapshot carries
``units``, the metres per unit. On the Lee Perry-Smith head (CC-BY 3.0), as its glTF and as an OBJ."""
import json

import numpy as np
import pytest
import trimesh

from characters import CharacterFileError, load_character
from characters.format import save_character
from service.client import LocalServer
from sketchx.cli import main

from .server_helpers import stroke_events, take


@pytest.fixture(scope="module")
def lps_obj(lee_perry_smith_path, tmp_path_factory):
    """The Lee Perry-Smith head written as an OBJ (no units in the file)."""
    from characters.mesh_import import read_mesh
    v, f = read_mesh(lee_perry_smith_path)
    path = tmp_path_factory.mktemp("obj") / "lps.obj"
    trimesh.Trimesh(v, f, process=False).export(path)
    return path


def test_gltf_is_metres_and_an_obj_is_given_or_guessed(tmp_path, lee_perry_smith_path, lps_obj, capsys):
    assert main(["character", "init", str(lee_perry_smith_path), "--out", str(tmp_path / "g"), "--name", "lps"]) == 0
    assert "units      1 m per unit (glTF: metres)" in capsys.readouterr().out
    doc = json.loads((tmp_path / "g" / "lps.character.json").read_text())
    assert doc["metres_per_unit"] == 1.0
    assert load_character(tmp_path / "g" / "lps.character.json").metres_per_unit == 1.0
    # the scan is about 8.5 units tall: its file is not in the metres glTF says, and init is told so
    assert main(["character", "init", str(lee_perry_smith_path), "--out", str(tmp_path / "g2"), "--name", "lps",
                 "--metres-per-unit", "0.027"]) == 0
    assert "0.027 m per unit (given: the file's units are not the metres glTF 2.0 says)" in capsys.readouterr().out
    assert load_character(tmp_path / "g2" / "lps.character.json").metres_per_unit == 0.027

    assert main(["character", "init", str(lps_obj), "--out", str(tmp_path / "o"), "--name", "lps"]) == 0
    out = capsys.readouterr().out
    assert "0.1 m per unit (guessed: the mesh is 7.945 units tall" in out and "--metres-per-unit" in out
    assert main(["character", "init", str(lps_obj), "--out", str(tmp_path / "o"), "--name", "lps", "--force",
                 "--metres-per-unit", "0.025"]) == 0
    assert "0.025 m per unit (given)" in capsys.readouterr().out
    manifest = tmp_path / "o" / "lps.character.json"
    c = load_character(manifest)
    assert c.metres_per_unit == 0.025
    assert load_character(save_character(c, tmp_path / "saved")).metres_per_unit == 0.025
    from characters.gltf_import import read_joint_tracks
    from characters.gltf_export import export_positions
    pos = np.stack([c.rig.rest_positions, c.rig.rest_positions + 0.1])
    tracks = read_joint_tracks(export_positions(tmp_path / "lps.glb", c, [0.0, 1.0], pos))
    assert np.abs(tracks.positions - 0.025 * pos).max() < 1e-6               # glTF is metres
    assert main(["character", "check", str(manifest)]) == 0
    assert "units      0.025 m per unit" in capsys.readouterr().out

    bad = json.loads(manifest.read_text())
    for value, needle in ((0, "expected a number > 0"), ("cm", "expected a number > 0")):
        bad["metres_per_unit"] = value
        (tmp_path / "o" / "bad.character.json").write_text(json.dumps(bad))
        with pytest.raises(CharacterFileError, match=needle):
            load_character(tmp_path / "o" / "bad.character.json")


def test_every_pose_on_the_wire_carries_the_units(tmp_path, lps_obj):
    assert main(["character", "init", str(lps_obj), "--out", str(tmp_path), "--name", "lps",
                 "--metres-per-unit", "0.025"]) == 0
    manifest = tmp_path / "lps.character.json"
    character = load_character(manifest)
    with LocalServer("--character", manifest, "--character", "default") as server:
        c = server.client()
        snap = c.snapshot("lps")
        assert snap.units == 0.025 and c.snapshot("default").units == 1.0
        rest = np.asarray(character.rig.rest_positions, dtype=np.float32)
        assert np.array_equal(snap.positions, rest)                  # character units, not metres
        sub = c.subscribe("lps")
        events = [e for e in stroke_events(character, strokes_per_canvas=1, samples=8, name="lps")
                  if e["canvas"] == "brow_l"]
        for e in events:
            c.request("event", event=e)
        frames = take(sub, len(events) - 1, character="lps")
        assert {f.units for f in frames} == {0.025}
        moved = np.abs(frames[-1].positions - rest).max()
        assert 0 < moved < 0.2 * character.scale                    # units of the head's own size
        sub.close()
        c.close()
        assert server.stop() == 0
