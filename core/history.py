"""Undo and redo of a posing session: every action is one step, undone exactly.

An *action* is a finished stroke (its pen-up committed a curve) or a command that changed the
pose state (``reset``, ``clear_region``, ``set_displacement``, ``move_edit_point``,
``move_edit_point_world``, ``set_billboard``, ``load_pose``, ``apply_state``,
``mirror_region``, ``mirror_pose``). Before each action the session's committed pose state is
kept: the joint positions, every region's curve state and displacement d (and the canvas
maps derived from d), so ``undo`` puts back exactly what was there -- bit-equal joint
positions -- and ``redo`` re-applies exactly what was undone. A new action after an undo drops the redo steps, as
editors do. At most ``limit`` steps are kept (the oldest go first).

A *gesture* is one step too: consecutive commands of one source with the same ``group``
argument (the page's edit point drags and slider moves, a command per frame) share the step of
the first, so one Undo takes back the whole drag. Any other step, or an undo / redo, ends the
group.

A stroke's step is taken at its pen-down, from the committed state: regions with other live
strokes count as they were before those strokes. A stroke that is cancelled or refused takes
no step. ``save_pose``, ``set_key`` and ``delete_key`` change no pose and take no step; the
saved poses and keys themselves are not undone.

``undo`` / ``redo`` are commands like any other (``core.events.COMMANDS``): recorded,
replayed, deterministic. With nothing to undo (redo) they raise a
:class:`~core.errors.CoreError`, which the server counts as a rejection.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from .errors import CoreError

#: Steps kept per session by default.
DEFAULT_LIMIT = 200
#: Commands that change the pose state: each one is a step.
STEP_COMMANDS = frozenset({"reset", "clear_region", "set_displacement", "move_edit_point",
                           "move_edit_point_world", "set_billboard", "load_pose", "apply_state",
                           "mirror_region", "mirror_pose"})


class HistoryError(CoreError):
    """``undo`` with nothing to undo, ``redo`` with nothing to redo."""


@dataclass(frozen=True, eq=False)
class _Snapshot:
    positions: np.ndarray     # (J, 3) float64, committed joint positions
    states: dict              # region -> RegionState (immutable)
    d: dict                   # region -> (3,) float64 copy
    maps: dict                # the session's canvas maps (derived from d; immutable tuples)


def _snapshot(session) -> _Snapshot:
    pos = session._positions.copy()
    for active in session._active.values():  # live strokes: their regions as before them
        if active.region is not None:
            pos[session.regions[active.region].joints] = active.before
    return _Snapshot(pos, dict(session._state), {k: v.copy() for k, v in session._d.items()},
                     dict(session._maps))


def _restore(session, snap: _Snapshot) -> tuple:
    """Put ``snap`` back; returns the regions whose state, d or joints differ from before."""
    changed = []
    for name, m in session.regions.items():
        if (session._state[name] is not snap.states[name]
                or not np.array_equal(session._d[name], snap.d[name])
                or not np.array_equal(session._positions[m.joints], snap.positions[m.joints])):
            changed.append(name)
    session._active.clear()
    session._positions = snap.positions.copy()
    session._state = dict(snap.states)
    session._d = {k: v.copy() for k, v in snap.d.items()}
    session._maps = dict(snap.maps)
    return tuple(changed)


class History:
    """The undo and redo stacks of one :class:`~core.posing.PosingSession`.

    The session calls :meth:`before` and :meth:`after` around every event it applies, and
    :meth:`undo` / :meth:`redo` for the commands of those names.
    """

    def __init__(self, limit: int = DEFAULT_LIMIT):
        if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
            raise ValueError(f"history limit: expected an integer >= 1, got {limit!r}")
        self.limit = limit
        self._undo = collections.deque(maxlen=limit)
        self._redo = collections.deque(maxlen=limit)
        self._strokes = collections.OrderedDict()   # (source, stroke) -> snapshot at its pen-down
        self._group = None                          # (source, group) of the latest step, if any

    def before(self, session, event):
        """Called before ``event`` is applied; returns what :meth:`after` needs (or None)."""
        if event.kind == "command":
            return _snapshot(session) if event.command in STEP_COMMANDS else None
        key = (event.source, event.stroke)
        if event.phase == "down" or key not in session._active:
            self._strokes[key] = _snapshot(session)
            self._strokes.move_to_end(key)
            while len(self._strokes) > 64:            # as many as the session keeps live strokes
                self._strokes.popitem(last=False)
        return None

    def after(self, session, event, mark) -> None:
        """Called after ``event`` was applied without error."""
        if event.kind == "command":
            if mark is not None:
                group = event.args.get("group")
                key = None if group is None else (event.source, group)
                if key is not None and key == self._group and self._undo:
                    self._redo.clear()                # a later command of the same gesture
                    return
                self._push(mark)
                self._group = key
            return
        if event.phase in ("up", "cancel"):
            snap = self._strokes.pop((event.source, event.stroke), None)
            if event.phase == "up" and snap is not None:
                self._push(snap)

    def _push(self, snap: _Snapshot) -> None:
        self._group = None
        self._undo.append(snap)
        self._redo.clear()

    def undo(self, session) -> tuple:
        """Restore the state before the latest step; returns the regions that changed."""
        return self._move(session, self._undo, self._redo, "nothing to undo")

    def redo(self, session) -> tuple:
        """Re-apply the latest undone step; returns the regions that changed."""
        return self._move(session, self._redo, self._undo, "nothing to redo")

    def _move(self, session, source, target, empty: str) -> tuple:
        if not source:
            raise HistoryError(empty)
        snap = source.pop()
        self._group = None
        target.append(_snapshot(session))
        self._strokes.clear()
        return _restore(session, snap)
