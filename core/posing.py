"""The posing session: a character's current curves and displacements; events in, poses out.

This is what the service, the replay CLI and the UI all call::

    session = PosingSession(character)
    pose = session.apply(event)        # StrokeSample or Command -> Pose (or None)
    pose.positions                     # (J, 3) float64, world, rig order
    pose.changed                       # names of the regions this event changed

A rejected stroke raises :class:`~core.errors.StrokeError` and leaves the pose as it was.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Pose:
    """Joint positions after one event.

    ``positions`` : (J, 3) float64 world positions in rig order (read-only).
    ``changed`` : regions whose joints this event moved (sorted by setup order).
    ``t`` : the source timestamp of the event that produced it.
    """

    character: str
    t: float
    positions: np.ndarray
    changed: tuple
