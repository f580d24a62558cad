"""The pose frame's ``limited`` field (docs/protocol.md): when the reach limits scale a region's
stroke, the frame names the region and the factor; under ``--paper`` (no limits) it never
appears. A real server process and subscriber."""
from __future__ import annotations

import msgpack
import numpy as np
import pytest

from service import protocol as P
from service.client import LocalServer


def _jaw_stroke(stroke=1):
    pts = [(0.5, 0.3), (0.5, 0.0), (0.5, 0.0)]          # at the jaw box's bottom: past the measured turn
    return [dict(kind="sample", t=0.01 * i + stroke, stroke=stroke, phase=ph, surface="canvas",
                 character="default", canvas="jaw", x=x, y=y)
            for i, (ph, (x, y)) in enumerate(zip(("down", "move", "up"), pts))]


def test_limited_round_trips_and_is_absent_when_empty():
    pos = np.zeros((29, 3))
    f = P.PoseFrame("default", 1, 2, 0.5, 1.0, ("jaw",), "0123456789abcdef", pos, limited={"jaw": 0.25})
    frames = f.encode()
    assert msgpack.unpackb(frames[1])["limited"] == {"jaw": 0.25}
    assert P.decode_update(frames).limited == {"jaw": 0.25}
    plain = P.PoseFrame("default", 1, 2, 0.5, 1.0, ("jaw",), "0123456789abcdef", pos).encode()
    assert "limited" not in msgpack.unpackb(plain[1]) and P.decode_update(plain).limited == {}
    head = msgpack.unpackb(frames[1])
    for bad in ({"jaw": 2.0}, {"jaw": "x"}, ["jaw"], {"jaw": 0.0}):
        head["limited"] = bad
        with pytest.raises(P.ProtocolError, match="limited"):
            P.decode_update([frames[0], msgpack.packb(head), frames[2]])


@pytest.mark.parametrize("paper", [False, True])
def test_server_frames_say_which_regions_the_limits_scaled(paper):
    args = ["--character", "default", "--publish-every-event"] + (["--paper"] if paper else [])
    with LocalServer(*args) as server, server.client(timeout=10.0) as client:
        sub = client.subscribe("default")
        for e in _jaw_stroke():
            client.send_event(e)
        frames = []
        while len(frames) < 2:
            f = sub.recv(timeout=10.0)
            assert f is not None
            if f.type == "pose":
                frames.append(f)
        sub.close()
    if paper:
        assert all(f.limited == {} for f in frames)
    else:
        assert set(frames[-1].limited) == {"jaw"} and 0 < frames[-1].limited["jaw"] < 1
