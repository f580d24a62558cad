"""``sketchx demo``: the main job, in-process and as a real subprocess."""
import os
import subprocess
import sys

from sketchx.cli import main
from sketchx.demo_session import DEMO_SESSION, build_demo_events, load_demo_events, write_demo_session


def test_demo_headless_in_process(capsys):
    assert main(["demo", "--headless"]) == 0
    out = capsys.readouterr().out
    assert "matches offline      yes" in out
    assert "events in            468" in out
    for word in ("poses out", "joints moved", "largest displacement", "elapsed"):
        assert word in out


def test_demo_headless_subprocess():
    r = subprocess.run([sys.executable, "-m", "sketchx.cli", "demo", "--headless"],
                       capture_output=True, text=True, timeout=300,
                       cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert r.returncode == 0, r.stderr
    assert "matches offline      yes" in r.stdout


def test_bundled_session_is_what_the_generator_writes(tmp_path, default_character):
    fresh = write_demo_session(tmp_path / "demo.jsonl", default_character)
    assert fresh.read_bytes() == DEMO_SESSION.read_bytes()
    assert len(load_demo_events()) == len(build_demo_events(default_character))


def test_demo_session_uses_every_surface_and_commands():
    events = load_demo_events()
    surfaces = {e["surface"] for e in events if e["kind"] == "sample"}
    assert surfaces == {"canvas", "mesh", "billboard"}
    commands = {e["command"] for e in events if e["kind"] == "command"}
    assert {"set_displacement", "save_pose"} <= commands
    canvases = {e["canvas"] for e in events if e.get("surface") == "canvas"}
    assert len(canvases) >= 4


def test_demo_summary_counts_the_servers_rejections(capsys, default_character):
    """``rejected`` is the sum of the server's rejections by code (its status ``rejected``)."""
    import numpy as np
    from sketchx.commands.demo import _summary
    rest = default_character.rig.rest_positions
    status = {"counters": {"accepted": 5}, "rejected": {"invalid": 2, "out_of_order": 1}}

    class Session:
        saved_poses = {}
    same, _ = _summary(default_character, [{}] * 8, [rest], [np.array(rest)], status, Session(), 0.1)
    out = capsys.readouterr().out
    assert same and "events in            8 (server accepted 5, rejected 3)" in out
