"""The sender's number of an event (``n``): validated where the event enters, kept by
``to_dict``, ignored by equality and by the posing core."""
import pytest

from core.errors import EventError
from core.events import event_from_dict, numbering

SAMPLE = {"kind": "sample", "t": 0.5, "stroke": 1, "phase": "down", "surface": "canvas", "canvas": "brow_l",
          "x": 0.2, "y": 0.5, "source": "pen"}
COMMAND = {"kind": "command", "command": "reset", "t": 0.5, "character": "twin"}


@pytest.mark.parametrize("d", [SAMPLE, COMMAND])
def test_n_round_trips_and_is_not_part_of_equality(d):
    e = event_from_dict({**d, "n": 7})
    assert e.n == 7 and e.to_dict()["n"] == 7 and event_from_dict(e.to_dict()).n == 7
    plain = event_from_dict(d)
    assert plain.n is None and "n" not in plain.to_dict()
    assert e == plain                        # the sender's bookkeeping, not what the event means
    assert event_from_dict({**d, "n": 3.0}).n == 3 and event_from_dict({**d, "n": None}).n is None


@pytest.mark.parametrize("n, problem", [
    (-1, "must be >= 0, got -1"),
    (1.5, "expected an integer, got 1.5"),
    (True, "expected an integer, got True"),
    ("3", "expected an integer, got '3'"),
    (1 << 63, "9223372036854775808 outside [0, 9223372036854775807]"),
])
def test_a_bad_n_names_the_field(n, problem):
    for d in (SAMPLE, COMMAND):
        with pytest.raises(EventError) as e:
            event_from_dict({**d, "n": n})
        assert (e.value.field, e.value.problem) == ("n", problem)


def test_numbering_of_a_refused_event():
    """What the server reads of an event that fails validation further on."""
    assert numbering({**SAMPLE, "x": "left", "n": 4}) == (("default", "pen"), 4)
    assert numbering({**COMMAND, "command": "nope", "n": 0}) == (("twin", "default"), 0)
    for bad in ({**SAMPLE, "x": "left"}, {**SAMPLE, "n": -1}, {**SAMPLE, "source": 5, "n": 1}, [1], None):
        assert numbering(bad) is None
