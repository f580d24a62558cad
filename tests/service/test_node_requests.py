"""The Node.js client (``tests/node/requests.mjs``, written from ``docs/protocol.md`` alone)
sends requests and bad input to a real server; every reply is what the document says."""
from __future__ import annotations

import json
import subprocess

from service.client import LocalServer

from .test_server_replay import NODE_DIR, _node_modules

#: request name, error code, field, id echoed ("-": nil), as docs/protocol.md says
ERRORS = """
snapshot_int_character bad_request character 3
snapshot_unknown_character unknown_character character 4
op_not_a_string bad_request op 77
op_missing bad_request op 78
version_9 version v 79
unknown_op unknown_op op 82
not_msgpack malformed request -
not_a_map malformed request -
nested_too_deep malformed request -
too_large too_large request -
event_invalid_t invalid t 84
event_not_a_map bad_request event 85
event_stroke_beyond_int64 invalid stroke 86
load_character_path forbidden spec 87
record_on forbidden path 88
event_out_of_order out_of_order t 92
clear_unknown_region rejected - 95
"""


def test_requests_and_error_replies_as_documented():
    _node_modules()
    with LocalServer("--character", "default") as server:
        r = subprocess.run(["node", str(NODE_DIR / "requests.mjs"), "--commands", server.endpoints.commands[0],
                            "--events", server.endpoints.events[0]], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-3000:]
        log = server.log()
    out = json.loads(r.stdout)
    for line in ERRORS.strip().splitlines():
        name, code, field, rid = [None if x == "-" else x for x in line.split()]
        got = out[name]
        rid = None if rid is None else int(rid)
        assert (got["ok"], got["code"], got["field"], got["id"], got["v"]) == (False, code, field, rid, 1), (name, got)
        assert got["message"]
    for name in ("status_first", "snapshot_first", "v_left_out", "event_down", "event_move", "event_up",
                 "save_pose", "list_poses"):
        assert out[name]["ok"] is True, (name, out[name])
    assert out["req_socket"] == {"ok": True, "id": 96}
    # the rig-changed notice takes seq 1; the first pose frame is seq 2
    assert out["snapshot_first"]["seq"] == 1
    assert out["event_down"]["body"]["seq"] is None and out["event_move"]["body"]["seq"] == 2
    first, last = out["status_first"]["body"], out["status_last"]["body"]
    assert first["processing_us"] == {"events": 0, "p50": None, "p99": None, "max": None}
    assert set(first["counters"]) >= {"events", "accepted", "published", "requests", "strokes_expired"}
    assert first["files"] == {"load": [], "record": []} and first["curve"] is False
    # event vs request errors are counted apart
    assert last["rejected"] == {"invalid": 1}
    assert last["counters"]["events"] == 1 and last["counters"]["accepted"] == 4  # 3 samples + save_pose
    assert last["request_errors"]["bad_request"] == 4 and last["request_errors"]["malformed"] == 3
    assert "node-pose" in out["list_poses"]["body"]["poses"]
    # numbered events 0 1 2 5 6 0 1: numbers 3 and 4 never arrived; 0 again is a restart
    numbered = out["status_numbered"]["body"]["counters"]
    assert numbered["events"] == 1 + 7 and numbered["events_lost"] == 2
    assert first["counters"]["events_lost"] == 0
    assert "Traceback" not in log
