"""The events path of the posing server: one event from its frames to the published pose.

Per accepted event (``docs/protocol.md``)::

    frame -> size check -> msgpack -> event_from_dict -> character -> time order
          -> stamp (server receive time) -> record -> session.apply -> PoseFrame -> PUB

Events that are already queued when the loop reads are a batch: every one is applied and
recorded in order, and each character they changed is published once at the end of the
batch (:meth:`EventPipeline.flush_batch`), with its latest pose (every frame carries the full
pose); their echoes follow. ``publish_every_event`` publishes one frame per event instead.

:class:`EventPipeline` is a part of :class:`service.server.PosingServer` (a mixin): it reads
the server's ``options``, ``slots``, ``counters``, ``poses`` socket and ``subscriptions``, and
calls its recording (``service.recording``) and stroke expiry (``service.expiry``).
"""
from __future__ import annotations

import dataclasses
import logging
import time

from core.errors import CoreError, EventError, SketchxError
from core.events import event_from_dict
from core.poses import validate_state
from core.posing import retarget

from . import protocol as P
from .errors import ProtocolError, Rejected
from .limits import key_time_problem, pose_name_problem
from .protocol import EventEcho, EventMessage, PoseFrame
from .slots import region_names, rotations

log = logging.getLogger("sketchx.server")

LOG_FIRST = 10       # log the first N rejections of each kind, then every LOG_EVERY-th
LOG_EVERY = 1000


class Batched:
    """A character's pose frame during a batch of events: published once, at its end."""

    __slots__ = ("slot", "t", "ts", "pose", "changed", "seq")

    def __init__(self, slot):
        self.slot, self.changed, self.seq = slot, set(), None

    def add(self, t, ts, pose) -> None:
        self.t, self.ts, self.pose = t, ts, pose
        self.changed.update(pose.changed)


class EventPipeline:
    """Decode, validate, order, record, apply, publish and echo events (see the module)."""

    def on_event_frames(self, frames, size: int = 0, whole: bool = True) -> None:
        """One message from the events socket (not ``whole``: it was ``size`` bytes, over the
        limit, and was not read)."""
        ts = time.time()
        t0 = time.perf_counter()
        self.counters["events"] += 1
        try:
            if not whole:
                raise Rejected("too_large", f"{size} bytes > {self.options.max_message}", "event")
            self.handle_event(None, ts, decoded=self._decode_event(frames), pushed=True)
        except Rejected as r:
            self._reject(r)
        except Exception as e:  # a bug below must not stop the server for everyone
            log.exception("internal error on an event")
            self._reject(Rejected("internal", f"{type(e).__name__}: {str(e)[:200]}"))
        if self._pending is None:
            self.processing.append(time.perf_counter() - t0)
        else:
            self._batch_t0.append(t0)         # published (and timed) at the batch's end

    def flush_batch(self) -> None:
        """End a batch of events: publish each character it changed once, with its latest
        pose and every region the batch changed (setup order), then its followers; then the
        batch's event echoes, each with the seq of the frame that carries its pose."""
        pending, self._pending = self._pending, None
        for b in (pending or {}).values():
            if self.slots.get(b.slot.name) is not b.slot:
                continue                      # reloaded meanwhile: its rig notice went out
            order = {r: i for i, r in enumerate(b.slot.description.regions)}
            changed = tuple(sorted(b.changed, key=lambda r: order.get(r, len(order))))
            b.seq = self._publish_all(b.slot, b.t, b.ts, dataclasses.replace(b.pose, changed=changed))
        echoes, self._batch_echoes = self._batch_echoes, []
        wanted = {}                           # character -> echo wanted, once per batch
        for slot, event, ts, seq, rejected in echoes:
            w = wanted.get(slot.name)
            if w is None:
                w = wanted[slot.name] = self.subscriptions.wanted(slot.echo_topic)
            if w:
                self._echo(slot, event, ts, seq.seq if isinstance(seq, Batched) else seq, rejected)
        if self._batch_t0:
            now = time.perf_counter()
            self.processing.extend(now - t0 for t0 in self._batch_t0)
            self._batch_t0 = []

    def _decode_event(self, frames):
        """The event map of an events-socket message (``EventMessage.decode``)."""
        try:
            return EventMessage.decode(frames, self.options.max_message)
        except ProtocolError as e:
            raise Rejected(e.code, str(e), e.field) from None

    def handle_event(self, raw, ts: float, decoded=None, pushed: bool = False):
        """Validate, stamp, record, apply, publish. Returns the seq published (or None).
        ``raw`` is one events-socket frame, or None when ``decoded`` (the event map) is given.
        ``pushed``: it came on the events socket, so its ``n`` counts for ``events_lost``."""
        if raw is not None:                   # (a decoded event may itself be nil: invalid)
            decoded = self._decode_event([raw])
        try:
            event = event_from_dict(decoded)
        except EventError as e:
            if pushed:
                self.losses.seen_refused(decoded)
            raise Rejected("invalid", f"event.{e.field}: {e.problem}", e.field) from None
        if pushed and event.n is not None:
            self.losses.seen((event.character, event.source), event.n)
        slot = self.slots.get(event.character)
        if slot is None:
            raise Rejected("unknown_character", f"character {event.character!r:.70} is not loaded "
                           f"(have {sorted(self.slots)})", "character")
        if event.kind == "command" and event.args.get("from") is not None:
            event = self._pose_from(slot, event, ts)
        last = slot.last_t.get(event.source)
        if last is not None and event.t < last:
            raise self._echo(slot, event, ts, None, Rejected(
                "out_of_order", f"t {event.t} earlier than {last} (source {event.source!r}, "
                f"character {slot.name!r})", "t"))
        if event.kind == "command":
            try:
                self._check_caps(slot, event)
            except Rejected as r:
                raise self._echo(slot, event, ts, None, r) from None
        try:
            self._record(event, ts)
        except Rejected as r:
            raise self._echo(slot, event, ts, None, r) from None
        try:
            pose = slot.session.apply(event)
        except CoreError as e:
            raise self._echo(slot, event, ts, None, Rejected(
                "rejected", f"{type(e).__name__}: {e}", getattr(e, "field", None))) from None
        slot.last_t.touch(event.source, event.t)
        slot.t, slot.ts = event.t, ts
        self.counters["accepted"] += 1
        if event.kind == "sample":
            self._track_stroke(slot, event, ts)
        elif self.library is not None:
            self._keep_in_library(slot, event)
        seq = None if pose is None else self._publish_all(slot, event.t, ts, pose)
        self._echo(slot, event, ts, seq)
        return seq

    def _pose_from(self, slot, event, ts):
        """``load_pose {name, from}``: another character's saved pose, as the ``apply_state``
        event that is recorded and applied (a recording stays replayable on its own)."""
        other = self.slots.get(event.args["from"])
        saved = None if other is None else other.session.saved_poses.get(event.args["name"])
        if saved is None:
            raise self._echo(slot, event, ts, None, Rejected(
                "rejected", f"no pose {event.args['name']!r} saved on character {event.args['from']!r}", "from"))
        state = {"regions": {k: v for k, v in saved["regions"].items() if k in slot.session.regions}}
        return dataclasses.replace(event, command="apply_state", args={"state": validate_state(state)})

    def _keep_in_library(self, slot, event) -> None:
        """Write a saved pose or the keys to the library; a failed write is logged, not fatal."""
        try:
            self.library.after_command(event, slot.name, slot.session,
                                       {n: s.session for n, s in self.slots.items()})
        except (OSError, SketchxError) as e:
            log.error("library %s: could not keep %s: %s", self.library.folder, event.command, e)
            self.counters["library_errors"] += 1

    def _check_caps(self, slot, event) -> None:
        """Per-character tables that commands grow are bounded (``limit``); a key is on the
        timeline and a pose name makes a file name (``invalid``, ``service.limits``)."""
        o, sess = self.options, slot.session
        why = (key_time_problem(event.args["time"]) if event.command == "set_key" else
               pose_name_problem(event.args["name"]) if event.command == "save_pose" else None)
        if why is not None:
            raise Rejected("invalid", why, "time" if event.command != "save_pose" else "name")
        if event.command == "save_pose" and event.args["name"] not in sess.saved_poses \
                and len(sess.saved_poses) >= o.max_poses:
            raise Rejected("limit", f"{slot.name!r} has {o.max_poses} saved poses (the most); "
                           "overwrite one by name", "name")
        if event.command == "set_key" and len(sess.keys) >= o.max_keys and \
                all(abs(float(k) - event.args["time"]) > 1e-9 for k in sess.keys):
            raise Rejected("limit", f"{slot.name!r} has {o.max_keys} keys (the most)", "time")

    # ------------------------------------------------------------------ publishing
    def _echo(self, slot, event, ts, seq, rejected=None):
        """Publish what became of an event (:class:`EventEcho`); returns ``rejected``.
        During a batch it is kept for :meth:`flush_batch` (after the frames)."""
        if self._pending is not None:
            if self.options.echo:
                self._batch_echoes.append((slot, event, ts, seq, rejected))
            return rejected
        if self.options.echo and self.subscriptions.wanted(slot.echo_topic):
            error = None if rejected is None else {"code": rejected.code, "field": rejected.field,
                                                   "message": rejected.message}
            EventEcho(slot.name, self.epoch, ts, rejected is None, seq, event.to_dict(), error).send(self.poses)
        return rejected

    def _publish_all(self, slot, t, ts, pose):
        """Publish a character's new pose, then retarget it onto its followers; returns the
        seq. During a batch of events only note it and return the :class:`Batched`."""
        if self._pending is not None:
            b = self._pending.get(slot.name)
            if b is None:
                b = self._pending[slot.name] = Batched(slot)
            b.add(t, ts, pose)
            return b
        seq = self._publish(slot, t, ts, pose.changed, pose.positions, rotations(pose))
        for f in self.followers(slot.name):
            try:
                fpose = retarget(slot.session, f.session, pose.changed, region_names(slot, f))
            except CoreError as e:
                self._reject(Rejected("rejected", f"retarget onto {f.name!r}: {e}", None))
                continue
            if fpose is None:        # the follower has none of the changed regions
                continue
            f.t, f.ts = t, ts
            self._publish(f, t, ts, fpose.changed, fpose.positions, rotations(fpose))
        return seq

    def _publish(self, slot, t, ts, changed, positions, rotations=None) -> int:
        slot.seq += 1
        units = slot.character.metres_per_unit
        limited = getattr(slot.session, "limited", None)       # {region: factor} the limits scaled
        PoseFrame(slot.name, slot.seq, self.epoch, t, ts, changed, slot.rig, positions, units=units,
                  limited=limited).send(self.poses)
        wanted = self.subscriptions.wanted
        if wanted(slot.local_topic):
            PoseFrame(slot.name, slot.seq, self.epoch, t, ts, changed, slot.rig, None,
                      P.joint_trs(slot.frames, positions, rotations), units, limited).send(self.poses)
        if wanted(slot.blend_topic):    # ARKit curves, opt-in
            P.BlendFrame(slot.name, slot.seq, self.epoch, t, ts,
                         slot.blend_rig().curves(positions)).send(self.poses)
        self.counters["published"] += 1
        return slot.seq

    def _reject(self, r: Rejected, counter=None) -> None:
        """Count a rejection: events (default) or, with ``counter=self.request_errors``, an
        error reply on the command socket."""
        counter = self.rejections if counter is None else counter
        n = counter[r.code] = counter[r.code] + 1
        self.recent.append({"code": r.code, "field": r.field, "message": r.message,
                            "socket": "commands" if counter is self.request_errors else "events"})
        if n <= LOG_FIRST or n % LOG_EVERY == 0:
            log.warning("rejected (%s #%d): %s", r.code, n, r.message)
