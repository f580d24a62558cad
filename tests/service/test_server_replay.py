"""A recorded session pushed into a real server reaches Python and Node subscriber processes
as exactly the poses offline replay produces (default character, canvas strokes)."""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from service.client import LocalServer

from tests.conftest import require_tools

from .server_helpers import (ROOT, SUBSCRIBER, finish, offline_replay, push, start, start_python,
                             stroke_events, wait_file, write_jsonl)

NODE_DIR = ROOT / "tests" / "node"


def _node_modules() -> None:
    """Install the Node client's two packages when missing (skip only without npm)."""
    if (NODE_DIR / "node_modules" / "zeromq").is_dir() and (NODE_DIR / "node_modules" / "@msgpack").is_dir():
        return
    _, npm = require_tools("node", "npm", why="the Node.js client test needs them")
    r = subprocess.run([npm, "install", "--no-audit", "--no-fund"], cwd=NODE_DIR, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, f"npm install failed: {r.stderr[-2000:]}"


@pytest.fixture(scope="module")
def session(default_character, tmp_path_factory):
    events = stroke_events(default_character)
    path = write_jsonl(tmp_path_factory.mktemp("session") / "strokes.jsonl", events)
    return path, events, offline_replay(default_character, events)


def _check(lines, expected, snapshot_positions):
    snap, frames = lines[0]["snapshot"], lines[1:]
    np.testing.assert_array_equal(np.array(snap["positions"], dtype="<f4"), snapshot_positions)
    assert len(frames) == len(expected)
    seqs = [f["seq"] for f in frames]
    assert seqs == list(range(snap["seq"] + 1, snap["seq"] + 1 + len(expected)))
    for f, (changed, pos) in zip(frames, expected):
        assert tuple(f["changed"]) == changed
        np.testing.assert_array_equal(np.array(f["positions"], dtype="<f4"), pos)
    assert frames[-1]["gaps"] == 0


def test_python_and_node_subscribers_receive_the_offline_replay(session, default_character, tmp_path):
    path, events, expected = session
    assert len(expected) > 50  # the session does pose the face
    _node_modules()
    rest = np.asarray(default_character.rig.rest_positions, dtype="<f4")
    with LocalServer("--character", "default", "--publish-every-event") as server:
        eps = json.dumps(server.endpoints.to_map())
        py = start_python(SUBSCRIBER, eps, "default", len(expected), tmp_path / "py.ready")
        node = start(["node", NODE_DIR / "subscriber.mjs", "--poses", server.endpoints.poses[0],
                      "--commands", server.endpoints.commands[0], "--character", "default",
                      "--count", len(expected), "--timeout-ms", 20000,
                      "--ready-file", tmp_path / "node.ready"])
        wait_file(tmp_path / "py.ready", py)
        wait_file(tmp_path / "node.ready", node)
        assert push(server.endpoints, path) == len(events)
        rc_py, py_lines, py_err = finish(py)
        rc_node, node_lines, node_err = finish(node)
        assert rc_py == 0, py_err
        assert rc_node == 0, node_err
        status = server.client().status()
    _check(py_lines, expected, rest)
    _check(node_lines, expected, rest)
    assert node_lines[0]["snapshot"]["joint_names"] == list(default_character.rig.joint_names)
    assert node_lines[0]["snapshot"]["parents"] == default_character.rig.parents.tolist()
    assert status["counters"].get("accepted", 0) == len(events)
    assert status["rejected"] == {}
    assert status["processing_us"]["events"] == len(events) and status["processing_us"]["p50"] > 0
