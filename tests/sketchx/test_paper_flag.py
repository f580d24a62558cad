"""``--paper`` on replay, render, export, serve and demo: the paper's method as written -- eq. 1's
edit points followed as drawn, the map M, no reach limits, no hinges (``core.posing.PAPER``)."""
import io

import numpy as np
import pygltflib

from characters.gltf_import import read_joint_tracks
from core import stroke as st
from core.events import event_from_dict
from core.mapping import CanvasFrame
from core.posing import PAPER, PosingSession
from recordings.replay import replay
from sketchx.cli import build_parser, main
from sketchx.demo_session import load_demo_events
from tests.conftest import ROOT

DEMO = ROOT / "sketchx" / "data" / "demo_session.jsonl"


def _stream(character, options):
    out = io.BytesIO()
    replay(((e["t"], event_from_dict(e)) for e in load_demo_events()), character, out,
           session=PosingSession(character, options))
    return out.getvalue()


def test_replay_paper_writes_the_paper_sessions_stream(tmp_path, default_character):
    """Byte for byte the stream of a session with the paper's options; the default differs."""
    for flag, options in ((["--paper"], PAPER), ([], None)):
        out = tmp_path / f"poses{len(flag)}.jsonl"
        assert main(["replay", str(DEMO), "--out", str(out)] + flag) == 0
        assert out.read_bytes() == _stream(default_character, options), flag
    assert (tmp_path / "poses1.jsonl").read_bytes() != (tmp_path / "poses0.jsonl").read_bytes()


def test_paper_session_places_joints_by_eq1_and_M_exactly(default_character):
    """A jaw stroke to the canvas's bottom edge: under the paper's method the jaw joint's x, y
    are M of eq. 1's middle edit point, bit for bit (no reach limit, no hinge); by default the
    limits hold it back or the hinge puts it on its arc."""
    ch = default_character
    pts = [(0.5, 0.6), (0.5, 0.3), (0.5, 0.0)]
    events = [dict(kind="sample", t=0.01 * i, stroke=1, phase=ph, surface="canvas", character="default",
                   canvas="jaw", x=x, y=y)
              for i, (ph, (x, y)) in enumerate(zip(("down", "move", "up"), pts))]
    session = PosingSession(ch, PAPER)
    for e in events:
        pose = session.apply(event_from_dict(e))
    canvas = ch.setup.canvas("jaw")
    frame = CanvasFrame(canvas.view, canvas.up)
    a, f = frame.map_coefficients(session.deformation_space("jaw"))
    ep = st.edit_points(np.array(pts), st.edit_point_count(1))[st.joint_edit_points(1)]
    jaw = ch.rig.index("jaw")
    placed = frame.to_frame(pose.positions[[jaw]])[0, :2]
    assert np.array_equal(placed, (a * ep + f)[0])
    assert pose.rotations is None and session.limited == {}
    default = PosingSession(ch)
    for e in events:
        other = default.apply(event_from_dict(e))
    assert not np.array_equal(other.positions[jaw], pose.positions[jaw])


def test_export_and_render_take_paper(tmp_path, default_character):
    out = tmp_path / "paper.glb"
    assert main(["export", str(DEMO), "--out", str(out), "--paper", "--fps", "10"]) == 0
    tracks = read_joint_tracks(out)
    ref = PosingSession(default_character, PAPER)
    for e in load_demo_events():
        ref.apply(event_from_dict(e))
    assert pygltflib.GLTF2().load(str(out)).animations
    assert np.allclose(tracks.positions[-1], ref.pose().positions, atol=1e-5)
    png = tmp_path / "paper.png"
    assert main(["render", "default", "--recording", str(DEMO), "--paper", "--out", str(png),
                 "--size", "64"]) == 0
    assert png.stat().st_size > 0


def test_serve_and_demo_take_paper(capsys):
    parser = build_parser("serve")          # the CLI builds only the running command's options
    from sketchx.commands.serve import paper_session_factory
    args = parser.parse_args(["serve", "--paper"])
    factory = paper_session_factory(args)
    assert factory is not None and paper_session_factory(parser.parse_args(["serve"])) is None
    from characters import load_character
    assert factory(load_character("default")).options == PAPER
    assert main(["demo", "--headless", "--paper"]) == 0
    assert "matches offline      yes" in capsys.readouterr().out
