"""The one event type: everything that enters the server is a stroke sample or a command.

Events are validated once, where they enter (:func:`event_from_dict`); inside, they are
trusted. The dict form is the wire form (msgpack on ZeroMQ) and the JSON-lines form of
recordings (``docs/events.md``); :meth:`to_dict` and :func:`event_from_dict` round-trip.

A stroke sample targets one surface:

- ``canvas``: ``canvas`` names a 2D canvas; ``x``, ``y`` are the canvas's own normalised
  coordinates in [0, 1], x to the right, y up. (``layout: true`` instead means x, y are
  coordinates in the whole canvas layout and the canvas under the pen-down point takes
  the stroke.)
- ``mesh``: a world ray ``origin`` + ``direction`` (metres, world frame), or the camera form
  ``px``, ``py`` + ``camera: {view, projection, viewport}`` (``core/camera.py``), turned into
  the ray at validation. The region is the
  one owning the joint nearest the stroke's first hit, unless ``region`` names it.
- ``billboard``: a world ray and ``billboard: {"point": [..], "normal": [..]}`` (the plane
  the stroke is drawn on; ``normal`` faces the viewer). Without ``billboard`` the region's
  current billboard is used.

Any event may carry ``n``, the sender's own number of it: 0, 1, 2, ... per (``character``,
``source``), so that the server can count events lost on the way in (``docs/protocol.md``,
*Numbered events*). It is the sender's bookkeeping, not part of what the event means:
the posing core ignores it and two events that differ only in ``n`` are equal.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import fields
from .errors import EventError

PHASES = ("down", "move", "up", "cancel")
SURFACES = ("canvas", "mesh", "billboard")
#: The canvas coordinates (x and y) a canvas sample may have: a little outside the canvas's own
#: [0, 1]^2 is allowed (drawing past its edge). The studio page clamps to it (held to it by
#: tests/web/test_page_rules.py).
CANVAS_RANGE = (-1.0, 2.0)
_XY_LO, _XY_HI = CANVAS_RANGE

#: Each command with its required argument names (and their kinds).
COMMANDS = {
    "set_displacement": {"region": "str", "d": "vec3", "group": "str?"},
    "move_edit_point": {"region": "str", "index": "int", "x": "float", "y": "float", "group": "str?"},
    "move_edit_point_world": {"region": "str", "index": "int", "position": "vec3", "group": "str?"},
    "clear_region": {"region": "str"},
    "reset": {},
    "set_billboard": {"region": "str", "point": "vec3", "normal": "vec3"},
    "save_pose": {"name": "str"},
    "load_pose": {"name": "str", "from": "str?"},
    "set_key": {"time": "float"},
    "delete_key": {"time": "float"},
    "undo": {},
    "redo": {},
    "apply_state": {"state": "state"},
    "mirror_region": {"region": "str"},
    "mirror_pose": {},
}
#: An argument kind ending in ``?`` is optional (left out of ``args`` when absent).
#: ``group`` (the live edits: d, edit points) names the gesture a command belongs to: the
#: commands of one drag or slider move from one source share it and are one undo step
#: (``core/history.py``).
#: ``load_pose``'s ``from`` names another character whose saved pose to load: the server
#: resolves it into ``apply_state`` with that pose's state (what it records and applies).

MAX_ID_LEN = 128


def _given(d, key, required: bool) -> bool:
    """Whether ``d`` has a non-null ``key``; a missing required one is an error."""
    if key not in d or d[key] is None:
        if required:
            raise EventError(key, "missing")
        return False
    return True


# The fields of an event are checked with the project's one set of validators (core/fields.py).
def _float(d, key, *, required=True, default=None, lo=None, hi=None):
    return fields.number(d[key], key, lo=lo, hi=hi, error=EventError) if _given(d, key, required) else default


def _str(d, key, *, required=True, default=None):
    return fields.text(d[key], key, max_len=MAX_ID_LEN, error=EventError) if _given(d, key, required) else default


def _int(d, key, *, required=True, default=None, lo=fields.INT_MIN):
    return fields.integer(d[key], key, lo=lo, error=EventError) if _given(d, key, required) else default


def numbering(d):
    """``((character, source), n)`` of a decoded event map whose ``n``, ``character`` and
    ``source`` are valid, else None; never raises. For an event refused by a later field: it
    arrived, so the server does not count its number as lost."""
    if not isinstance(d, dict):
        return None
    try:
        n = _int(d, "n", required=False, lo=0)
        if n is None:
            return None
        return (_str(d, "character", required=False, default="default"),
                _str(d, "source", required=False, default="default")), n
    except EventError:
        return None


def _vec3(d, key, *, required=True, nonzero=False):
    return fields.vector(d[key], key, nonzero=nonzero, error=EventError) if _given(d, key, required) else None


def _camera_ray(d):
    """The camera form of a mesh/billboard sample: pixel ``px``, ``py`` + ``camera``
    {``view``, ``projection``: 16 numbers column-major, ``viewport``: [x, y, w, h]}."""
    from .camera import matrix_from_column_major, pixel_ray
    cam = d["camera"]
    if not isinstance(cam, dict):
        raise EventError("camera", "expected {view, projection, viewport}")
    mats = {}
    for key in ("view", "projection"):
        v = cam.get(key)
        if not isinstance(v, (list, tuple)):
            raise EventError(f"camera.{key}", "expected 16 numbers (column-major)")
        try:
            mats[key] = matrix_from_column_major(v)
        except (ValueError, TypeError) as e:
            raise EventError(f"camera.{key}", str(e)) from None
    vp = cam.get("viewport")
    if not isinstance(vp, (list, tuple)) or len(vp) != 4 or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in vp):
        raise EventError("camera.viewport", "expected [x, y, width, height] in pixels")
    px, py = _float(d, "px"), _float(d, "py")
    try:
        o, v = pixel_ray(px, py, mats["view"], mats["projection"], vp)
    except ValueError as e:
        raise EventError("camera", str(e)) from None
    return tuple(float(c) for c in o), tuple(float(c) for c in v)


def _pose_state(d, key):
    """A pose state argument (``core.poses``), validated and cleaned."""
    from .poses import PoseError, validate_state
    if key not in d or d[key] is None:
        raise EventError(key, "missing")
    try:
        return validate_state(d[key], key)
    except PoseError as e:
        raise EventError(e.field, e.problem) from None


@dataclass(frozen=True)
class Billboard:
    """A 2.5D canvas: a plane through ``point`` whose ``normal`` faces the viewer."""

    point: tuple
    normal: tuple


@dataclass(frozen=True)
class StrokeSample:
    """One sample of a stroke, as drawn (paper §4: s_0..s_{n-1})."""

    t: float
    stroke: int
    phase: str
    surface: str
    character: str = "default"
    source: str = "default"
    canvas: str | None = None
    x: float | None = None
    y: float | None = None
    layout: bool = False
    origin: tuple | None = None
    direction: tuple | None = None
    billboard: Billboard | None = None
    region: str | None = None
    pressure: float = 1.0
    tilt_x: float = 0.0
    tilt_y: float = 0.0
    n: int | None = field(default=None, compare=False)  # the sender's number (per character, source)

    kind = "sample"

    def to_dict(self) -> dict:
        d = {"t": self.t, "kind": "sample", "stroke": self.stroke, "phase": self.phase,
             "surface": self.surface, "character": self.character, "source": self.source}
        if self.n is not None:
            d["n"] = self.n
        if self.surface == "canvas":
            if self.canvas is not None:
                d["canvas"] = self.canvas
            if self.layout:
                d["layout"] = True
            d["x"], d["y"] = self.x, self.y
        else:
            d["origin"], d["direction"] = list(self.origin), list(self.direction)
            if self.billboard is not None:
                d["billboard"] = {"point": list(self.billboard.point), "normal": list(self.billboard.normal)}
            if self.region is not None:
                d["region"] = self.region
        d["pressure"] = self.pressure
        if self.tilt_x or self.tilt_y:
            d["tilt_x"], d["tilt_y"] = self.tilt_x, self.tilt_y
        return d


@dataclass(frozen=True)
class Command:
    """A session command (set displacement, move an edit point, save pose, set key, ...)."""

    t: float
    command: str
    args: dict = field(default_factory=dict)
    character: str = "default"
    source: str = "default"
    n: int | None = field(default=None, compare=False)  # the sender's number (per character, source)

    kind = "command"

    def to_dict(self) -> dict:
        d = {"t": self.t, "kind": "command", "command": self.command,
             "character": self.character, "source": self.source}
        if self.n is not None:
            d["n"] = self.n
        for k, v in self.args.items():
            d[k] = list(v) if isinstance(v, tuple) else v
        return d


Event = StrokeSample | Command

_FMAX = 1.7976931348623157e308
_INT_MIN, _INT_MAX = fields.INT_MIN, fields.INT_MAX
_SAMPLE_FIELDS = {f: None for f in StrokeSample.__dataclass_fields__}


def _ident(v, default="default"):
    """An optional id field in its plainest form (a non-empty str of at most MAX_ID_LEN, or
    absent), else None."""
    if v is None:
        return default
    if type(v) is str and 0 < len(v) <= MAX_ID_LEN:
        return v
    return None


def _plain_canvas_sample(d):
    """The StrokeSample of a canvas sample whose fields all come in their plainest form (the
    stream of every tablet and mouse), or None to leave it to the full rules of
    :func:`event_from_dict` -- which accept exactly what this accepts, and build the same
    sample (tested). Per event at tablet rates, so no per-field function calls."""
    t, x, y, stroke = d.get("t"), d.get("x"), d.get("y"), d.get("stroke")
    if not (type(t) is float and 0.0 <= t <= _FMAX and type(x) is float and _XY_LO <= x <= _XY_HI
            and type(y) is float and _XY_LO <= y <= _XY_HI and type(stroke) is int
            and _INT_MIN <= stroke <= _INT_MAX):
        return None
    phase, canvas = d.get("phase"), d.get("canvas")
    if phase not in PHASES or type(phase) is not str or type(canvas) is not str \
            or not 0 < len(canvas) <= MAX_ID_LEN or d.get("layout") not in (None, False):
        return None
    character, source = _ident(d.get("character")), _ident(d.get("source"))
    pressure, tx, ty, n = d.get("pressure"), d.get("tilt_x"), d.get("tilt_y"), d.get("n")
    if character is None or source is None or not (n is None or (type(n) is int and 0 <= n <= _INT_MAX)) \
            or not (pressure is None or (type(pressure) is float and 0.0 <= pressure <= 1.0)) \
            or not (tx is None or (type(tx) is float and -90.0 <= tx <= 90.0)) \
            or not (ty is None or (type(ty) is float and -90.0 <= ty <= 90.0)):
        return None
    sample = object.__new__(StrokeSample)
    fields_ = sample.__dict__          # frozen: the fields are set once, here, as __init__ would
    fields_.update(_SAMPLE_FIELDS)
    fields_.update(t=t, stroke=stroke, phase=phase, surface="canvas", character=character,
                   source=source, canvas=canvas, x=x, y=y, layout=False,
                   pressure=1.0 if pressure is None else pressure,
                   tilt_x=0.0 if tx is None else tx, tilt_y=0.0 if ty is None else ty, n=n)
    return sample


def event_from_dict(d) -> Event:
    """Validate a decoded event (from msgpack or JSON) and build it.

    Raises :class:`~core.errors.EventError` naming the first bad field. Unknown extra
    fields are ignored (outside tools may add their own).
    """
    if type(d) is dict and d.get("surface") == "canvas" and d.get("kind") == "sample":
        sample = _plain_canvas_sample(d)
        if sample is not None:
            return sample
    return _checked_event(d)


def _checked_event(d) -> Event:
    """:func:`event_from_dict` by the full rules, field by field."""
    if not isinstance(d, dict):
        raise EventError("event", f"expected a map, got {type(d).__name__}")
    kind = d.get("kind")
    t = _float(d, "t", lo=0.0)
    character = _str(d, "character", required=False, default="default")
    source = _str(d, "source", required=False, default="default")
    n = _int(d, "n", required=False, lo=0)
    if kind == "sample":
        stroke = _int(d, "stroke")
        phase = _str(d, "phase")
        if phase not in PHASES:
            raise EventError("phase", f"{phase!r} is not one of {list(PHASES)}")
        surface = _str(d, "surface")
        if surface not in SURFACES:
            raise EventError("surface", f"{surface!r} is not one of {list(SURFACES)}")
        common = dict(t=t, stroke=stroke, phase=phase, surface=surface, character=character,
                      source=source, n=n,
                      pressure=_float(d, "pressure", required=False, default=1.0, lo=0.0, hi=1.0),
                      tilt_x=_float(d, "tilt_x", required=False, default=0.0, lo=-90.0, hi=90.0),
                      tilt_y=_float(d, "tilt_y", required=False, default=0.0, lo=-90.0, hi=90.0))
        if surface == "canvas":
            layout = bool(d.get("layout", False))
            canvas = _str(d, "canvas", required=not layout)
            lim = dict(lo=_XY_LO, hi=_XY_HI)  # CANVAS_RANGE: a little past the canvas's edge
            return StrokeSample(canvas=canvas, layout=layout, x=_float(d, "x", **lim),
                                y=_float(d, "y", **lim), **common)
        if d.get("origin") is None and d.get("camera") is not None:
            origin, direction = _camera_ray(d)
        else:
            origin = _vec3(d, "origin")
            direction = _vec3(d, "direction", nonzero=True)
        bb = None
        if surface == "billboard" and d.get("billboard") is not None:
            b = d["billboard"]
            if not isinstance(b, dict):
                raise EventError("billboard", "expected {point, normal}")
            try:
                bb = Billboard(_vec3(b, "point"), _vec3(b, "normal", nonzero=True))
            except EventError as e:
                raise EventError(f"billboard.{e.field}", e.problem) from None
        region = _str(d, "region", required=False)
        return StrokeSample(origin=origin, direction=direction, billboard=bb, region=region, **common)
    if kind == "command":
        name = _str(d, "command")
        if name not in COMMANDS:
            raise EventError("command", f"unknown command {name!r} (known: {sorted(COMMANDS)})")
        args = {}
        for key, typ in COMMANDS[name].items():
            if typ.endswith("?"):
                if d.get(key) is None:
                    continue
                typ = typ[:-1]
            if typ == "str":
                args[key] = _str(d, key)
            elif typ == "int":
                args[key] = _int(d, key)
            elif typ == "float":
                args[key] = _float(d, key)
            elif typ == "vec3":
                args[key] = _vec3(d, key)
            elif typ == "state":
                args[key] = _pose_state(d, key)
        return Command(t=t, command=name, args=args, character=character, source=source, n=n)
    raise EventError("kind", f"expected 'sample' or 'command', got {kind!r:.40}")
