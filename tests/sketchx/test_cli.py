"""``sketchx``: the subcommand list and one-line errors (never a traceback)."""
import subprocess
import sys

import pytest

from sketchx.cli import COMMANDS, command_module, main


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for name, _ in COMMANDS:
        assert f"    {name} " in out or f"    {name}\n" in out, name


def test_each_command_module_matches_its_row():
    """The table ``--help`` lists from is each command module's own name and help line."""
    for name, help in COMMANDS:
        mod = __import__(command_module(name), fromlist=["NAME"])
        assert (mod.NAME, mod.HELP) == (name, help)


def test_help_imports_no_command_module():
    """``sketchx --help`` (and ``--version``) import no command's module, nor numpy."""
    code = ("import sys; from sketchx.cli import main\n"
            "for argv in (['--help'], ['--version']):\n"
            "    try: main(argv)\n"
            "    except SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.startswith(('sketchx.commands.', 'numpy', 'numba'))))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


def test_a_command_imports_only_its_own_module():
    code = ("import sys; from sketchx.cli import main\n"
            "try: main(['keys', '--help'])\n"
            "except SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('sketchx.commands.')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "['sketchx.commands.keys']"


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
