"""Sources are found through the ``sketchx.sources`` entry-point group."""
from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from devices.errors import DeviceError, SourceNotFound
from devices.source import BUILTIN, GROUP, Source, available_sources, open_source, source_class

ROOT = Path(__file__).resolve().parents[2]


def test_builtins_are_declared_as_entry_points():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["entry-points"][GROUP] == BUILTIN
    for name in BUILTIN:
        cls = source_class(name)
        assert issubclass(cls, Source) and cls.kind == name
    assert set(BUILTIN) <= set(available_sources())


def test_unknown_source_and_bad_options():
    with pytest.raises(SourceNotFound, match="known: .*recorded"):
        open_source("nope")
    with pytest.raises(DeviceError, match="bad options"):
        open_source("recorded")                          # its path is missing


def test_a_misspelled_option_is_refused_naming_it(tmp_path):
    p = tmp_path / "s.jsonl"
    p.write_text('{"t": 0.0, "kind": "command", "command": "reset"}\n')
    with pytest.raises(DeviceError, match=r"source 'recorded': unknown option sped \(known: .*speed"):
        open_source("recorded", path=str(p), sped="2")
    with pytest.raises(DeviceError, match="unknown option colour"):
        open_source("browser", colour="red")
    with open_source("recorded", path=str(p), speed="2") as src:
        assert src.speed == 2.0


def test_a_recorded_jsonl_file_as_a_source(tmp_path):
    p = tmp_path / "s.jsonl"
    p.write_text('{"t": 0.0, "kind": "command", "command": "reset"}\n'
                 '{"t": 0.5, "kind": "command", "command": "save_pose", "name": "a"}\n')
    with open_source("recorded", path=str(p)) as src:
        assert src.describe()["format"] == "jsonl"
        assert [e.command for e in src.events()] == ["reset", "save_pose"]
        assert src.ended


def test_realtime_recorded_source_paces_by_receive_time(tmp_path):
    from recordings.source import RecordedSource
    p = tmp_path / "s.jsonl"
    p.write_text("".join(f'{{"t": {i * 0.5}, "kind": "command", "command": "reset"}}\n' for i in range(4)))
    now = [100.0]
    src = RecordedSource(p, realtime=True, speed=2.0, clock=lambda: now[0])
    assert [rt for rt, _ in src.poll_timed()] == [0.0]
    now[0] += 0.25                                     # 0.5 s of recording at 2x
    assert [rt for rt, _ in src.poll_timed()] == [0.5]
    now[0] += 10
    assert [rt for rt, _ in src.poll_timed()] == [1.0, 1.5] and src.ended
