"""``sketchx render``: any character in any pose as a PNG (written by Pillow). Assets: the Lee
Perry-Smith head (CC-BY 3.0), the Wacom PenPartner capture (ODbL)."""
import numpy as np
import pytest
from PIL import Image

from characters.posefile import write_pose
from characters.render import BACKGROUND
from sketchx.cli import main
from tests.conftest import ROOT


def _image(path, size):
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size == (size, size) and im.mode == "RGB"
        return np.asarray(im, dtype=np.int64)


def _drawn(pixels):
    """Fraction of pixels that are not background."""
    bg = np.rint(np.asarray(BACKGROUND) * 255)
    return float((np.abs(pixels - bg).sum(axis=2) > 6).mean())


def test_default_in_a_pose_from_three_views(tmp_path, default_character, capsys):
    from characters.default_head.demo_pose import example_session
    pose = write_pose(tmp_path / "smile.pose.json", example_session(default_character).state(),
                      character=default_character)
    images = {}
    for name, extra in (("rest", []), ("posed", ["--pose", str(pose)]),
                        ("side", ["--pose", str(pose), "--view", "side"]),
                        ("tq", ["--pose", str(pose), "--view", "three-quarter", "--joints"])):
        out = tmp_path / f"{name}.png"
        assert main(["render", "default", *extra, "--out", str(out), "--size", "96"]) == 0
        images[name] = _image(out, 96)
        assert _drawn(images[name]) > 0.2
    assert "in pose" in capsys.readouterr().err
    assert np.abs(images["posed"] - images["rest"]).max() > 30        # the pose shows
    assert np.abs(images["side"] - images["posed"]).mean() > 5         # other views
    assert np.abs(images["tq"] - images["posed"]).mean() > 5


def test_lee_perry_smith_at_a_time_of_a_tablet_capture(tmp_path, shared_assets, lee_perry_smith_path, capsys):
    assert main(["character", "init", str(lee_perry_smith_path), "--out", str(tmp_path), "--name", "lps"]) == 0
    manifest = tmp_path / "lps.character.json"
    capture = shared_assets / "tablets" / "hid" / "Wacom-PenPartner.hidrecord.txt"
    shots = {}
    for at in ("0", "9"):
        out = tmp_path / f"at{at}.png"
        assert main(["render", str(manifest), "--recording", str(capture), "--at", at, "--out", str(out),
                     "--size", "128"]) == 0
        shots[at] = _image(out, 128)
    assert f"at 9.000 s of {capture}" in capsys.readouterr().err
    assert _drawn(shots["0"]) > 0.1
    # the strokes moved the face (the reach limits, docs/method.md, keep the capture's wild strokes
    # within reach, so the change is smaller than the raw strokes would make it)
    assert np.abs(shots["9"] - shots["0"]).max() > 20


def test_docs_pictures_only_when_asked(tmp_path, capsys):
    assert main(["render", "--docs", "--out", str(tmp_path), "--size", "64"]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["default-character.png", "default-posed-joints.png", "default-posed.png", "default-side.png"]
    before = {p: p.stat().st_mtime_ns for p in (ROOT / "docs" / "images").glob("*.png")}
    assert main(["render", "default", "--out", str(tmp_path / "one.png"), "--size", "32"]) == 0
    assert {p: p.stat().st_mtime_ns for p in (ROOT / "docs" / "images").glob("*.png")} == before


@pytest.mark.parametrize("argv, needle", [
    (["render", "default"], "--out: expected a .png path"),
    (["render"], "give a CHARACTER"),
    (["render", "default", "--out", "x.png", "--at", "1"], "--at needs --recording"),
    (["render", "default", "--out", "x.png", "--size", "3"], "--size"),
])
def test_render_errors(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert needle in capsys.readouterr().err
