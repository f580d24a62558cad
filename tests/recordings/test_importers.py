"""Importers: evemu (MIT, Red Hat evemu-devices), hid-recorder (ODbL, linuxwacom), JSON lines;
format guessing; bad input names the line and field."""
from __future__ import annotations

import json

import pytest

from core.events import Command, StrokeSample
from recordings.errors import MalformedInput
from recordings.importers import guess_format, import_file
from recordings.importers.evemu import read_evemu
from recordings.importers.jsonl import read_jsonl, write_jsonl
from sketchx.cli import main

EVEMU = ("tablets/evemu/Wacom-Cintiq-13HD-touch-Pen.events", "tablets/evemu/Wacom-Intuos4-6x9.stylus-drag.events")
PENPARTNER = "tablets/hid/Wacom-PenPartner.hidrecord.txt"


def _check_strokes(events):
    """Well-formed strokes: down, moves, then up or cancel; times never go back."""
    open_ = {}
    times = [rt for rt, _ in events]
    assert times == sorted(times)
    for _, e in events:
        assert isinstance(e, StrokeSample)
        if e.phase == "down":
            assert e.stroke not in open_
            open_[e.stroke] = True
        else:
            assert e.stroke in open_
            if e.phase in ("up", "cancel"):
                del open_[e.stroke]
    assert not open_


@pytest.mark.parametrize("name", EVEMU)
def test_evemu_captures_import(shared_assets, name):
    path = shared_assets / name
    assert guess_format(path) == "evemu"
    imp = import_file(path)
    assert imp.stats["strokes"] >= 1 and len(imp.events) > 10
    _check_strokes(imp.events)
    assert all(0.0 <= e.x <= 1.0 and 0.0 <= e.y <= 1.0 and 0.0 <= e.pressure <= 1.0 for _, e in imp.events)
    assert all(e.pressure > 0 for _, e in imp.events if e.phase in ("down", "move"))
    assert imp.events[0][0] >= 0.0


def test_evemu_without_axis_lines_infers_them(shared_assets):
    rec = read_evemu(shared_assets / EVEMU[1])
    assert rec.absinfo == {}
    imp = import_file(shared_assets / EVEMU[1])
    src = imp.sources[0]
    assert src["axes_inferred"] and src["x_range"] == [4488, 29244] and src["y_range"] == [4680, 23179]


def test_hid_recorder_capture_imports(shared_assets):
    path = shared_assets / PENPARTNER
    assert guess_format(path) == "hid-recorder"
    imp = import_file(path)
    assert imp.stats["pen_reports"] == 757 and imp.stats["reports"] == 874
    assert imp.sources[0]["model"] == "Wacom PenStation2"
    _check_strokes(imp.events)


def test_importing_onto_a_character_resolves_canvases(shared_assets, default_character):
    imp = import_file(shared_assets / EVEMU[0], character=default_character)
    names = {c.name for c in default_character.setup.canvases}
    assert imp.events and all(not e.layout and e.canvas in names for _, e in imp.events)
    assert imp.stats["dropped_strokes"] + len({e.stroke for _, e in imp.events}) == imp.stats["strokes"]


def test_jsonl_round_trip_and_cli(tmp_path):
    src = tmp_path / "in.jsonl"
    src.write_text('# a hand-written session\n'
                   '{"t": 0.016, "kind": "sample", "stroke": 1, "phase": "down", "surface": "canvas", '
                   '"canvas": "mouth", "x": 0.25, "y": 0.5, "pressure": 0.7, "note": "extra"}\n\n'
                   '{"t": 1.0, "kind": "command", "command": "set_displacement", "region": "mouth", '
                   '"d": [0.01, 0.01, 0.0]}\n')
    assert guess_format(src) == "jsonl"
    evs = read_jsonl(src)
    assert isinstance(evs[0][1], StrokeSample) and isinstance(evs[1][1], Command) and evs[0][0] == 0.016
    rec, out = tmp_path / "r.sxrec", tmp_path / "out.jsonl"
    assert main(["recording", "import", str(src), "--out", str(rec)]) == 0
    assert guess_format(rec) == "sxrec"
    assert main(["recording", "export", str(rec), "--out", str(out)]) == 0
    assert read_jsonl(out) == evs
    lines = [json.loads(l) for l in out.read_text().splitlines()]
    assert lines[1]["d"] == [0.01, 0.01, 0.0] and lines[0]["rt"] == 0.016
    assert write_jsonl(evs, tmp_path / "again.jsonl") == 2


@pytest.mark.parametrize("text,where", [
    ('{"t": 0, "kind": "command", "command": "reset"}\n{"t": 1, "kind": "sample"', ":2: not JSON"),
    ('{"t": 0, "kind": "command", "command": "reset"}\n\n{"t": -1, "kind": "command", "command": "reset"}',
     ":3: t: -1.0 outside"),
    ('{"t": 0, "kind": "sample", "stroke": 1, "phase": "down", "surface": "canvas", "canvas": "m", '
     '"x": "left", "y": 0}', ":1: x: expected a number"),
    ('{"t": 0, "kind": "command", "command": "set_displacement", "region": "jaw", "d": [1, 2]}',
     ":1: d: expected [x, y, z]"),
    ('{"t": 0, "kind": "command", "command": "reset", "rt": "soon"}', ":1: rt: expected a time"),
])
def test_malformed_json_lines_name_the_line_and_field(tmp_path, text, where):
    p = tmp_path / "bad.jsonl"
    p.write_text(text)
    with pytest.raises(MalformedInput) as e:
        read_jsonl(p)
    assert f"{p}{where}" in str(e.value)


@pytest.mark.parametrize("fmt,text,where", [
    ("evemu", "E: 0.1 0003 0000 12\nE: 0.0 0003 0000 12\n", ":2: E: time 0.0 goes backwards"),
    ("evemu", "A: 00 0 zz 0 0 0\n", ":1: A: expected"),
    ("evemu", "E: 0.1 0003 0000\n", ":1: E: expected <time> <type> <code> <value>"),
    ("hid-recorder", "I: 3 056a 0061\nE: 0.1 3 02 00\n", ":2: E: length 3 but 2 bytes"),
    ("hid-recorder", "R: 2 05 zz\n", ":1: R: not hex bytes"),
])
def test_malformed_captures_name_the_line(tmp_path, fmt, text, where):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(MalformedInput) as e:
        import_file(p, fmt)
    assert f"{p}{where}" in str(e.value)


def test_unknown_content_and_cli_errors(tmp_path, capsys):
    p = tmp_path / "x.txt"
    p.write_text("hello\n")
    with pytest.raises(MalformedInput, match="unknown format"):
        guess_format(p)
    assert main(["recording", "import", str(p), "--out", str(tmp_path / "o.sxrec")]) == 2
    assert "unknown format" in capsys.readouterr().err


def _ctl4100_capture(path, descriptor, vid, pid):
    """A hid-recorder file of CTL-4100 0x10 reports built from the documented layout."""
    from devices.hid.parsers import Intuos3Parser
    lines = [f"R: {len(descriptor)} " + " ".join(f"{b:02x}" for b in descriptor),
             "N: simulated CTL-4100", f"I: 3 {vid:04x} {pid:04x}"]
    reports = [Intuos3Parser.build(x=3000, y=2000, in_range=True)]
    reports += [Intuos3Parser.build(x=3000 + 100 * i, y=2000 + 50 * i, pressure=500 + 40 * i, tip=True)
                for i in range(20)]
    reports += [Intuos3Parser.build(x=5000, y=3000), Intuos3Parser.build(in_range=False)]
    lines += [f"E: {i * 0.005:.6f} {len(r)} " + " ".join(f"{b:02x}" for b in r) for i, r in enumerate(reports)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_hid_recorder_of_an_unknown_device_decodes_through_its_descriptor(shared_assets, tmp_path):
    desc = (shared_assets / "tablets/hid/Wacom-Intuos-S-3rd-gen-CTL-4100.056A-0374.hid.bin").read_bytes()
    known = import_file(_ctl4100_capture(tmp_path / "a.txt", desc, 0x056A, 0x0374))
    unknown = import_file(_ctl4100_capture(tmp_path / "b.txt", desc, 0x1234, 0x0001))
    assert known.sources[0]["parser"] == "intuos3" and unknown.sources[0]["parser"] == "generic"
    strip = lambda imp: [(rt, {k: v for k, v in e.to_dict().items() if k != "source"}) for rt, e in imp.events]  # noqa: E731
    assert strip(known) == strip(unknown)
    assert [e.phase for _, e in known.events] == ["down"] + ["move"] * 19 + ["up"]
