"""The page protocol: every WebSocket message the studio page may send, as a contract.

``docs/studio.md`` (*WebSocket /ws*) lists the same messages and fields; this module is what
the gateway checks each text frame against before anything of it goes further:

- :func:`parse`: one text frame -> a JSON object, refusing what JSON would smuggle in (NaN,
  Infinity, ``1e400``, nesting deeper than the server's ``MAX_DEPTH``);
- :func:`check`: the message against :data:`MESSAGES` -- its ``type``, its fields (an unknown
  field is refused, never forwarded), their kinds and sizes, and the values the server would
  keep (a key time on the timeline, a pose name that makes a file). Pointer and command
  values are then validated by ``devices.browser`` / ``core.events`` as for every source.

Nothing of the page's chooses how the gateway talks to the server: ``timeout``, ``v`` and
``id`` of the ZeroMQ request are the gateway's own. Every refusal is a :class:`Refused`
(``field``, ``message``, ``code``), answered ``{"type": "error", ...}`` on the same socket.
"""
from __future__ import annotations

import json
import math

from core.events import COMMANDS, MAX_ID_LEN

from ..limits import key_time_problem, pose_name_problem
from ..protocol import MAX_DEPTH, MAX_MESSAGE, pack, within_depth

#: Fields every message may carry: its ``type`` and the page's own ``id`` (echoed on replies).
ENVELOPE = ("type", "id")
#: Pointers a page may hold down at once (pens, fingers); a further ``pointerdown`` is refused.
MAX_POINTERS = 16
#: Coalesced samples of one ``pointermove`` (a 240 Hz pen on a 60 Hz display sends 4-5).
MAX_COALESCED = 64
#: Longest ``spec`` (a character file's path) of a page's ``load_character``.
MAX_SPEC = 1024

POINTER_EVENTS = ("pointerdown", "pointermove", "pointerup", "pointercancel")
#: Per-sample fields of a pointer message (also each entry of ``coalesced``).
SAMPLE_FIELDS = {"timeStamp": "number", "x": "number", "y": "number", "pressure": "number",
                 "tiltX": "number", "tiltY": "number", "px": "number", "py": "number",
                 "camera": "map", "origin": "list", "direction": "list", "billboard": "map"}
#: A request's fields by ``op``: the server requests a page may make (read-only or session
#: configuration; pose changes are commands, which go through the events path), with what the
#: server's op reads.
REQUEST_FIELDS = {
    "status": {},
    "snapshot": {"character": "name"},
    "state": {"character": "name", "overlay": "bool"},
    "list_poses": {"character": "name"},
    "keys": {"character": "name"},
    "follow": {"character": "name", "leader": "name?"},
    "load_character": {"spec": "spec", "name": "name?", "leader": "name?"},
    "take_start": {"name": "name", "replace": "bool"},     # (a server that keeps takes)
    "take_stop": {},
}

#: The contract: ``type`` -> {field: kind} (besides :data:`ENVELOPE`). ``command`` and
#: ``request`` messages add the fields of their command (``core.events.COMMANDS``) or op
#: (:data:`REQUEST_FIELDS`).
MESSAGES = {
    "pointer": {"event": "pointer_event", "pointerId": "pointer_id", "pointerType": "name",
                "character": "name", "surface": "name", "canvas": "name", "layout": "bool",
                "region": "name", "coalesced": "samples", **SAMPLE_FIELDS},
    "command": {"command": "command", "character": "name"},
    "request": {"op": "op"},
    "ping": {"t": "number?"},
}
_ARG_KINDS = {"str": "name", "int": "number", "float": "number", "vec3": "list", "state": "map"}


class Refused(Exception):
    """A page message the gateway refuses: becomes ``{"type": "error", field, code, message}``."""

    def __init__(self, field, message, code="bad_request"):
        self.field, self.message, self.code = field, message, code
        super().__init__(message)


# ----------------------------------------------------------------------------- parsing
def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def _finite(text):
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"{text[:40]} is out of range for a number")
    return v


def _int64(text):
    if len(text) > 20 or not -2 ** 63 <= (v := int(text)) < 2 ** 63:
        raise ValueError(f"{text[:40]} is out of range for an integer (64 bits)")
    return v


def parse(text: str) -> dict:
    """One text frame -> its JSON object; :class:`Refused` (``field: message``) otherwise.
    Numbers are finite doubles or 64-bit integers, as everywhere on the server's wire."""
    try:
        msg = json.loads(text, parse_constant=_no_constant, parse_float=_finite, parse_int=_int64)
    except RecursionError:
        raise Refused("message", f"nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as e:          # JSONDecodeError, a bad number, an int of too many digits
        raise Refused("message", f"not JSON ({str(e)[:200]})") from None
    if not isinstance(msg, dict):
        raise Refused("message", f"expected a JSON object, got {type(msg).__name__}")
    if not within_depth(msg):
        raise Refused("message", f"nested deeper than {MAX_DEPTH} levels")
    return msg


# ----------------------------------------------------------------------------- checking
def _kind_ok(kind: str, v) -> bool:
    if kind.endswith("?"):
        if v is None:
            return True
        kind = kind[:-1]
    t = type(v)
    if kind == "number":
        return (t is int or t is float) and math.isfinite(v)
    if kind in ("name", "command", "op", "pointer_event"):
        return t is str and 0 < len(v) <= MAX_ID_LEN
    if kind == "spec":
        return t is str and 0 < len(v) <= MAX_SPEC
    if kind == "pointer_id":
        return (t is int and abs(v) < 2 ** 53) or (t is str and len(v) <= MAX_ID_LEN)
    if kind == "bool":
        return t is bool
    if kind == "list":
        return t is list and len(v) <= 16
    if kind == "map":
        return t is dict
    if kind == "samples":
        return t is list and len(v) <= MAX_COALESCED
    return False


_EXPECTED = {"number": "a finite number", "name": f"a string of 1-{MAX_ID_LEN} characters",
             "command": "a command name", "op": "an op name", "pointer_event": "a pointer event type",
             "spec": f"a path of at most {MAX_SPEC} characters", "bool": "true or false",
             "pointer_id": "an integer or a short string", "list": "a list of at most 16 numbers",
             "map": "an object", "samples": f"a list of at most {MAX_COALESCED} samples"}


def _check_fields(msg: dict, fields: dict, where: str = "") -> None:
    for k, v in msg.items():
        kind = fields.get(k)
        if kind is None:
            if k in ENVELOPE and not where:
                continue
            known = sorted(set(fields) | (set() if where else set(ENVELOPE)))
            raise Refused(where + str(k)[:40], f"unknown field (this message has: {', '.join(known)})",
                          "unknown_field")
        if not _kind_ok(kind, v):
            raise Refused(where + k, f"expected {_EXPECTED[kind.rstrip('?')]}"
                          f"{' or null' if kind.endswith('?') else ''}, got {json.dumps(v)[:40]}")


def _id_ok(v) -> bool:
    t = type(v)
    return v is None or (t is str and len(v) <= MAX_ID_LEN) or (t is int and abs(v) < 2 ** 53)


def id_of(msg: dict):
    """The message's ``id`` when it is one the contract allows (echoed on its answer), else None."""
    v = msg.get("id")
    return v if _id_ok(v) else None


class PageState:
    """What the contract remembers of one page: the pointers it holds down."""

    __slots__ = ("pointers",)

    def __init__(self):
        self.pointers = set()


def check(msg: dict, state: PageState) -> str:
    """Check a parsed message against the contract; returns its ``type``. Raises :class:`Refused`."""
    kind = msg.get("type")
    if type(kind) is not str or kind not in MESSAGES:
        raise Refused("type", f"{kind!r:.40} is not one of {sorted(MESSAGES)}")
    if not _id_ok(msg.get("id")):
        raise Refused("id", f"expected a string of at most {MAX_ID_LEN} characters or an integer")
    fields = MESSAGES[kind]
    if kind == "command":
        name = msg.get("command")
        if type(name) is not str or name not in COMMANDS:
            raise Refused("command", f"unknown command {str(name)[:40]!r} (known: {sorted(COMMANDS)})")
        fields = {**fields, **{a: _ARG_KINDS[k.rstrip("?")] + ("?" if k.endswith("?") else "")
                               for a, k in COMMANDS[name].items()}}
    elif kind == "request":
        op = msg.get("op")
        if type(op) is not str or op not in REQUEST_FIELDS:
            hint = (" (pose changes are commands: {\"type\": \"command\"})"
                    if type(op) is str and (op in COMMANDS or op == "load_state") else "")
            raise Refused("op", f"{str(op)[:40]!r} is not one of {list(REQUEST_FIELDS)}{hint}")
        fields = {**fields, **REQUEST_FIELDS[op]}
    _check_fields(msg, fields)
    if kind == "pointer":
        _check_pointer(msg, state)
    elif kind == "command":
        _check_values(msg)
    return kind


def _check_pointer(msg: dict, state: PageState) -> None:
    event = msg.get("event")
    if event is None:
        raise Refused("event", "missing (pointerdown | pointermove | pointerup | pointercancel)")
    if event not in POINTER_EVENTS:    # (a str: the contract's kind of "event")
        raise Refused("event", f"{event[:40]!r} is not one of {list(POINTER_EVENTS)}")
    for i, s in enumerate(msg.get("coalesced") or ()):
        if type(s) is not dict:
            raise Refused(f"coalesced[{i}]", "expected a sample object")
        _check_fields(s, SAMPLE_FIELDS, f"coalesced[{i}].")
    pid = msg.get("pointerId", 0)
    if event == "pointerdown":
        if pid not in state.pointers and len(state.pointers) >= MAX_POINTERS:
            raise Refused("pointerId", f"{MAX_POINTERS} pointers are down already (the most); "
                          "lift one (pointerup) first", "limit")
        state.pointers.add(pid)
    elif event in ("pointerup", "pointercancel"):
        state.pointers.discard(pid)


def _check_values(msg: dict) -> None:
    """What the server would keep, refused here with its own rules (``service.limits``)."""
    name = msg["command"]
    if name == "set_key" and msg.get("time") is not None:
        why = key_time_problem(msg["time"])
        if why is not None:
            raise Refused("time", why, "invalid")
    elif name == "save_pose" and msg.get("name") is not None:
        why = pose_name_problem(msg["name"])
        if why is not None:
            raise Refused("name", why, "invalid")


def check_size(event: dict) -> None:
    """An event too large for the server's ``MAX_MESSAGE`` (msgpack can be larger than its
    JSON: ``0.5`` takes 9 bytes) is refused here, at once: the server could not read whose it
    was, so no echo would ever answer it."""
    n = len(pack(event))
    if n > MAX_MESSAGE:
        raise Refused("message", f"{n} bytes as msgpack, more than the server takes ({MAX_MESSAGE})", "too_large")


def request_fields(msg: dict) -> dict:
    """The fields of a checked ``request`` the server's op reads (nothing of the envelope)."""
    return {k: v for k, v in msg.items() if k not in ENVELOPE and k != "op"}


__all__ = ["MESSAGES", "PageState", "Refused", "check", "check_size", "id_of", "parse", "request_fields"]
