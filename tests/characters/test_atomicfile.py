"""Files honour the umask (files/atomic.py: no forced 0600) and manifests keep asset paths
as given (a symlinked folder is not replaced by its target). Uses the MediaPipe face (Apache-2.0)."""
import json
import os
import stat

import pytest

from characters import load_character
from files.atomic import write_all, write_bytes_atomic
from characters.format import save_character
from sketchx.cli import main


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077, 0o002])
def test_written_files_get_the_umask_mode(tmp_path, umask, default_character, mask):
    umask(mask)
    expected = 0o666 & ~mask
    assert _mode(write_bytes_atomic(tmp_path / "a.bin", b"x")) == expected
    manifest = save_character(default_character, tmp_path / "c")
    for f in (tmp_path / "c").iterdir():
        assert _mode(f) == expected, f.name
    assert manifest.is_file()


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = write_bytes_atomic(tmp_path / "keep.txt", b"old")

    def boom(p):
        p.write_bytes(b"half")
        raise OSError("disk full")
    with pytest.raises(OSError, match="disk full"):
        write_all([(target, boom)])
    assert target.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["keep.txt"]


def test_manifest_keeps_a_symlinked_asset_folder_as_given(tmp_path, shared_assets, capsys):
    real = shared_assets / "mediapipe"
    link = tmp_path / "assets"
    link.symlink_to(real, target_is_directory=True)
    mesh = link / "canonical_face_model.obj"
    out = tmp_path / "face"
    assert main(["character", "init", str(mesh), "--out", str(out), "--name", "face"]) == 0
    doc = json.loads((out / "face.character.json").read_text())
    assert doc["mesh"]["path"] == os.path.join("..", "assets", "canonical_face_model.obj")
    assert _mode(out / "face.character.json") == 0o666 & ~_current_umask()
    c = load_character(out / "face.character.json")
    assert c.metadata["files"]["mesh"] == str(mesh)             # absolute, through the link


def _current_umask():
    old = os.umask(0)
    os.umask(old)
    return old
