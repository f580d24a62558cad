"""The project's field validators: one small set for every input that enters from outside.

Events (``core/events.py``), pose states (``core/poses.py``), character files
(``characters/format.py``) and recording headers (``recordings/format.py``) check their fields
with these, so a bad value gets the same words wherever it enters:
``x: expected a number, got str``, ``d[2]: must be >= 0, got -0.1``, ``seq: not a finite
number (inf)``.

Each validator takes the value and the field's name (as the message shows it) and returns the
clean value (floats, ints, tuples); ``error(field, problem)`` builds the caller's own exception
(default :class:`FieldError`; ``EventError`` and ``PoseError`` have the same signature, and a
file format passes a small lambda that adds its path).
"""
from __future__ import annotations

import math

from .errors import CoreError

#: Integers stay within int64 (what msgpack and the recordings carry).
INT_MIN, INT_MAX = -(1 << 63), (1 << 63) - 1


class FieldError(CoreError):
    """A field of some input is wrong: ``field`` and ``problem``."""

    def __init__(self, field: str, problem: str):
        self.field, self.problem = field, problem
        super().__init__(f"{field}: {problem}")


def short(v, n: int = 40) -> str:
    """A bounded repr for messages (safe on huge or deep values)."""
    if isinstance(v, (dict, list, tuple)) and len(v) > 8:
        return f"a {type(v).__name__} of {len(v)}"
    r = repr(v)
    return r if len(r) <= n else r[:n - 3] + "..."


def lookup(table: dict, name, what: str, error):
    """``table[name]``; an unknown name is ``error("unknown <what> 'name' (have [...])")``."""
    try:
        return table[name]
    except (KeyError, TypeError):
        raise error(f"unknown {what} {name!r} (have {sorted(table)})") from None


def number(v, field: str, *, lo=None, hi=None, positive: bool = False, error=FieldError) -> float:
    """A finite int or float (not a bool) as float, optionally within [lo, hi] or > 0."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise error(field, f"expected a number, got {type(v).__name__}")
    try:
        x = float(v)
    except OverflowError:
        raise error(field, "not a finite number (an integer too large for a float)") from None
    if not math.isfinite(x):
        raise error(field, f"not a finite number ({x})")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise error(field, f"{x} outside [{lo}, {hi}]")
    if positive and x <= 0:
        raise error(field, f"must be > 0, got {x}")
    return x


def integer(v, field: str, *, lo: int = INT_MIN, hi: int = INT_MAX, error=FieldError) -> int:
    """An int (a float with an integer value is taken), not a bool, within [lo, hi]."""
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise error(field, f"expected an integer, got {short(v)}")
    if not lo <= v <= hi:
        if v < lo and hi == INT_MAX:
            raise error(field, "expected a positive integer, got " + short(v) if lo == 1
                        else f"must be >= {lo}, got {short(v)}")
        raise error(field, f"{short(v)} outside [{lo}, {hi}]")
    return v


def text(v, field: str, *, max_len: int | None = None, error=FieldError) -> str:
    """A non-empty string, at most ``max_len`` characters."""
    if not isinstance(v, str) or not v:
        raise error(field, f"expected a non-empty string, got {short(v)}")
    if max_len is not None and len(v) > max_len:
        raise error(field, f"longer than {max_len} characters")
    return v


def vector(v, field: str, n: int = 3, *, nonnegative: bool = False, nonzero: bool = False,
           error=FieldError) -> tuple:
    """``n`` finite numbers as a tuple of floats; each element is named ``field[i]``."""
    if not isinstance(v, (list, tuple)) or len(v) != n:
        want = "[x, y, z]" if n == 3 else f"a list of {n} numbers"
        raise error(field, f"expected {want}, got {short(v)}")
    out = []
    for i, c in enumerate(v):            # the common case inline (events carry many vectors)
        t = type(c)
        if (t is float and math.isfinite(c)) or (t is int and INT_MIN <= c <= INT_MAX):
            out.append(float(c))
        else:
            out.append(number(c, f"{field}[{i}]", error=error))
    out = tuple(out)
    if nonnegative:
        for i, c in enumerate(out):
            if c < 0:
                raise error(f"{field}[{i}]", f"must be >= 0, got {c}")
    if nonzero and not any(out):
        raise error(field, "zero-length vector")
    return out


def points(v, field: str, dim: int, *, min_count: int = 2, max_count: int | None = None,
           error=FieldError) -> list:
    """A list of ``min_count``..``max_count`` points of ``dim`` finite numbers (lists of
    floats); point i is ``field[i]``, its coordinate k ``field[i][k]``."""
    if not isinstance(v, (list, tuple)) or len(v) < min_count:
        raise error(field, f"expected a list of at least {min_count} points, got {short(v)}")
    if max_count is not None and len(v) > max_count:
        raise error(field, f"{len(v)} points: at most {max_count}")
    out = []
    for i, p in enumerate(v):
        f = f"{field}[{i}]"
        if not isinstance(p, (list, tuple)) or len(p) != dim:
            raise error(f, f"expected {dim} numbers, got {short(p)}")
        out.append([number(x, f"{f}[{k}]", error=error) for k, x in enumerate(p)])
    return out
