"""The pose library (characters/library.py, ``sketchx serve --library``): saved poses and keys
survive a restart of a real server process; files honour the umask; ``sketchx pose list``."""
import json
import os
import stat
import sys

import numpy as np

from characters.library import PoseLibrary, default_library, file_stem, name_of
from service.client import LocalServer
from sketchx.cli import main

from .server_helpers import stroke_events


def _pose_brows(client, character):
    """Two canvas strokes through the command socket (one reply each)."""
    events = [e for e in stroke_events(character, strokes_per_canvas=1, samples=12)
              if e["canvas"] in ("brow_l", "brow_r")]
    for e in events:
        client.request("event", event=e)
    return events[-1]["t"]


def test_saved_poses_and_keys_survive_a_server_restart(tmp_path, default_character, capsys):
    library = tmp_path / "lib"
    old = os.umask(0o027)
    try:
        with LocalServer("--library", library) as server:
            c = server.client()
            assert c.request("list_poses")["library"] == str(library)
            t = _pose_brows(c, default_character)
            posed = np.array(c.snapshot().positions)
            c.command("save_pose", name="raised brows/1", t=t)
            c.command("set_key", time=0.0, t=t)
            c.command("reset", t=t)
            c.command("set_key", time=1.5, t=t)
            c.command("set_key", time=3.0, t=t)
            c.command("delete_key", time=3.0, t=t)
            assert c.request("list_poses")["keys"] == [0.0, 1.5]
            c.close()
            assert server.stop() == 0
    finally:
        os.umask(old)
    pose_file = library / "poses" / "raised%20brows%2F1.pose.json"
    keys_file = library / "keys" / "default.anim.json"
    assert pose_file.is_file() and keys_file.is_file()
    for f in (pose_file, keys_file):
        assert stat.S_IMODE(f.stat().st_mode) == 0o640, oct(f.stat().st_mode)   # 0o666 & ~0o027
    assert json.loads(pose_file.read_text())["format"] == "sketchx-pose"
    assert [k["time"] for k in json.loads(keys_file.read_text())["keys"]] == [0.0, 1.5]

    with LocalServer("--library", library) as server:                    # a new process
        c = server.client()
        listed = c.request("list_poses")
        assert listed["poses"] == ["raised brows/1"] and listed["keys"] == [0.0, 1.5]
        assert not np.allclose(c.snapshot().positions, posed)             # starts at rest
        c.command("load_pose", name="raised brows/1")
        assert np.allclose(c.snapshot().positions, posed, atol=1e-6)
        keys = c.request("keys")["keys"]
        assert keys[0]["pose"]["regions"]["brow_l"]["surface"] == "canvas"
        assert keys[1]["pose"]["regions"]["brow_l"]["surface"] is None
        c.close()
        assert server.stop() == 0

    assert main(["pose", "list", "--library", str(library)]) == 0
    out = capsys.readouterr().out
    assert "raised brows/1" in out and "made on 'default'" in out and "2 keys at 0, 1.5 s" in out
    assert main(["pose", "list", "--library", str(library), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["poses"][0]["name"] == "raised brows/1" and doc["keys"] == {"default": [0.0, 1.5]}


def test_default_library_beside_the_recording_else_the_data_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    assert default_library() == tmp_path / "data" / "sketchx" / "library"
    assert default_library(tmp_path / "take1.sxrec") == tmp_path / "take1.library"
    rec = tmp_path / "take1.sxrec"
    env = dict(os.environ)
    with LocalServer("--record", rec, env=env, command=[sys.executable, "-m", "sketchx", "serve"]) as server:
        assert server.ready["library"] == str(tmp_path / "take1.library")
        c = server.client()
        c.command("save_pose", name="rest")
        c.close()
        server.stop()
    assert (tmp_path / "take1.library" / "poses" / "rest.pose.json").is_file()


def test_library_names_round_trip_and_bad_files_are_skipped(tmp_path, default_character):
    for name in ("smile", ".hidden", "a/b", "ü 1", "..", "x%41"):
        stem = file_stem(name)
        assert "/" not in stem and not stem.startswith(".") and name_of(stem) == name
    lib = PoseLibrary(tmp_path)
    (tmp_path / "poses").mkdir()
    (tmp_path / "poses" / "bad.pose.json").write_text("{nope")
    assert lib.poses() == [] and "bad.pose.json: malformed JSON" in lib.problems[0]
