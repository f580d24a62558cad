"""Deterministic replay: a recording through the posing session on a virtual clock.

``replay(events, character, out)`` applies every event to a
:class:`core.posing.PosingSession` in recorded order and writes one pose record per pose
update. Time is virtual: by default nothing waits (as fast as possible); ``realtime=True``
paces events by their receive times (``speed`` times faster). The output never depends on
the pacing or the machine: it is a function of the events and the character only.

Pose stream formats (``docs/recording-format.md``):

- ``jsonl``: one line per pose, exactly
  ``{"seq": 1, "t": 0.016, "character": "default", "joints": {"<joint>": [x, y, z], ...}}``
  -- keys in that order, joints sorted by name, floats as Python's ``repr`` (shortest
  round-trip form), ``", "`` and ``": "`` separators (what ``json.dumps`` writes).
- ``msgpack``: the same maps, one after another (read with ``msgpack.Unpacker``).

An event the core rejects (``StrokeError``, ``RegionError``, ...) is counted in the result
and replay goes on; the state is as the core left it.
"""
from __future__ import annotations

import json
import math
import struct
import time
from dataclasses import dataclass, field

import msgpack
import numpy as np
import orjson

from core import kernels
from core.errors import CoreError

FORMATS = ("jsonl", "msgpack")
MAX_LISTED = 20


_ROW = struct.Struct(">BBdBdBd")   # msgpack: fixarray(3) of three float64


def json_floats(values) -> bytes:
    """``json.dumps`` of a list of floats, byte for byte (``"[x, y, z]"``: each float's
    ``repr``, the shortest form that reads back to it, and ``", "``), at C speed. orjson
    writes the same shortest digits; its text differs only where Python switches to an
    exponent (``1e-05``, ``1e-08``: orjson writes ``0.00001``, ``1e-8``) and for NaN and
    infinities (orjson: ``null``), so those lists -- rare in a face's coordinates -- take
    ``json.dumps`` itself (as does everything, should an orjson release write the boundary
    cases otherwise: checked at import)."""
    if _ORJSON_AGREES:
        s = orjson.dumps(values).decode()      # (str's "in" is several times faster than bytes')
        if "e" not in s and "n" not in s and "0.0000" not in s:
            return s.replace(",", ", ").encode()
    return json.dumps(values).encode()


_BOUNDARY = [1e16, 9999999999999998.0, 1e15, 1e-4, 1.5e-4, 9.999e-5, 1e-5, 1e-7, 0.1, -0.0, 5e-324,
             1.7976931348623157e308, 2.0 ** 53 + 1.0, 123.456, 0.30000000000000004, math.nan, math.inf, -math.inf]
_ORJSON_AGREES = True                          # (while json_floats is checked against json.dumps:)
_ORJSON_AGREES = all(json_floats([x]) == json.dumps([x]).encode() for x in _BOUNDARY)


class PoseStreamWriter:
    """Write pose records for one character in one of :data:`FORMATS`.

    A pose update usually moves one region, so each joint's encoded text is kept and only
    the joints whose position changed are encoded again. Output is buffered (``live=True``:
    written through after every pose); call :meth:`flush` at the end.

    Parameters
    ----------
    f : binary file
    fmt : "jsonl" | "msgpack"
    joint_names : (J,) rig order of the positions passed to :meth:`write`
    character : the name written in every record
    """

    BUFFER = 1 << 20

    def __init__(self, f, fmt: str, joint_names, character: str, *, live: bool = False):
        if fmt not in FORMATS:
            raise ValueError(f"pose format {fmt!r} is not one of {list(FORMATS)}")
        self.f, self.fmt, self.character, self.live = f, fmt, character, live
        names = list(joint_names)
        self._order = sorted(range(len(names)), key=lambda i: names[i])
        self._names = [names[i] for i in self._order]
        self._slot = [0] * len(names)          # rig index -> position in the sorted output
        for k, i in enumerate(self._order):
            self._slot[i] = k
        self._packer = msgpack.Packer(use_bin_type=True)
        if fmt == "jsonl":
            self._prefix = [json.dumps(n).encode() + b": " for n in names]
            self._jmid = f', "character": {json.dumps(character)}, "joints": {{'.encode()
        else:
            pk = self._packer.pack
            self._prefix = [pk(n) for n in names]
            n = len(names)
            maphead = bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big") if n < 65536 \
                else b"\xdf" + n.to_bytes(4, "big")
            self._mhead = b"\x84" + pk("seq")
            self._mmid = pk("character") + pk(character) + pk("joints") + maphead
        self._encode = self._encode_jsonl if fmt == "jsonl" else self._encode_msgpack
        self._last, self._cache = None, None
        self._buf, self._size = [], 0

    def record(self, seq: int, t: float, positions) -> dict:
        """The pose record as a dict (what the jsonl line / msgpack map encode)."""
        rows = positions.tolist()
        return {"seq": seq, "t": float(t), "character": self.character,
                "joints": {n: rows[i] for n, i in zip(self._names, self._order)}}

    def _encode_jsonl(self, i, r):
        return self._prefix[i] + json_floats(r)

    def _encode_msgpack(self, i, r):
        return self._prefix[i] + _ROW.pack(0x93, 0xCB, r[0], 0xCB, r[1], 0xCB, r[2])

    def write(self, seq: int, t: float, positions) -> None:
        """positions : (J, 3) float, rig order."""
        pos = positions
        if type(pos) is not np.ndarray or pos.dtype != np.float64 or pos.ndim != 2 or not pos.flags.c_contiguous:
            pos = np.array(pos, dtype=np.float64)
        last, cache, enc, slot = self._last, self._cache, self._encode, self._slot
        if last is None or last.shape != pos.shape:
            self._last = pos.copy()
            cache = self._cache = [None] * len(pos)
            self._moved = np.empty(len(pos), dtype=np.int64)
            self._rows = np.empty_like(pos)
            for i, r in enumerate(pos.tolist()):
                cache[slot[i]] = enc(i, r)
        else:
            k = kernels.changed_rows(pos, last, self._moved, self._rows)   # (and last = pos)
            if k:
                for i, r in zip(self._moved[:k].tolist(), self._rows[:k].tolist()):
                    cache[slot[i]] = enc(i, r)
        if self.fmt == "jsonl":
            data = b"".join([b'{"seq": ', b"%d" % seq, b', "t": ', json_floats([float(t)])[1:-1], self._jmid,
                             b", ".join(cache), b"}}\n"])
        else:
            pk = self._packer.pack
            data = b"".join([self._mhead, pk(seq), b"\xa1t", pk(float(t)), self._mmid, *cache])
        self._buf.append(data)
        self._size += len(data)
        if self.live or self._size >= self.BUFFER:
            self.flush()

    def flush(self) -> None:
        if self._buf:
            self.f.write(b"".join(self._buf))
            self._buf, self._size = [], 0
        if self.live:
            self.f.flush()


@dataclass
class ReplayResult:
    events: int = 0
    poses: int = 0
    rejected: int = 0
    rejections: list = field(default_factory=list)   # first MAX_LISTED: (index, rt, message)
    seconds: float = 0.0                              # recorded span (last rt - first rt)

    def summary(self) -> str:
        s = f"{self.events} events, {self.poses} poses, {self.rejected} rejected"
        return s + f", {self.seconds:.3f} s recorded"


class Pacer:
    """Virtual clock: ``wait(rt)`` returns at once, or (realtime) sleeps until ``rt / speed``
    seconds after the first event."""

    def __init__(self, realtime: bool = False, speed: float = 1.0, clock=time.monotonic, sleep=time.sleep):
        if not speed > 0:
            raise ValueError(f"speed: {speed} must be > 0")
        self.realtime, self.speed, self.clock, self.sleep = realtime, speed, clock, sleep
        self._start = None

    def wait(self, rt: float) -> None:
        if not self.realtime:
            return
        if self._start is None:
            self._start = (self.clock(), rt)
        w0, r0 = self._start
        delay = w0 + (rt - r0) / self.speed - self.clock()
        if delay > 0:
            self.sleep(delay)


def replay(events, character, out=None, *, fmt: str = "jsonl", realtime: bool = False,
           speed: float = 1.0, session=None, pacer: Pacer | None = None, on_pose=None) -> ReplayResult:
    """Replay ``(rt, event)`` pairs onto ``character``.

    Parameters
    ----------
    events : iterable of (rt, event), recorded order
    character : core Character (the session is built on it unless ``session`` is given)
    out : binary file for the pose stream, or None
    on_pose : optional callable(seq, pose)
    """
    if session is None:
        from core.posing import PosingSession
        session = PosingSession(character)
    pacer = pacer or Pacer(realtime, speed)
    writer = None
    if out is not None:
        writer = PoseStreamWriter(out, fmt, character.rig.joint_names, character.name, live=pacer.realtime)
    res = ReplayResult()
    seq, first, rt, i = 0, None, None, -1
    realtime = pacer.realtime
    for i, (rt, ev) in enumerate(events):
        if first is None:
            first = rt
        if realtime:
            pacer.wait(rt)
        try:
            pose = session.apply(ev)
        except CoreError as e:
            res.rejected += 1
            if len(res.rejections) < MAX_LISTED:
                res.rejections.append((i, rt, f"{type(e).__name__}: {e}"))
            continue
        if pose is None:
            continue
        seq += 1
        if writer is not None:
            writer.write(seq, pose.t, pose.positions)
        if on_pose is not None:
            on_pose(seq, pose)
    res.events, res.poses = i + 1, seq
    res.seconds = 0.0 if first is None else rt - first
    if writer is not None:
        writer.flush()
    return res
