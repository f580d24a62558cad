"""A recorded session played onto a character: which character it was drawn on, retargeting,
and what it gives an animation (its keys, or its pose stream sampled at a frame rate).

Canvas strokes are the canvas's own coordinates: they mean the same on every character with
the canvas. Mesh and billboard strokes are **world rays of the character they were drawn on**:
cast at another character they hit the wrong places (the default head's mouth-corner rays end
up 1.7 units inside the Lee Perry-Smith head). So a session drawn on character A and played
onto B with mesh or billboard strokes runs on A's posing session, and every pose is carried
onto B through the pose state (:class:`RetargetedSession`, with the one retargeting rule
:func:`core.posing.retarget`); when A is not known, :func:`check_world_strokes` refuses
with a message naming the strokes.

Everything here uses the one replay loop, :func:`recordings.replay.replay`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from core.animation import Animation
from core.errors import CoreError
from core.events import StrokeSample
from core.posing import PosingSession, retarget

from .replay import ReplayResult, replay

WORLD_SURFACES = ("mesh", "billboard")
MAX_NAMED = 8


class SessionError(CoreError):
    """A session cannot be played onto the character asked for (the message says why)."""


class RetargetedSession:
    """The posing session of the character a session was drawn on (``drawn_on``), driving
    ``target``'s through the pose state. ``apply(event)`` returns the target's pose (or None);
    ``keys`` and ``saved_poses`` are the driving session's (pose states retarget anywhere)."""

    def __init__(self, drawn_on, target, options=None, region_map=None):
        from core.regionnames import check_shared, match_regions
        self.driver = PosingSession(drawn_on, options)
        self.target = PosingSession(target, options)
        #: {drawn-on region: target region}: same names, the alias table, ``region_map`` (--map)
        self.names = match_regions(self.driver.regions, self.target.regions, region_map)
        check_shared(self.driver.regions, self.target.regions, self.names,
                     f"the session (drawn on {drawn_on.name!r})")
        #: regions the session moved that the target has no region for (in order of first move)
        self.dropped = {}

    @property
    def keys(self) -> dict:
        return self.driver.keys

    @property
    def saved_poses(self) -> dict:
        return self.driver.saved_poses

    def apply(self, event):
        pose = self.driver.apply(event)
        if pose is None:
            return None
        for r in pose.changed:
            if r not in self.names:
                self.dropped[r] = self.dropped.get(r, 0) + 1
        moved = retarget(self.driver, self.target, pose.changed, self.names)
        return None if moved is None else replace(moved, t=pose.t)


def world_strokes(events) -> list:
    """``[(source, stroke, surface, first t), ...]`` of the mesh and billboard strokes."""
    seen = {}
    for _, ev in events:
        if isinstance(ev, StrokeSample) and ev.surface in WORLD_SURFACES:
            seen.setdefault((ev.source, ev.stroke), (ev.source, ev.stroke, ev.surface, ev.t))
    return list(seen.values())


def check_world_strokes(events, drawn_on: str, target_name: str) -> None:
    """Raise :class:`SessionError` naming the mesh/billboard strokes of ``events`` (drawn on a
    character named ``drawn_on`` that is not available) that cannot be cast at ``target_name``."""
    strokes = world_strokes(events)
    if not strokes:
        return
    named = ", ".join(f"stroke {s} ({surface}, source {src!r}, t {t:.3f} s)"
                      for src, s, surface, t in strokes[:MAX_NAMED])
    more = f" and {len(strokes) - MAX_NAMED} more" if len(strokes) > MAX_NAMED else ""
    raise SessionError(
        f"{len(strokes)} mesh/billboard stroke(s) were drawn as world rays on character {drawn_on!r}, "
        f"not {target_name!r}: {named}{more}; cast at {target_name!r} they would land in the wrong "
        f"places. Give the character they were drawn on (--drawn-on) to retarget them through "
        f"the pose state")


def session_for(target, drawn_on=None, options=None, region_map=None):
    """The session to replay onto ``target``: its own, or a :class:`RetargetedSession` when the
    events were drawn on another character ``drawn_on`` (a Character); ``options``: the
    sessions' :class:`core.posing.SessionOptions` (None: the defaults); ``region_map``
    ({drawn-on region: target region}, ``--map``) adds to the alias table
    (:mod:`core.regionnames`). A session sharing no region with ``target`` is a CoreError."""
    if drawn_on is None or (drawn_on.rig_hash() == target.rig_hash()
                            and drawn_on.setup_hash() == target.setup_hash()
                            and np.array_equal(drawn_on.vertices, target.vertices)):
        return PosingSession(target, options)
    return RetargetedSession(drawn_on, target, options, region_map)


def dropped_note(session) -> str | None:
    """A line naming the regions a replayed session moved that the target did not get, or None."""
    dropped = getattr(session, "dropped", None)
    if not dropped:
        return None
    return (f"{len(dropped)} region(s) of the session have no region on {session.target.character.name!r} "
            f"and were dropped: {', '.join(dropped)} (names meet by the alias table; give --map A=B)")


@dataclass
class Take:
    """What a session gave: its keys (``{time: state}``, set with ``set_key``), its pose stream
    on the target (``times`` (P,) source times, ``positions`` (P, J, 3)), the replay counts."""

    keys: dict
    times: np.ndarray
    positions: np.ndarray
    result: ReplayResult
    start: float = 0.0                      # source time of the first event
    saved_poses: dict = field(default_factory=dict)
    note: str | None = None                 # the regions dropped on the way (dropped_note)

    def sampled(self, fps: float, rest) -> tuple:
        """``(frame times (F,), positions (F, J, 3))``: the pose stream held between poses and
        sampled at ``fps`` from the first event (time 0, at ``rest`` (J, 3) until the first pose)
        to the last pose, which is always a frame."""
        if not fps > 0:
            raise ValueError(f"fps: expected a number > 0, got {fps}")
        if len(self.times) == 0:
            raise SessionError("the session moved no joint (no pose to export)")
        end = float(np.max(self.times) - self.start)
        frames = np.arange(0, int(np.floor(end * fps + 1e-9)) + 1) / fps
        if end - frames[-1] > 0.5 / fps:
            frames = np.append(frames, end)
        elif frames[-1] != end:
            frames[-1] = end
        return frames, self.positions_at(frames, rest)

    def positions_at(self, times, rest) -> np.ndarray:
        """(F, J, 3) the pose stream at ``times`` (F,) seconds from the first event: the last pose
        at or before each time, ``rest`` (J, 3) before the first pose."""
        order = np.argsort(self.times, kind="stable")
        index = np.searchsorted(self.times[order] - self.start, np.asarray(times, dtype=np.float64),
                                side="right") - 1
        rest = np.asarray(rest, dtype=np.float64)
        if len(order) == 0:
            return np.broadcast_to(rest, (len(index),) + rest.shape).copy()
        chosen = self.positions[order][np.maximum(index, 0)]
        return np.where(index[:, None, None] >= 0, chosen, rest[None])

    def animation(self, fps: float, interpolation: str = "linear") -> Animation:
        """The session's keys as an :class:`Animation` (SessionError when it set none)."""
        if not self.keys:
            raise SessionError("the session set no keys (set_key)")
        return Animation.from_session_keys(self.keys, fps=fps, interpolation=interpolation)


def play(events, target, *, drawn_on=None, session=None, options=None, region_map=None) -> Take:
    """Replay ``(rt, event)`` pairs onto ``target`` (retargeted from ``drawn_on`` when given and
    different, regions matched by :mod:`core.regionnames` and ``region_map``) and keep the keys
    and the pose stream (``options``: the session's :class:`core.posing.SessionOptions`)."""
    session = session or session_for(target, drawn_on, options, region_map)
    events = list(events)
    times, positions = [], []

    def keep(seq, pose):
        times.append(pose.t)
        positions.append(np.array(pose.positions, dtype=np.float64))

    result = replay(events, target, session=session, on_pose=keep)
    start = min((ev.t for _, ev in events), default=0.0)
    take = Take(dict(session.keys), np.asarray(times, dtype=np.float64),
                np.stack(positions) if positions else np.zeros((0, len(target.rig), 3)),
                result, start, dict(session.saved_poses))
    take.note = dropped_note(session)
    return take


__all__ = ["SessionError", "RetargetedSession", "world_strokes", "check_world_strokes", "session_for",
           "dropped_note", "Take", "play"]
