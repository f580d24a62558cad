"""``sketchx recording import`` on real tablet captures (DIGImend/tablets, shared/assets/tablets/
digimend): the usbhid-dump form, never a silent empty, never a file its reader refuses, and
a replay of an imported capture byte-identical twice."""
from __future__ import annotations

import pytest

from recordings.errors import MalformedInput
from .recording_helpers import read_events
from recordings.importers import guess_format, import_file
from sketchx.cli import main

D = "tablets/digimend"
KAMVAS = "raw/Huion_Kamvas_GT191/dumps/pen_coords.txt"
KAMVAS_RD = "raw/Huion_Kamvas_GT191/rd/original0.txt"


def test_usbhid_dump_imports_and_replays_byte_identically_twice(shared_assets, tmp_path, capsys):
    base = shared_assets / D
    assert guess_format(base / KAMVAS) == "usbhid-dump"
    rec = tmp_path / "k.sxrec"
    assert main(["recording", "import", str(base / KAMVAS), "--format", "usbhid-dump",
                 "--descriptor", str(base / KAMVAS_RD), "--out", str(rec), "--character", "default"]) == 0
    err = capsys.readouterr().err
    assert "note: uclogic v2" in err and "imported" in err
    header, events, torn = read_events(rec)
    assert torn is None and len(events) > 100
    assert header.sources[0]["parser"] == "uclogic-v2" and header.sources[0]["kind"] == "usbhid-dump"
    outs = []
    for i in range(2):
        out = tmp_path / f"poses{i}.jsonl"
        assert main(["replay", str(rec), "--character", "default", "--out", str(out)]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and outs[0].count(b"\n") > 10


def test_an_empty_import_says_why_and_fails_unless_allowed(shared_assets, tmp_path, capsys):
    src = shared_assets / D / "Huion_Kamvas_GT191__dumps_pen_buttons.hidrec"
    out = tmp_path / "e.sxrec"
    assert main(["recording", "import", str(src), "--out", str(out)]) == 1
    lines = [l for l in capsys.readouterr().err.splitlines() if "no events" in l]
    assert len(lines) == 1
    assert "no tip contact in the capture (783 pen reports, parser uclogic-v2)" in lines[0]
    assert not out.exists()
    assert main(["recording", "import", str(src), "--out", str(out), "--allow-empty"]) == 0
    header, events, _ = read_events(out)
    assert events == [] and header.meta["stats"]["empty_reason"].startswith("no tip contact")


def test_an_empty_import_names_report_ids_seen_and_described(tmp_path, shared_assets):
    src = (shared_assets / D / "XP-Pen_Deco_01__dumps_pen_coords.hidrec").read_text().splitlines()
    # the same device sending only report 6 (its buttons report, no pen usages)
    lines = [l for l in src if not l.startswith("E:")] + ["E: 000000.000000 5 06 00 00 00 00"]
    p = tmp_path / "ids.hidrec"
    p.write_text("\n".join(lines) + "\n")
    why = import_file(p).stats["empty_reason"]
    assert why == "no pen report: report ids seen 6, the descriptor's pen reports 7 (parser generic)"


@pytest.mark.parametrize("t", ["nan", "-1.000000", "inf"])
def test_times_the_reader_refuses_are_refused_by_the_importer(tmp_path, shared_assets, capsys, t):
    src = (shared_assets / D / "XP-Pen_Deco_01__dumps_pen_coords.hidrec").read_text().splitlines()
    first = next(i for i, l in enumerate(src) if l.startswith("E:"))
    src[first] = "E: " + t + " " + src[first].split(None, 2)[2]
    p = tmp_path / "bad.hidrec"
    p.write_text("\n".join(src) + "\n")
    with pytest.raises(MalformedInput, match=rf"bad.hidrec:{first + 1}: E: time .* is not a finite time >= 0"):
        import_file(p, "hid-recorder")
    out = tmp_path / "bad.sxrec"
    assert main(["recording", "import", str(p), "--format", "hid-recorder", "--out", str(out)]) == 2
    assert not out.exists()


def test_usbhid_dump_needs_its_descriptor_and_picks_its_interface(shared_assets, tmp_path):
    base = shared_assets / D / "raw"
    with pytest.raises(MalformedInput, match="pass --descriptor RD"):
        import_file(base / KAMVAS, "usbhid-dump")
    # 10moons: the dump holds interfaces 1 and 2; the descriptor (no header) describes 2's
    imp = import_file(base / "10moons_10x6/dumps/pen_buttons.txt", "usbhid-dump",
                      descriptor=base / "10moons_10x6/rd/original2.txt")
    assert imp.stats["interface"] == 2 and imp.stats["other_interfaces_dropped"] == {"1": 2}
    assert imp.stats["notes"][0].startswith("interface 2 chosen")
    with pytest.raises(MalformedInput, match=r"no reports of interface 5 \(the dump has interfaces 1, 2\)"):
        import_file(base / "10moons_10x6/dumps/pen_buttons.txt", "usbhid-dump",
                    descriptor=base / "10moons_10x6/rd/original2.txt", interface=5)
    # a time going backwards is repaired and counted
    text = (base / "XP-Pen_Deco_01/dumps/pen_coords.txt").read_text().splitlines()
    heads = [i for i, l in enumerate(text) if ":STREAM" in l]
    bus, t = text[heads[3]].split()
    text[heads[3]] = f"{bus}  {float(text[heads[1]].split()[1]) - 0.5:.6f}"
    p = tmp_path / "back.txt"
    p.write_text("\n".join(text) + "\n")
    imp = import_file(p, "usbhid-dump", descriptor=base / "XP-Pen_Deco_01/rd/original1.txt")
    assert imp.stats["time_backwards_fixed"] == 1
    assert any("went backwards" in n for n in imp.stats["notes"])


def test_an_empty_import_exits_1_as_a_subprocess(shared_assets, tmp_path):
    import subprocess
    import sys
    src = shared_assets / D / "raw/XP-Pen_Deco_01/dumps/pen_buttons.txt"
    rd = shared_assets / D / "raw/XP-Pen_Deco_01/rd/original1.txt"
    r = subprocess.run([sys.executable, "-m", "sketchx.cli", "recording", "import", str(src), "--format",
                        "usbhid-dump", "--descriptor", str(rd), "--out", str(tmp_path / "x.sxrec")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "no events: no tip contact in the capture (1117 pen reports, parser generic)" in r.stderr
    assert not (tmp_path / "x.sxrec").exists()


@pytest.mark.parametrize("name", ["Huion_H58L__dumps_pen_coords.hidrec", "Waltop_PID_0052__dumps_pen_pressure.hidrec",
                                  "XP-Pen_G430__dumps_pen_pressure.hidrec", "KYE_EasyPen_M406__dumps_pen_coords.hidrec"])
def test_imported_captures_replay_byte_identically_twice(shared_assets, tmp_path, name):
    rec = tmp_path / "r.sxrec"
    assert main(["recording", "import", str(shared_assets / D / name), "--out", str(rec), "--character", "default"]) == 0
    outs = []
    for i in range(2):
        out = tmp_path / f"p{i}.jsonl"
        assert main(["replay", str(rec), "--character", "default", "--out", str(out)]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and outs[0].count(b"\n") > 10
