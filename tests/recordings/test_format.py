"""The recording file: round trip, crash safety (a cut anywhere), corruption, appending."""
from __future__ import annotations

import msgpack
import pytest

from core.events import event_from_dict
from recordings.errors import BadRecord, CorruptRecord, NotARecording, RecordingError
from recordings.format import (MAGIC, SIGNATURE, Header, RecordingReader, RecordingWriter, frame,
                               open_writer)

from .recording_helpers import read_events


def _events(n):
    out = []
    for i in range(n):
        if i % 7 == 3:
            out.append(event_from_dict({"t": i * 0.01, "kind": "command", "command": "set_displacement",
                                        "region": "jaw", "d": [0.01, 0.0, 0.002 * i]}))
        else:
            out.append(event_from_dict({"t": i * 0.01, "kind": "sample", "stroke": 1 + i // 10,
                                        "phase": "down" if i % 10 == 0 else "move", "surface": "canvas",
                                        "canvas": "mouth", "x": i / n, "y": 0.5, "pressure": 0.25,
                                        "tilt_x": 1.5}))
    return out


def _write(path, events):
    with RecordingWriter(path, Header.create(sources=[{"kind": "test", "id": "t"}], start_time=1e9,
                                             meta={"note": "x"})) as w:
        offsets = []
        for i, e in enumerate(events):
            offsets.append(w._f.tell())
            w.write_event(e, rt=i * 0.01 + 0.001)
    return offsets


def test_round_trip(tmp_path):
    evs = _events(30)
    _write(tmp_path / "r.sxrec", evs)
    header, got, torn = read_events(tmp_path / "r.sxrec")
    assert torn is None and header.start_time == 1e9 and header.sources == [{"kind": "test", "id": "t"}]
    assert header.meta == {"note": "x"} and header.characters == {}
    assert [e for _, e in got] == evs
    assert [rt for rt, _ in got] == [i * 0.01 + 0.001 for i in range(30)]


def test_truncated_anywhere_in_the_last_records_reads_back_every_complete_record(tmp_path):
    evs = _events(12)
    src = tmp_path / "full.sxrec"
    offsets = _write(src, evs)
    data = src.read_bytes()
    cut = tmp_path / "cut.sxrec"
    start = offsets[-3]                          # every byte offset of the last three records
    for n in range(start, len(data) + 1):
        cut.write_bytes(data[:n])
        r = RecordingReader(cut)
        got = [e for _, e in r.events()]
        complete = sum(1 for o in offsets[1:] + [len(data)] if o <= n)
        assert got == evs[:complete], n
        if n in offsets or n == len(data):
            assert r.torn_tail is None, n
        else:
            last = max(o for o in offsets if o <= n)
            assert r.torn_tail.offset == last and r.torn_tail.length == n - last
            assert str(r.torn_tail) == f"torn tail at offset {last} ({n - last} bytes)"


def test_a_cut_header_or_signature_is_not_a_recording(tmp_path):
    src = tmp_path / "full.sxrec"
    offsets = _write(src, _events(2))
    data = src.read_bytes()
    for n in (0, 3, len(SIGNATURE), offsets[0] - 1):
        (tmp_path / "h.sxrec").write_bytes(data[:n])
        with pytest.raises(NotARecording):
            RecordingReader(tmp_path / "h.sxrec")


def test_damage_followed_by_intact_records_is_corruption(tmp_path):
    evs = _events(10)
    src = tmp_path / "r.sxrec"
    offsets = _write(src, evs)
    data = bytearray(src.read_bytes())
    data[offsets[4] + 14] ^= 0xFF                # a payload byte of record 4
    src.write_bytes(bytes(data))
    with pytest.raises(CorruptRecord) as e:
        list(RecordingReader(src).events())
    assert e.value.offset == offsets[4] and "crc" in str(e.value)
    assert e.value.expected is not None and e.value.expected != e.value.actual
    r = RecordingReader(src, skip_corrupt=True)
    assert [ev for _, ev in r.events()] == evs[:4] + evs[5:]
    assert r.skipped == [(offsets[4], "crc mismatch")] and r.torn_tail is None
    data[offsets[2]] = 0                         # a broken magic
    src.write_bytes(bytes(data))
    with pytest.raises(CorruptRecord, match="bad record magic"):
        list(RecordingReader(src))


def test_zero_filled_tail_after_power_loss_is_a_torn_tail(tmp_path):
    src = tmp_path / "r.sxrec"
    _write(src, _events(5))
    size = src.stat().st_size
    with open(src, "ab") as f:
        f.write(b"\0" * 4096)
    r = RecordingReader(src)
    assert len(list(r.events())) == 5 and r.torn_tail.offset == size


def test_append_cuts_the_torn_tail_and_continues(tmp_path):
    evs = _events(6)
    src = tmp_path / "r.sxrec"
    offsets = _write(src, evs)
    src.write_bytes(src.read_bytes()[:offsets[5] + 5])
    with RecordingWriter.append(src, clock=lambda: 0.0) as w:
        w.write_event(evs[5])
    _, got, torn = read_events(src)
    assert torn is None and [e for _, e in got] == evs
    assert got[-1][0] == pytest.approx(got[-2][0])  # receive times go on from the last record


def test_bad_content_names_the_record_and_field(tmp_path):
    src = tmp_path / "r.sxrec"
    src.write_bytes(SIGNATURE + frame(Header().to_dict()) +
                    frame({"type": "event", "rt": 0.0, "event": {"t": 0, "kind": "sample", "stroke": 1,
                                                                 "phase": "hop", "surface": "canvas"}}))
    with pytest.raises(BadRecord, match=r"offset \d+: event.phase: 'hop' is not one of"):
        list(RecordingReader(src).events())
    src.write_bytes(SIGNATURE + frame({**Header().to_dict(), "version": 99}))
    with pytest.raises(NotARecording, match="header.version: 99 is newer"):
        RecordingReader(src)
    src.write_bytes(b"hello world, not a recording")
    with pytest.raises(NotARecording, match="no signature"):
        RecordingReader(src)
    with pytest.raises(RecordingError, match="cannot read"):
        RecordingReader(tmp_path / "missing.sxrec")


def test_unknown_record_types_are_kept_and_skipped_by_events(tmp_path):
    src = tmp_path / "r.sxrec"
    with RecordingWriter(src, Header()) as w:
        w.write_event(_events(1)[0], rt=1.0)
    with open(src, "ab") as f:                   # a record of a type this version does not write
        f.write(frame({"type": "note", "rt": 1.5, "text": "hello"}))
    r = RecordingReader(src)
    assert [(x.type, x.rt) for x in r] == [("event", 1.0), ("note", 1.5)]
    assert len(list(r.events())) == 1


def test_server_writer_interface(tmp_path):
    """What ``service.server`` records with: ``open_writer(path, characters=...)``,
    ``write(event_dict, received_unix_time)``."""
    src = tmp_path / "s.sxrec"
    w = open_writer(src, characters={"default": "0123456789abcdef"})
    e = _events(1)[0]
    w.write(e.to_dict(), w.header.start_time + 2.5)
    w.close()
    header, got, _ = read_events(src)
    assert header.characters == {"default": {"rig_hash": "0123456789abcdef"}}
    assert got == [(2.5, e)]


def test_the_frame_is_magic_length_crc_payload():
    import zlib
    b = frame({"type": "x"})
    body = msgpack.packb({"type": "x"})
    assert b[:4] == MAGIC and int.from_bytes(b[4:8], "little") == len(body)
    assert int.from_bytes(b[8:12], "little") == zlib.crc32(body) and b[12:] == body
