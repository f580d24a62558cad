"""Counting events lost on the way in from the senders' numbers (``service/losses.py``), and
the Python client's numbering: the rules of ``docs/protocol.md`` at the unit level (the real
server's count behind an oversized frame: ``test_server_security.py``)."""
from __future__ import annotations

import collections

import msgpack
import zmq

from service.client import Client, Endpoints
from service.losses import LossCount

A, B = ("default", "pen-a"), ("default", "pen-b")


def _count(numbers, limit=4096):
    counters = collections.Counter()
    losses = LossCount(counters, limit)
    gaps = [losses.seen(key, n) for key, n in numbers]
    return counters["events_lost"], gaps


def test_in_order_nothing_is_lost():
    assert _count([(A, n) for n in range(5)]) == (0, [0] * 5)


def test_a_gap_is_counted_once_when_the_next_number_arrives():
    lost, gaps = _count([(A, 0), (A, 1), (A, 4), (A, 5), (A, 9)])
    assert lost == 2 + 3 and gaps == [0, 0, 2, 0, 3]


def test_a_lower_number_is_a_restarted_sender():
    """0 again (a new process), or any number below the expected one: nothing lost, and the
    count goes on from the new number."""
    lost, gaps = _count([(A, 0), (A, 1), (A, 2), (A, 0), (A, 1), (A, 1), (A, 3)])
    assert gaps == [0, 0, 0, 0, 0, 0, 1] and lost == 1


def test_the_first_number_seen_is_the_start():
    """A sender the server has not seen (it started before the server, or numbers from 100)."""
    assert _count([(A, 100), (A, 101)]) == (0, [0, 0])


def test_each_character_and_source_is_counted_apart():
    lost, _ = _count([(A, 0), (B, 0), (A, 1), (B, 3), (("twin", "pen-a"), 5), (A, 2)])
    assert lost == 2


def test_the_table_is_bounded_and_forgets_the_least_recently_seen():
    counters = collections.Counter()
    losses = LossCount(counters, limit=2)
    losses.seen(A, 0)
    losses.seen(B, 0)
    losses.seen(A, 1)                       # A is now the most recently seen
    losses.seen(("default", "pen-c"), 0)    # over the limit: B is forgotten
    assert len(losses) == 2 and B not in losses.expected
    assert losses.seen(B, 7) == 0           # taken as B's first number: nothing counted
    assert losses.seen(A, 2) == 0 and counters["events_lost"] == 0


def test_a_refused_event_with_a_readable_number_is_not_lost():
    counters = collections.Counter()
    losses = LossCount(counters)
    losses.seen(A, 0)
    losses.seen_refused({"kind": "sample", "t": 0, "source": "pen-a", "x": "bad", "n": 1})
    losses.seen_refused({"kind": "sample", "t": 0, "source": "pen-a", "n": "two"})   # unreadable: lost
    assert losses.seen(A, 3) == 1 and counters["events_lost"] == 1


def test_the_client_numbers_what_it_pushes_per_character_and_source(tmp_path):
    ctx = zmq.Context.instance()
    pull = ctx.socket(zmq.PULL)
    port = pull.bind_to_random_port("tcp://127.0.0.1")
    ev = {"kind": "command", "command": "reset", "t": 0.0}
    try:
        c = Client(Endpoints(events=[f"tcp://127.0.0.1:{port}"]))
        for d in (ev, dict(ev, source="pen"), ev, dict(ev, n=99), dict(ev, character="twin"),
                  dict(ev, source="pen", character=None)):
            c.send_event(d)
        got = [msgpack.unpackb(pull.recv(), raw=False) for _ in range(6) if pull.poll(5000)]
        raw = Client(Endpoints(events=[f"tcp://127.0.0.1:{port}"]), number_events=False)
        raw.send_event(ev)
        raw.send_event(dict(ev, n=41))
        got += [msgpack.unpackb(pull.recv(), raw=False) for _ in range(2) if pull.poll(5000)]
        c.close()
        raw.close()
    finally:
        pull.close()
    # default/default: 0, 1, 2 (its own n=99 replaced); default/pen: 0, 1; twin: 0; unnumbered
    assert [(d.get("character"), d.get("source"), d.get("n")) for d in got] == [
        (None, None, 0), (None, "pen", 0), (None, None, 1), (None, None, 2), ("twin", None, 0),
        (None, "pen", 1), (None, None, None), (None, None, 41)]
