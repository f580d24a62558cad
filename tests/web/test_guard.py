"""``service/web/guard.py`` on its own: the byte-bounded send queue, the Host and Origin rules
(the gateway tests repeat them over real sockets)."""
from __future__ import annotations

from service.web.guard import ConnectionGuard, Outbox, host_allowed, same_origin, trusted_names


def test_outbox_is_bounded_in_bytes_and_keeps_order():
    box = Outbox(100)
    assert box.append("a" * 60) and box.append("b" * 40)
    assert not box.append("c")                       # full: refused, nothing dropped
    assert box.bytes == 100 and box.popleft() == "a" * 60 and box.bytes == 40
    assert box.append("d" * 60) and [box.popleft(), box.popleft()] == ["b" * 40, "d" * 60]
    assert not box and box.bytes == 0
    assert box.append("x" * 500)                     # one big reply passes alone ...
    assert not box.append("y")                       # ... and nothing joins it
    box.clear()
    assert box.bytes == 0 and not box


def test_host_names_the_studio():
    names = trusted_names("127.0.0.1", ["studio.example"])
    assert "localhost" in names and "studio.example" in names and "127.0.0.1" not in names
    for ok in ("127.0.0.1:8765", "localhost:8765", "[::1]:8765", "192.168.1.5:8765", "Studio.Example:8765"):
        assert host_allowed(ok, 8765, names), ok
    for bad in ("evil.example:8765", "127.0.0.1:8766", "localhost", "", None, "127.0.0.1:x", "a b:8765",
                "localhost.evil.example:8765", "127.0.0.1.nip.io:8765"):
        assert not host_allowed(bad, 8765, names), bad
    assert host_allowed("localhost", 80, names)


def test_same_origin_only():
    assert same_origin({}, "127.0.0.1:8765") is None
    assert same_origin({"Origin": "http://127.0.0.1:8765", "Sec-Fetch-Site": "same-origin"}, "127.0.0.1:8765") is None
    assert same_origin({"Sec-Fetch-Site": "none"}, "127.0.0.1:8765") is None
    for headers in ({"Origin": "http://evil.example"}, {"Origin": "null"}, {"Origin": "http://127.0.0.1:8766"},
                    {"Origin": "file://"}, {"Sec-Fetch-Site": "cross-site"}, {"Sec-Fetch-Site": "same-site"}):
        assert same_origin(headers, "127.0.0.1:8765") is not None, headers


class _Transport:
    def __init__(self):
        self.aborted = False

    def abort(self):
        self.aborted = True


def test_connection_guard_makes_room_from_the_idlest():
    g = ConnectionGuard(2)
    a, b, c, d = (_Transport() for _ in range(4))
    assert g.admit(a) and g.admit(b)
    with g.busy(a):
        assert g.admit(c)                            # b was idle: closed to make room
        assert b.aborted and not a.aborted and g.evicted == 1
        with g.busy(c):
            assert not g.admit(d) and g.refused == 1 # every connection busy: refused
    g.lost(a)
    assert g.admit(d) and len(g.open) == 2
