"""The recording file: a header and framed msgpack records, append-only.

Layout (``docs/recording-format.md``)::

    file   = SIGNATURE record*            SIGNATURE = 89 53 58 52 45 43 0d 0a  ("\\x89SXREC\\r\\n")
    record = MAGIC length crc payload     MAGIC = a7 53 58 72; length, crc: uint32 little-endian
                                          crc = CRC-32 (zlib) of the payload; payload = msgpack map

The first record is the header (``{"type": "header", "version": 1, ...}``); every other
record is ``{"type": "event", "rt": <receive time, s since start>, "event": <event dict>}``
(or another ``type``, kept and skipped by readers that don't know it).

Crash safety: the writer appends whole records and flushes each one, so a file cut
anywhere (power loss, kill -9) holds every record written before the cut plus at most one
partial record. The reader returns every complete record and then reports the partial one
as a :class:`TornTail` ("torn tail at offset N"); damage *followed by* intact records is
corruption, raised as :class:`~recordings.errors.CorruptRecord`.
"""
from __future__ import annotations

import datetime
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import msgpack

from core import fields
from core.errors import EventError
from core.events import event_from_dict

from .errors import BadRecord, CorruptRecord, NotARecording, RecordingError

SIGNATURE = b"\x89SXREC\r\n"
MAGIC = b"\xa7SXr"
FRAME = struct.Struct("<4sII")
MAX_RECORD = 16 << 20
VERSION = 1
SUFFIX = ".sxrec"


def character_identity(character) -> dict:
    """``{"rig_hash", "setup_hash"}`` of a core Character."""
    return {"rig_hash": character.rig_hash(), "setup_hash": character.setup_hash()}


@dataclass(frozen=True)
class Header:
    """What a recording is of.

    ``characters`` : {name: {"rig_hash": .., "setup_hash": ..}} of the characters posed
        (empty: not tied to a character)
    ``sources`` : list of source descriptions (``Source.describe()``)
    ``start_time`` : unix time of receive time rt = 0
    """

    version: int = VERSION
    start_time: float = 0.0
    characters: dict = field(default_factory=dict)
    sources: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @classmethod
    def create(cls, character=None, sources=(), start_time=None, meta=None, characters=None) -> "Header":
        """A header for a new recording.

        ``character`` : a core Character (its identity is recorded) or None;
        ``characters`` : {name: identity dict, or a rig-hash string} for several.
        """
        chars = {}
        for name, ident in (characters or {}).items():
            chars[str(name)] = dict(ident) if isinstance(ident, dict) else {"rig_hash": str(ident)}
        if character is not None:
            chars[character.name] = character_identity(character)
        return cls(VERSION, time.time() if start_time is None else float(start_time), chars,
                   [dict(s) for s in sources], dict(meta or {}))

    @property
    def character(self):
        """(name, identity) of the only character, or None."""
        return next(iter(self.characters.items())) if len(self.characters) == 1 else None

    def to_dict(self) -> dict:
        iso = datetime.datetime.fromtimestamp(self.start_time, datetime.timezone.utc).isoformat()
        return {"type": "header", "format": "sketchx-recording", "version": self.version,
                "start_time": self.start_time, "start_iso": iso, "characters": self.characters,
                "sources": self.sources, "meta": self.meta}

    @classmethod
    def from_dict(cls, d, path="<recording>") -> "Header":
        if not isinstance(d, dict) or d.get("type") != "header":
            raise NotARecording(f"{path}: the first record is not a header")
        def error(field, problem):
            return NotARecording(f"{path}: header.{field}: {problem}")
        v = fields.integer(d.get("version"), "version", lo=1, error=error)   # core/fields.py
        if v > VERSION:
            raise NotARecording(f"{path}: header.version: {v} is newer than this reader ({VERSION})")
        st = fields.number(d.get("start_time", 0.0), "start_time", error=error)
        chars = d.get("characters") or {}
        if not isinstance(chars, dict):
            raise NotARecording(f"{path}: header.characters: expected a map")
        return cls(v, float(st), dict(chars), list(d.get("sources") or []), dict(d.get("meta") or {}))


@dataclass(frozen=True)
class Record:
    """One record: byte ``offset`` of its frame, ``type``, ``rt`` and the decoded payload."""

    offset: int
    type: str
    rt: float | None
    payload: dict


@dataclass(frozen=True)
class TornTail:
    """The incomplete last record of a cut file."""

    offset: int
    length: int

    def __str__(self):
        return f"torn tail at offset {self.offset} ({self.length} bytes)"


def frame(payload: dict) -> bytes:
    """The bytes of one framed record (RecordingError when the payload cannot be packed)."""
    try:
        body = msgpack.packb(payload, use_bin_type=True)
    except (OverflowError, TypeError, ValueError) as e:
        raise RecordingError(f"record cannot be packed ({type(e).__name__}: {e})") from None
    if len(body) > MAX_RECORD:
        raise RecordingError(f"record of {len(body)} bytes exceeds the {MAX_RECORD}-byte limit")
    return FRAME.pack(MAGIC, len(body), zlib.crc32(body)) + body


def _frame_at(buf, off):
    """(payload, end) of a valid frame at ``off``, or (problem, None)."""
    if off + FRAME.size > len(buf):
        return "cut inside the frame header", None
    magic, n, crc = FRAME.unpack_from(buf, off)
    if magic != MAGIC:
        return "bad record magic", None
    if n > MAX_RECORD:
        return f"record length {n} exceeds the limit", None
    end = off + FRAME.size + n
    if end > len(buf):
        return f"cut inside the payload ({len(buf) - off - FRAME.size} of {n} bytes)", None
    body = bytes(buf[off + FRAME.size:end])
    actual = zlib.crc32(body)
    if actual != crc:
        return ("crc mismatch", crc, actual), None
    try:
        payload = msgpack.unpackb(body, raw=False, strict_map_key=False)
    except (ValueError, msgpack.ExtraData, msgpack.FormatError, msgpack.StackError) as e:
        return f"payload is not msgpack ({e})", None
    if not isinstance(payload, dict):
        return "payload is not a map", None
    return payload, end


class RecordingReader:
    """Read a recording: ``header``, then iterate :class:`Record` (header excluded).

    After iteration, ``torn_tail`` is a :class:`TornTail` if the file ended in a partial
    record, else None. ``skip_corrupt=True`` skips damaged records in the middle (listed in
    ``skipped`` as (offset, problem)) instead of raising CorruptRecord.
    """

    def __init__(self, path, *, skip_corrupt: bool = False):
        self.path = Path(path)
        try:
            self._buf = self.path.read_bytes()
        except OSError as e:
            raise RecordingError(f"{path}: cannot read ({e.strerror or e})") from None
        self.skip_corrupt = skip_corrupt
        self.skipped = []
        self.torn_tail = None
        if not self._buf.startswith(SIGNATURE):
            raise NotARecording(f"{path}: not a sketchx recording (no signature)")
        payload, end = _frame_at(self._buf, len(SIGNATURE))
        if end is None:
            raise NotARecording(f"{path}: header record unreadable ({payload})")
        self.header = Header.from_dict(payload, path)
        self._start = end

    def _next_valid(self, off):
        """Offset of the next intact frame after ``off``, or None."""
        buf = self._buf
        i = buf.find(MAGIC, off + 1)
        while i != -1:
            if _frame_at(buf, i)[1] is not None:
                return i
            i = buf.find(MAGIC, i + 1)
        return None

    def __iter__(self):
        buf, off = self._buf, self._start
        self.torn_tail = None
        while off < len(buf):
            payload, end = _frame_at(buf, off)
            if end is None:
                nxt = self._next_valid(off)
                if nxt is None:
                    self.torn_tail = TornTail(off, len(buf) - off)
                    return
                if not self.skip_corrupt:
                    if isinstance(payload, tuple):
                        raise CorruptRecord(self.path, off, payload[0], payload[1], payload[2])
                    raise CorruptRecord(self.path, off, payload)
                self.skipped.append((off, payload[0] if isinstance(payload, tuple) else payload))
                off = nxt
                continue
            rt = payload.get("rt")
            yield Record(off, str(payload.get("type")), float(rt) if isinstance(rt, (int, float)) else None, payload)
            off = end

    def events(self):
        """Yield ``(rt, event)`` for every event record, validated (BadRecord names the field)."""
        for rec in self:
            if rec.type != "event":
                continue
            try:
                ev = event_from_dict(rec.payload.get("event"))
            except EventError as e:
                raise BadRecord(self.path, rec.offset, f"event.{e.field}", e.problem) from None
            yield (rec.rt if rec.rt is not None else ev.t), ev


class RecordingWriter:
    """Append records to a new recording, one flushed frame at a time.

    Parameters
    ----------
    path : the file (created or truncated)
    header : Header
    fsync : also ``os.fsync`` after every record (survives power loss, slower)
    clock : seconds for default receive times (default ``time.monotonic``)
    """

    def __init__(self, path, header: Header, *, fsync: bool = False, clock=time.monotonic, _append=False):
        self.path = Path(path)
        self.header = header
        self.fsync = fsync
        self._clock = clock
        self._t0 = clock()
        self.count = 0
        try:
            self._f = open(self.path, "r+b" if _append else "wb")
        except OSError as e:
            raise RecordingError(f"{path}: cannot write ({e.strerror or e})") from None
        if _append:
            self._f.seek(0, os.SEEK_END)
        else:
            self._f.write(SIGNATURE)
            self._write(header.to_dict())

    @classmethod
    def append(cls, path, *, fsync: bool = False, clock=time.monotonic) -> "RecordingWriter":
        """Continue an existing recording: a torn tail is cut off first. Receive times go on
        from the last record's."""
        reader = RecordingReader(path)
        last_rt = 0.0
        for rec in reader:
            if rec.rt is not None:
                last_rt = rec.rt
        end = reader.torn_tail.offset if reader.torn_tail is not None else len(reader._buf)
        with open(path, "r+b") as f:
            f.truncate(end)
        w = cls(path, reader.header, fsync=fsync, clock=clock, _append=True)
        w._t0 -= last_rt
        return w

    def _write(self, payload: dict):
        self._f.write(frame(payload))
        self._f.flush()
        if self.fsync:
            os.fsync(self._f.fileno())

    def write_event(self, event, rt: float | None = None) -> None:
        """Record an accepted event with its receive time (default: now, s since start)."""
        if rt is None:
            rt = self._clock() - self._t0
        self._write({"type": "event", "rt": float(rt), "event": event.to_dict()})
        self.count += 1

    def write(self, event_dict: dict, received: float | None = None) -> None:
        """Record an already validated event dict; ``received`` is the unix receive time
        (the server's clock), stored as rt = received - header.start_time."""
        rt = self._clock() - self._t0 if received is None else max(0.0, received - self.header.start_time)
        self._write({"type": "event", "rt": float(rt), "event": event_dict})
        self.count += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_writer(path, *, character=None, characters=None, sources=(), meta=None,
                fsync: bool = False) -> RecordingWriter:
    """A writer for a new recording whose clock starts now (what the server records with)."""
    return RecordingWriter(path, Header.create(character, sources, meta=meta, characters=characters),
                           fsync=fsync)
