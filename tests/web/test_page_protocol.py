"""The page protocol's contract (``service/web/page_protocol.py``) on its own, and the docs that
state it: every message, field, command argument and request field the contract allows is in
``docs/studio.md`` (*WebSocket /ws*), and nothing else gets through."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from core.events import COMMANDS
from service.limits import MAX_FILE_NAME, MAX_KEY_TIME, key_time_problem, pose_name_problem
from service.web.page_protocol import (ENVELOPE, MAX_COALESCED, MAX_POINTERS, MESSAGES, REQUEST_FIELDS,
                                       SAMPLE_FIELDS, PageState, Refused, check, id_of, parse)

DOCS = Path(__file__).resolve().parents[2] / "docs" / "studio.md"


def _section() -> str:
    text = DOCS.read_text()
    start = text.index("## WebSocket `/ws`")
    return text[start:text.index("\n## ", start + 1)]


def test_docs_list_every_message_and_field_of_the_contract():
    doc = _section()
    words = set(re.findall(r"`([A-Za-z_]+)`|\"([A-Za-z_]+)\"", doc))
    named = {a or b for a, b in words}
    for kind, fields in MESSAGES.items():
        assert kind in named, kind
        for f in fields:
            assert f in named, (kind, f)
    for op, fields in REQUEST_FIELDS.items():
        assert op in named, op
        for f in fields:
            assert f in named, (op, f)
    for command, args in COMMANDS.items():
        assert command in named, command
        for a in args:
            assert a in named, (command, a)
    for f in SAMPLE_FIELDS:
        assert f in named, f
    for number in (f"{MAX_COALESCED}", f"{MAX_POINTERS}", "64 KiB", f"{MAX_KEY_TIME:g}", f"{MAX_FILE_NAME}"):
        assert number in doc, number


def refused(msg, state=None):
    with pytest.raises(Refused) as e:
        check(parse(msg if isinstance(msg, str) else json.dumps(msg)), state or PageState())
    return e.value


def test_parse_refuses_what_json_would_smuggle_in():
    for text, problem in (('{"t": NaN}', "not JSON"), ('{"t": Infinity}', "not JSON"),
                          ('{"t": 1e400}', "out of range"), ('{"t": ' + "9" * 30 + "}", "out of range"),
                          ("[" * 50_000, "nested"), ('{"a": ' + "[" * 40 + "]" * 40 + "}", "nested"),
                          ("[1]", "JSON object"), ("", "not JSON")):
        with pytest.raises(Refused) as e:
            parse(text)
        assert problem in e.value.message and e.value.field == "message", (text[:40], e.value.message)
    assert parse('{"t": 1.5, "n": -9223372036854775808}') == {"t": 1.5, "n": -2 ** 63}


def test_unknown_fields_are_refused_by_name():
    for msg, field in (({"type": "ping", "t": 1, "x": 2}, "x"),
                       ({"type": "request", "op": "status", "timeout": 9}, "timeout"),
                       ({"type": "request", "op": "state", "character": "default", "spec": "x"}, "spec"),
                       ({"type": "command", "command": "reset", "region": "brow_l"}, "region"),
                       ({"type": "command", "command": "save_pose", "name": "a", "state": {}}, "state"),
                       ({"type": "pointer", "event": "pointermove", "coalesced": [{"x": 1, "canvas": "a"}]},
                        "coalesced[0].canvas")):
        e = refused(msg)
        assert e.field == field and e.code == "unknown_field", (msg, e.field)


def test_kinds_and_sizes():
    assert refused({"type": "ping", "t": "1"}).field == "t"
    assert refused({"type": "ping", "id": "x" * 129}).field == "id"
    assert refused({"type": "ping", "id": {"a": 1}}).field == "id"
    assert refused({"type": ["ping"]}).field == "type"
    assert refused({"type": "request", "op": ["status"]}).field == "op"
    assert refused({"type": "command", "command": {"x": 1}}).field == "command"
    assert refused({"type": "request", "op": "load_character", "spec": "x" * 5000}).field == "spec"
    assert refused({"type": "request", "op": "state", "overlay": 1}).field == "overlay"
    assert refused({"type": "pointer", "event": "pointermove", "coalesced": [{}] * (MAX_COALESCED + 1)}).field == "coalesced"
    assert refused({"type": "pointer", "event": "click"}).field == "event"
    assert "pose changes are commands" in refused({"type": "request", "op": "load_state"}).message
    assert id_of({"id": "a"}) == "a" and id_of({"id": [1]}) is None and id_of({"id": 2 ** 52}) == 2 ** 52 and id_of({"id": 2 ** 60}) is None
    state = PageState()
    assert check({"type": "request", "op": "follow", "character": "a", "leader": None}, state) == "request"
    assert check({"type": "command", "command": "load_pose", "name": "a", "from": "twin"}, state) == "command"


def test_pointers_down_are_capped_per_page():
    state = PageState()
    for i in range(MAX_POINTERS):
        assert check({"type": "pointer", "event": "pointerdown", "pointerId": i}, state) == "pointer"
    assert refused({"type": "pointer", "event": "pointerdown", "pointerId": 99}, state).code == "limit"
    check({"type": "pointer", "event": "pointerdown", "pointerId": 3}, state)     # the same again: fine
    check({"type": "pointer", "event": "pointerup", "pointerId": 3}, state)
    check({"type": "pointer", "event": "pointerdown", "pointerId": 99}, state)


def test_values_the_server_would_keep():
    assert key_time_problem(0) is None and key_time_problem(MAX_KEY_TIME) is None
    for t in (-5, -1e-9, MAX_KEY_TIME + 1e-6, 1e300, float("nan"), True, "1"):
        assert "timeline" in key_time_problem(t)
    assert pose_name_problem("smile") is None and pose_name_problem("a/b é") is None
    assert pose_name_problem("x" * 245) is None                      # 245 + ".pose.json" = 255 bytes
    assert "file name of 256 bytes" in pose_name_problem("x" * 246)
    assert pose_name_problem("é" * 40) is None                       # 40 x "%C3%A9": 240 + 10 bytes
    assert "file name of 256 bytes" in pose_name_problem("é" * 41)
    assert refused({"type": "command", "command": "set_key", "time": -5}).code == "invalid"
    assert refused({"type": "command", "command": "save_pose", "name": "/" * 100}).code == "invalid"
    check({"type": "command", "command": "set_key", "time": 1.5}, PageState())


def test_pose_positions_stop_between_frames(default_character):
    from characters.gltf_build import pose_positions
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > 3
    with pytest.raises(InterruptedError, match="after 3 frames"):
        pose_positions(default_character, [{"regions": {}}] * 100, stop=stop)
    assert len(calls) == 4


def test_docs_state_the_gateways_default_limits():
    from service.web.guard import GatewayLimits
    lim = GatewayLimits()
    text = DOCS.read_text()
    table = text[text.index("## Limits and what the gateway trusts"):]
    table = table[:table.index("\n## ")]
    assert f"{lim.max_queued_bytes // (1024 * 1024)} MiB of JSON (`max_queued_bytes`" in table
    assert "64 (`max_pages`; at most an eighth of the fd limit)" in table and lim.max_pages <= 64
    assert f"{lim.idle_timeout:g} s (`idle_timeout`" in table
    assert f"{lim.max_frames:,} (`max_frames`" in table and lim.max_frames >= MAX_KEY_TIME * 60 + 2
    assert f"{lim.max_busy} (`max_busy`)" in table
    assert f"{lim.max_page_characters} (`max_page_characters`" in table
    assert lim.max_ws_message == 64 * 1024 and "64 KiB (the server's `--max-message`)" in table
