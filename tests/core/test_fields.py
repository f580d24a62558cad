"""The one set of field validators (core/fields.py): the same words wherever a value enters."""
import math

import pytest

from core import fields
from core.errors import CoreError, EventError
from core.events import event_from_dict
from core.poses import PoseError, validate_state


@pytest.mark.parametrize("call, field, problem", [
    (lambda: fields.number("a", "x"), "x", "expected a number, got str"),
    (lambda: fields.number(True, "x"), "x", "expected a number, got bool"),
    (lambda: fields.number(math.inf, "x"), "x", "not a finite number (inf)"),
    (lambda: fields.number(10 ** 400, "x"), "x", "not a finite number (an integer too large for a float)"),
    (lambda: fields.number(3.0, "x", lo=0, hi=2), "x", "3.0 outside [0, 2]"),
    (lambda: fields.number(0, "s", positive=True), "s", "must be > 0, got 0.0"),
    (lambda: fields.integer(1.5, "i"), "i", "expected an integer, got 1.5"),
    (lambda: fields.integer(0, "v", lo=1), "v", "expected a positive integer, got 0"),
    (lambda: fields.integer(1 << 64, "i"), "i", "18446744073709551616 outside [-9223372036854775808, 9223372036854775807]"),
    (lambda: fields.text("", "name"), "name", "expected a non-empty string, got ''"),
    (lambda: fields.text("abc", "name", max_len=2), "name", "longer than 2 characters"),
    (lambda: fields.vector([1, 2], "d"), "d", "expected [x, y, z], got [1, 2]"),
    (lambda: fields.vector([1, -2, 3], "d", nonnegative=True), "d[1]", "must be >= 0, got -2.0"),
    (lambda: fields.vector([0, 0, 0], "n", nonzero=True), "n", "zero-length vector"),
    (lambda: fields.points([[0, 0]], "ep", 2), "ep", "expected a list of at least 2 points, got [[0, 0]]"),
    (lambda: fields.points([[0, 0], [0, "y"]], "ep", 2), "ep[1][1]", "expected a number, got str"),
    (lambda: fields.points([[0, 0]] * 5, "ep", 2, max_count=4), "ep", "5 points: at most 4"),
])
def test_each_validator_names_the_field_and_the_problem(call, field, problem):
    with pytest.raises(fields.FieldError) as e:
        call()
    assert (e.value.field, e.value.problem) == (field, problem)
    assert isinstance(e.value, CoreError)


def test_clean_values():
    assert fields.number(2, "x") == 2.0 and isinstance(fields.number(2, "x"), float)
    assert fields.integer(3.0, "i") == 3
    assert fields.vector([1, 2, 3], "d") == (1.0, 2.0, 3.0)
    assert fields.points([[0, 1], (2, 3)], "ep", 2) == [[0.0, 1.0], [2.0, 3.0]]


def test_events_and_poses_say_the_same_words():
    base = {"kind": "sample", "t": 0.0, "stroke": 1, "phase": "down", "surface": "canvas", "canvas": "c", "y": 0}
    with pytest.raises(EventError, match=r"^x: not a finite number \(nan\)$"):
        event_from_dict({**base, "x": math.nan})
    bad = {"regions": {"r": {"surface": "canvas", "d": [0, 0, 0], "edit_points": [[0, math.nan], [1, 1]]}}}
    with pytest.raises(PoseError, match=r"^pose.regions.r.edit_points\[0\]\[1\]: not a finite number \(nan\)$"):
        validate_state(bad)
