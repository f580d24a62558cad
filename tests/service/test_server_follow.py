"""One stroke stream drives several characters live (retargeting), each on its own topic."""
from __future__ import annotations

import numpy as np
import pytest

from core.events import event_from_dict
from core.posing import PosingSession, retarget
from service.client import LocalServer

from .server_helpers import finish_push, start_push, stroke_events, take, write_jsonl


@pytest.fixture(scope="module")
def lps_file(lee_perry_smith_path, tmp_path_factory):
    """The Lee Perry-Smith head (CC-BY 3.0), auto-rigged, saved as a character file."""
    from characters.autorig import lee_perry_smith_character
    from characters.format import save_character
    ch = lee_perry_smith_character(lee_perry_smith_path)
    return ch, save_character(ch, tmp_path_factory.mktemp("lps"))


def _offline(leader, follower, events):
    """[(leader positions, follower positions)] per pose, as the server retargets them."""
    driver, other = PosingSession(leader), PosingSession(follower)
    out = []
    for d in events:
        pose = driver.apply(event_from_dict(d))
        if pose is not None:
            out.append([np.asarray(p.positions, dtype="<f4")
                        for p in (pose, retarget(driver, other, pose.changed))])
    return out


def test_leader_stream_is_retargeted_onto_a_different_head(default_character, lps_file, tmp_path):
    lps, path = lps_file
    events = stroke_events(default_character)
    expected = _offline(default_character, lps, events)
    with LocalServer("-c", "default", "-c", f"lps={path}", "--follow", "--publish-every-event") as server:
        c = server.client(timeout=10.0)
        status = c.status()["characters"]
        assert status["lps"]["leader"] == "default" and status["default"]["leader"] is None
        sub = c.subscribe(["default", "lps"])
        assert sub.snapshot("lps").rig.joint_names == lps.rig.joint_names
        pusher = start_push(server.endpoints, write_jsonl(tmp_path / "s.jsonl", events))
        frames = take(sub, 2 * len(expected))
        assert finish_push(pusher) == len(events)
        lead = [f for f in frames if f.character == "default"]
        follow = [f for f in frames if f.character == "lps"]
        assert len(lead) == len(follow) == len(expected)
        for f, g, (pl, pf) in zip(lead, follow, expected):
            np.testing.assert_array_equal(f.positions, pl)
            np.testing.assert_array_equal(g.positions, pf)
            assert g.t == f.t and g.ts == f.ts
        # each topic has its own sequence numbers, without gaps
        assert [f.seq for f in follow] == list(range(2, 2 + len(expected)))
        assert not np.allclose(follow[-1].positions, lps.rig.rest_positions.astype("<f4"))
        # following can be stopped at run time: then only the leader moves
        assert c.request("follow", character="lps", leader=None)["leader"] is None
        more = [dict(e, t=e["t"] + 100.0, stroke=e["stroke"] + 1000) for e in events[:24]]
        pusher = start_push(server.endpoints, write_jsonl(tmp_path / "t.jsonl", more))
        extra = take(sub, len(_offline(default_character, lps, more)))
        finish_push(pusher)
        assert {f.character for f in extra} == {"default"}
        sub.close()
        c.close()


def test_twins_share_a_stream_on_separate_topics(default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=1)
    with LocalServer("-c", "default", "-c", "twin=default", "--follow", "--publish-every-event") as server:
        c = server.client(timeout=10.0)
        only_twin = c.subscribe("twin")
        pusher = start_push(server.endpoints, write_jsonl(tmp_path / "s.jsonl", events))
        n = len(_offline(default_character, default_character, events))
        frames = take(only_twin, n)
        finish_push(pusher)
        assert {f.character for f in frames} == {"twin"}
        np.testing.assert_array_equal(frames[-1].positions, c.snapshot("default").positions)
        only_twin.close()
        c.close()
