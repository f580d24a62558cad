"""evemu ``.events`` recordings decoded through the evdev path (:mod:`devices.evdev_decode`).

Format (evemu-record): ``N: <name>``, ``I: <bus> <vid> <pid> <version>`` (hex),
``A: <code> <min> <max> <fuzz> <flat> <resolution>`` per absolute axis, and per kernel event
``E: <sec>.<usec> <type> <code> <value>`` (type and code in hex, value decimal); ``#``
starts a comment (also after an ``E:`` line). ``B: <type> <bytes>`` lines are the
capability bitmasks (8 bytes a line, consecutive lines of one type continue it): the
``EV_KEY`` one says whether the pen reports proximity (``BTN_TOOL_*``); a device without
it strokes on tip contact alone (:mod:`devices.evdev_decode`). Without ``B:`` lines the
decoder decides from the events.

Files without ``A:`` lines (bare event dumps) get their axis ranges from the data: X / Y
span the positions seen while a tool is in proximity, the pressure maximum is the next
2^n - 1 at or above the largest pressure seen, tilt is taken as 0..127 (centred) when no
value is negative, else -64..63. Pass ``absinfo`` to override.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from devices.area import AreaMapping
from devices.errors import DeviceError
from devices.evdev_decode import (ABS_PRESSURE, ABS_TILT_X, ABS_TILT_Y, ABS_X, ABS_Y, EV_KEY, AbsInfo,
                                  EvdevPenDecoder, reports_proximity)
from devices.pen import PenStroker, pressure_max_from_data

from ..errors import MalformedInput


@dataclass
class EvemuRecording:
    """``events`` is [(t seconds, type, code, value)], times as recorded."""

    name: str = ""
    vid: int = 0
    pid: int = 0
    absinfo: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    bits: dict = field(default_factory=dict)   # event type -> capability bitmask bytes (B: lines)

    @property
    def key_codes(self):
        """The EV_KEY codes the device declares (``B: 01`` lines), or None without them."""
        mask = self.bits.get(EV_KEY)
        if mask is None:
            return None
        return [i * 8 + b for i, byte in enumerate(mask) for b in range(8) if byte >> b & 1]


def read_evemu(path) -> EvemuRecording:
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise MalformedInput(path, None, None, f"cannot read ({e.strerror or e})") from None
    rec = EvemuRecording()
    for n, line in enumerate(lines, 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tag, _, rest = line.partition(":")
        tokens = rest.split()
        if tag == "N":
            rec.name = rest.strip()
        elif tag == "I":
            try:
                rec.vid, rec.pid = int(tokens[1], 16), int(tokens[2], 16)
            except (IndexError, ValueError):
                raise MalformedInput(path, n, "I", f"expected <bus> <vid> <pid> <version>, got {rest.strip()!r}") from None
        elif tag == "B":
            try:
                typ, data = int(tokens[0], 16), bytes(int(x, 16) for x in tokens[1:])
            except (IndexError, ValueError):
                raise MalformedInput(path, n, "B", f"expected <type> <hex bytes>, got {rest.strip()!r:.60}") from None
            rec.bits[typ] = rec.bits.get(typ, b"") + data
        elif tag == "A":
            try:
                code, lo, hi = int(tokens[0], 16), int(tokens[1]), int(tokens[2])
                res = int(tokens[5]) if len(tokens) > 5 else 0
            except (IndexError, ValueError):
                raise MalformedInput(path, n, "A", f"expected <code> <min> <max> <fuzz> <flat> <res>, got {rest.strip()!r}") from None
            rec.absinfo[code] = AbsInfo(lo, hi, res)
        elif tag == "E":
            if len(tokens) != 4:
                raise MalformedInput(path, n, "E", f"expected <time> <type> <code> <value>, got {rest.strip()!r}")
            try:
                ev = (float(tokens[0]), int(tokens[1], 16), int(tokens[2], 16), int(tokens[3]))
            except ValueError:
                raise MalformedInput(path, n, "E", f"bad number in {rest.strip()!r}") from None
            if rec.events and ev[0] < rec.events[-1][0]:
                raise MalformedInput(path, n, "E", f"time {tokens[0]} goes backwards")
            rec.events.append(ev)
    if not rec.events:
        raise MalformedInput(path, None, "E", "no events in the file")
    return rec


def _proximity(rec: EvemuRecording):
    keys = rec.key_codes
    return None if keys is None else reports_proximity(keys)


def infer_absinfo(rec: EvemuRecording) -> dict:
    """Axis ranges from the data, for files without ``A:`` lines (see the module docstring)."""
    probe = EvdevPenDecoder({ABS_X: AbsInfo(0, 1), ABS_Y: AbsInfo(0, 1)}, proximity=_proximity(rec))
    xs, ys, top, tilts = [], [], 0, []
    for _, typ, code, value in rec.events:
        r = probe.feed(typ, code, value)
        if r is not None and r.in_range:
            xs.append(r.x)
            ys.append(r.y)
            top = max(top, probe.pressure)
            tilts += [probe.tilt_x, probe.tilt_y]
    if not xs:
        raise DeviceError("no pen positions in proximity: cannot infer the axis ranges")
    info = dict(rec.absinfo)
    info.setdefault(ABS_X, AbsInfo(min(xs), max(max(xs), min(xs) + 1)))
    info.setdefault(ABS_Y, AbsInfo(min(ys), max(max(ys), min(ys) + 1)))
    info.setdefault(ABS_PRESSURE, AbsInfo(0, pressure_max_from_data(top)))
    tilt = AbsInfo(-64, 63) if tilts and min(tilts) < 0 else AbsInfo(0, 127)
    info.setdefault(ABS_TILT_X, tilt)
    info.setdefault(ABS_TILT_Y, tilt)
    return info


def import_evemu(path, *, area=None, keep_aspect=None, character="default", absinfo=None):
    """(events [(rt, event)], source description, stats) of an evemu recording."""
    rec = read_evemu(path)
    inferred = not rec.absinfo and absinfo is None
    try:
        info = absinfo or (infer_absinfo(rec) if inferred else rec.absinfo)
        decoder = EvdevPenDecoder(info, proximity=_proximity(rec))
        mapping = AreaMapping(decoder.x_range, decoder.y_range, area=area, keep_aspect=keep_aspect)
    except DeviceError as e:
        raise MalformedInput(path, None, "A", str(e)) from None
    sid = f"evdev:{rec.vid:04x}:{rec.pid:04x}"
    stroker = PenStroker(mapping, source=sid, character=character)
    t0 = rec.events[0][0]
    events = []
    for t, typ, code, value in rec.events:
        r = decoder.feed(typ, code, value)
        if r is not None:
            s = stroker.feed(r, t - t0)
            if s is not None:
                events.append((t - t0, s))
    s = stroker.finish(rec.events[-1][0] - t0)
    if s is not None:
        events.append((rec.events[-1][0] - t0, s))
    desc = {"kind": "evemu", "id": sid, "name": rec.name, "file": Path(path).name,
            "x_range": list(decoder.x_range), "y_range": list(decoder.y_range),
            "axes_inferred": inferred, "area": mapping.describe()["rect"]}
    stats = {"kernel_events": len(rec.events), "frames": decoder.frames,
             "strokes": stroker.next_stroke - 1, "proximity": decoder.proximity is not False}
    return events, desc, stats
