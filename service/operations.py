"""The command socket's requests: frames -> ``Request`` -> an ``op_*`` handler -> ``Reply``.

Each op of ``docs/protocol.md`` is one ``op_*`` method (the table :data:`OPS`); a core command
sent by name (``undo``, ``save_pose``, ...) goes through the events path as a command event.
Every failure is an error reply with the ``code`` / ``field`` / ``message`` of a
:class:`~service.errors.Rejected`, counted in ``request_errors``; a bug is an ``internal``
error, logged, and the loop goes on.

:class:`Operations` is a part of :class:`service.server.PosingServer` (a mixin): the handlers
read the server's slots, counters and file policy, and call its events path and recording.
"""
from __future__ import annotations

import logging
import os
import time

from core.errors import CoreError
from core.events import COMMANDS
from core.fields import short
from recordings.errors import RecordingError

from . import protocol as P
from .errors import Forbidden, ProtocolError, Rejected
from .protocol import Reply, Request, Snapshot
from .slots import CharacterSlot, rotations

log = logging.getLogger("sketchx.server")


class Operations:
    """The request handlers (see the module)."""

    def on_request_frames(self, frames, size: int = 0, whole: bool = True) -> None:
        """One message from the command socket (not ``whole``: over the size limit; ``frames``
        are the leading frames that fitted, the envelope of the error reply)."""
        ts = time.time()
        self.counters["requests"] += 1
        envelope, raw = Request.split(frames) if whole else (list(frames), None)
        peer = envelope[0] if envelope else None
        rid = None
        try:
            if not whole:
                raise Rejected("too_large", f"{size} bytes > {self.options.max_message}", "request")
            if not envelope:
                raise Rejected("malformed", "no envelope", "request")
            if not self._limiter.allow(peer, ts):
                raise Rejected("rate_limited", f"more than {self.options.command_rate:g} requests/s "
                               "from this connection", "request")
            try:
                req = Request.decode_body(envelope, raw)
            except ProtocolError as e:
                rid = e.request_id
                raise Rejected(e.code, str(e), e.field) from None
            rid = req.body.get("id")
            fields = self.handle_request(req, ts)
            reply = Reply.ok(envelope, rid, **fields)
        except Rejected as r:
            self._reject(r, self.request_errors)
            reply = Reply.error(envelope, r.code, r.message, r.field, rid)
        except Exception as e:  # a bug below must not stop the server for everyone
            log.exception("internal error on a request")
            msg = f"{type(e).__name__}: {str(e)[:200]}"
            self._reject(Rejected("internal", msg), self.request_errors)
            reply = Reply.error(envelope, "internal", msg, None, rid)
        if envelope:
            self.commands.send_multipart(reply)

    def _slot(self, body, key="character") -> CharacterSlot:
        name = body.get(key, "default")
        if not isinstance(name, str):
            raise Rejected("bad_request", f"expected {key!r}: a character name, got {short(name)}", key)
        slot = self.slots.get(name)
        if slot is None:
            raise Rejected("unknown_character", f"character {name!r:.70} is not loaded (have {sorted(self.slots)})", key)
        return slot

    def handle_request(self, req: Request, ts: float) -> dict:
        op, body = req.op, req.body
        handler = OPS.get(op)
        if handler is not None:
            return handler(self, body, ts)
        if op in COMMANDS:  # a core command by name: its fields are the command's arguments
            d = {k: v for k, v in body.items() if k not in ("v", "op", "id")}
            d.update(kind="command", command=op)
            d.setdefault("source", "command")
            d.setdefault("t", self._slot(body).t)
            return {"seq": self.handle_event(None, ts, decoded=d)}
        raise Rejected("unknown_op", f"unknown op {short(op)} (known: {sorted(OPS) + sorted(COMMANDS)})", "op")

    def op_status(self, body, ts) -> dict:
        return {"protocol": P.PROTOCOL_VERSION, "epoch": self.epoch, "pid": os.getpid(),
                "uptime": ts - self.started, "endpoints": self.bound.to_map(),
                "recording": self.recording_path,
                "counters": dict(self.counters), "rejected": dict(self.rejections),
                "request_errors": dict(self.request_errors),
                "recent_rejections": list(self.recent), "files": self.access.describe(),
                "curve": self.curve is not None,
                "take": None if self.take is None else {"name": self.take[0], "started": self.take[3]},
                "processing_us": self._processing_stats(),
                "characters": {n: {"seq": s.seq, "joints": len(s.character.rig), "rig": s.rig,
                                   "leader": s.leader, "regions": list(s.description.regions),
                                   "spec": s.spec}
                               for n, s in self.slots.items()}}

    def _processing_stats(self) -> dict:
        """Server time per event (receive -> published), over the last 4096 events."""
        if not self.processing:
            return {"events": 0, "p50": None, "p99": None, "max": None}
        xs = sorted(self.processing)
        pick = lambda q: round(xs[min(len(xs) - 1, int(q * len(xs)))] * 1e6, 1)  # noqa: E731
        return {"events": len(xs), "p50": pick(0.5), "p99": pick(0.99), "max": round(xs[-1] * 1e6, 1)}

    def op_snapshot(self, body, ts) -> dict:
        s = self._slot(body)
        pose = s.session.pose()
        return {"snapshot": Snapshot(s.name, s.seq, self.epoch, s.description, s.t, pose.positions, s.ts,
                                     P.joint_trs(s.frames, pose.positions, rotations(pose)),
                                     s.character.metres_per_unit).to_map()}

    def op_event(self, body, ts) -> dict:
        ev = body.get("event")
        if not isinstance(ev, dict):
            raise Rejected("bad_request", "expected 'event': a map", "event")
        return {"seq": self.handle_event(None, ts, decoded=ev)}

    def op_load_character(self, body, ts) -> dict:
        from characters import CharacterFileError, load_character
        spec, name, leader = body.get("spec", "default"), body.get("name"), body.get("leader")
        if not isinstance(spec, str) or not spec:
            raise Rejected("bad_request", "expected 'spec': \"default\" or a path", "spec")
        if name is not None and not isinstance(name, str):
            raise Rejected("bad_request", "expected 'name': a character name", "name")
        if leader is not None and not isinstance(leader, str):
            raise Rejected("bad_request", "expected 'leader': a character name or nil", "leader")
        if spec != "default":
            try:
                spec = str(self.access.readable(spec))
            except Forbidden as e:
                raise Rejected("forbidden", str(e), "spec") from None
        try:
            character = load_character(spec)
        except (CharacterFileError, CoreError, OSError, RecursionError) as e:
            raise Rejected("rejected", f"cannot load {spec[:200]!r}: {str(e)[:300]}", "spec") from None
        name = name if name is not None else character.name
        if name not in self.slots and len(self.slots) >= self.options.max_characters:
            raise Rejected("limit", f"{len(self.slots)} characters are loaded (the most)", "name")
        slot = self.add_character(name, character, leader=leader,
                                  spec=spec if spec == "default" else os.path.abspath(spec))
        return {"character": name, "seq": slot.seq, "rig": slot.rig, "joints": len(character.rig)}

    def op_follow(self, body, ts) -> dict:
        slot = self._slot(body)
        leader = body.get("leader")
        if leader is not None and not isinstance(leader, str):
            raise Rejected("bad_request", "expected 'leader': a character name or nil", "leader")
        self.set_leader(slot, leader)
        return {"character": slot.name, "leader": slot.leader}

    def op_state(self, body, ts) -> dict:
        s = self._slot(body)
        out = {"character": s.name, "state": s.session.state()}
        if body.get("overlay"):  # what a viewer draws over the 3D view (core/overlay.py)
            from core.overlay import overlay
            out.update(overlay(s.session))
        return out

    def op_keys(self, body, ts) -> dict:
        s = self._slot(body)
        return {"character": s.name, "keys": [{"time": float(t), "pose": s.session.keys[t]}
                                              for t in sorted(s.session.keys)]}

    def op_load_state(self, body, ts) -> dict:
        s = self._slot(body)
        try:
            pose = s.session.load_state(body.get("state"))
        except CoreError as e:
            raise Rejected("rejected", f"load_state: {type(e).__name__}: {str(e)[:300]}", "state") from None
        return {"seq": self._publish(s, s.t, ts, pose.changed, pose.positions, rotations(pose))}

    def op_list_poses(self, body, ts) -> dict:
        s = self._slot(body)
        return {"character": s.name, "poses": sorted(s.session.saved_poses),
                "keys": sorted(float(k) for k in s.session.keys),
                "library": None if self.library is None else str(self.library.folder)}

    def op_record(self, body, ts) -> dict:
        on = body.get("on")
        if not isinstance(on, bool):
            raise Rejected("bad_request", "expected 'on': true or false", "on")
        if on:
            path = body.get("path")
            if not isinstance(path, str) or not path:
                raise Rejected("bad_request", "expected 'path': a file name", "path")
            try:
                real = self.access.writable(path)
            except Forbidden as e:
                raise Rejected("forbidden", str(e), "path") from None
            self.start_recording(str(real), max_bytes=self.access.max_record_bytes)
        else:
            self._stop_recording()
        return {"recording": self.recording_path}

    def op_take_start(self, body, ts) -> dict:
        """Start take ``name``: a recording of its own in the takes folder (recordings/takes.py)."""
        from recordings.takes import take_path
        if self.takes_dir is None:
            raise Rejected("rejected", "this server keeps no takes (sketchx serve --takes DIR)", "name")
        try:
            path = take_path(self.takes_dir, body.get("name"))
        except RecordingError as e:
            raise Rejected("bad_request", str(e), "name") from None
        if path.exists() and not body.get("replace"):
            raise Rejected("rejected", f"take {body['name']!r} exists (give 'replace': true)", "name")
        started = self.start_take(body["name"], path)
        return {"take": body["name"], "path": str(path), "started": started}

    def op_take_stop(self, body, ts) -> dict:
        """Stop the take being recorded (``take``: None when there was none)."""
        name, path = (self.take[0], str(self.take[1])) if self.take else (None, None)
        self._stop_take()
        return {"take": name, "path": path}


#: op name -> its handler (``docs/protocol.md``'s requests).
OPS = {"status": Operations.op_status, "snapshot": Operations.op_snapshot,
       "event": Operations.op_event, "load_character": Operations.op_load_character,
       "follow": Operations.op_follow, "state": Operations.op_state,
       "load_state": Operations.op_load_state, "list_poses": Operations.op_list_poses,
       "keys": Operations.op_keys,
       "record": Operations.op_record,
       "take_start": Operations.op_take_start, "take_stop": Operations.op_take_stop}
