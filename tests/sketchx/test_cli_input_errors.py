"""Every CLI input error is one line naming what was wrong, exit 2, no traceback, and no
partial output file; a torn recording is reported when exported."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sketchx.cli import main

SAMPLE = {"kind": "sample", "t": 0.0, "stroke": 1, "phase": "down", "surface": "canvas",
          "canvas": "brow_l", "x": 0.5, "y": 0.5}


@pytest.fixture
def files(tmp_path, shared_assets):
    (tmp_path / "bad.character.json").write_text('{"v": 1,')
    (tmp_path / "trunc.glb").write_bytes((shared_assets / "gltf-skins/Fox.glb").read_bytes()[:3000])
    (tmp_path / "ok.jsonl").write_text(json.dumps(SAMPLE) + "\n")
    (tmp_path / "badutf.jsonl").write_bytes(json.dumps(SAMPLE).encode() + b"\n\xff\xfe\n")
    (tmp_path / "huge.jsonl").write_text(json.dumps(SAMPLE) + "\n" + json.dumps({**SAMPLE, "t": 0.1, "phase": "move",
                                                                                   "stroke": 1e30}) + "\n")
    return tmp_path


def _one_line(capsys, rc, *needles):
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err


@pytest.mark.parametrize("character, needle", [
    ("bad.character.json", "malformed JSON"), ("trunc.glb", "not a readable glTF"),
    ("missing.glb", "file not found")])
@pytest.mark.parametrize("command", ["replay", "import"])
def test_a_bad_character_is_one_line(files, capsys, command, character, needle):
    c = str(files / character)
    if command == "replay":
        rc = main(["replay", str(files / "ok.jsonl"), "--character", c, "--out", str(files / "o.jsonl")])
    else:
        rc = main(["recording", "import", str(files / "ok.jsonl"), "--character", c, "--out", str(files / "o.sxrec")])
    _one_line(capsys, rc, character, needle)
    assert not (files / "o.jsonl").exists() and not (files / "o.sxrec").exists()


def test_invalid_utf8_in_jsonl_is_one_line(files, capsys):
    _one_line(capsys, main(["replay", str(files / "badutf.jsonl"), "--out", str(files / "o.jsonl")]),
              "badutf.jsonl:2", "not UTF-8")
    _one_line(capsys, main(["recording", "export", str(files / "badutf.jsonl"), "--out", str(files / "o.jsonl")]),
              "badutf.jsonl:2", "not UTF-8")
    assert not (files / "o.jsonl").exists()


def test_an_id_beyond_int64_is_refused_and_leaves_no_file(files, capsys):
    out = files / "huge.sxrec"
    _one_line(capsys, main(["recording", "import", str(files / "huge.jsonl"), "--out", str(out)]),
              "huge.jsonl:2", "stroke", "outside")
    assert not out.exists() and not list(files.glob(".huge*"))


def test_export_of_a_torn_recording_reports_the_tail(files, capsys):
    rec = files / "r.sxrec"
    assert main(["recording", "import", str(files / "ok.jsonl"), "--out", str(rec)]) == 0
    data = rec.read_bytes()
    rec.write_bytes(data + data[-20:-5])  # the start of another record, cut
    capsys.readouterr()
    assert main(["recording", "export", str(rec), "--out", str(files / "e.jsonl")]) == 0
    err = capsys.readouterr().err
    assert "exported 1 events" in err and "torn tail at offset" in err
    assert len((files / "e.jsonl").read_text().splitlines()) == 1


def test_as_a_real_process(files):
    r = subprocess.run([sys.executable, "-m", "sketchx", "replay", str(files / "ok.jsonl"), "--character",
                        str(files / "trunc.glb"), "--out", str(files / "o.jsonl")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
