"""A real capture (Cintiq evemu, MIT, Red Hat evemu-devices) published into a running server,
recorded there with the recording writer, and replayed offline: the server's recording gives
the same pose stream as the capture itself."""
from __future__ import annotations

import time

from recordings.format import RecordingReader
from sketchx.cli import main
from service.client import LocalServer

CINTIQ = "tablets/evemu/Wacom-Cintiq-13HD-touch-Pen.events"


def test_publish_record_replay(shared_assets, tmp_path):
    capture = tmp_path / "capture.sxrec"
    assert main(["recording", "import", str(shared_assets / CINTIQ), "--out", str(capture),
                 "--character", "default"]) == 0
    sent = sum(1 for _ in RecordingReader(capture).events())
    server_rec = tmp_path / "server.sxrec"
    with LocalServer("--character", "default", "--allow-record", tmp_path) as server:
        with server.client(timeout=10.0) as c:
            c.record(True, server_rec)
            assert main(["replay", str(capture), "--publish", server.endpoints.events[0]]) == 0
            deadline = time.monotonic() + 30
            while c.status()["counters"].get("events", 0) < sent and time.monotonic() < deadline:
                time.sleep(0.05)
            status = c.status()
            c.record(False)
    assert status["counters"]["events"] == sent
    reader = RecordingReader(server_rec)
    assert "default" in reader.header.characters
    got = [e for _, e in reader.events()]
    assert got == [e for _, e in RecordingReader(capture).events()]
    assert [e.n for e in got] == list(range(sent))          # replay --publish numbered them
    assert status["counters"]["events_lost"] == 0
    for src, out in ((capture, "a.jsonl"), (server_rec, "b.jsonl")):
        assert main(["replay", str(src), "--out", str(tmp_path / out)]) == 0
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
    assert (tmp_path / "a.jsonl").stat().st_size > 0
