"""``sketchx``: the subcommand list and one-line errors (never a traceback)."""
import subprocess
import sys

import pytest

from sketchx.cli import SUBCOMMANDS, main


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for mod in SUBCOMMANDS:
        name = __import__(mod, fromlist=["NAME"]).NAME
        assert f"    {name} " in out or f"    {name}\n" in out, name


@pytest.mark.parametrize("argv, needle", [
    (["nope"], "invalid choice: 'nope'"),
    (["character", "check", "missing.glb"], "missing.glb"),
    (["replay", "missing.jsonl", "--character", "default", "--out", "x.jsonl"], "missing.jsonl"),
])
def test_errors_are_one_line(argv, needle, tmp_path):
    r = subprocess.run([sys.executable, "-m", "sketchx.cli", *argv], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_malformed_character_file_names_file_and_problem(tmp_path, capsys):
    bad = tmp_path / "bad.character.json"
    bad.write_text("{bad")
    assert main(["character", "check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(bad) in err and "malformed JSON at line 1" in err and len(err.splitlines()) == 1
