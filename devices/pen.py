"""What every pen decoder produces (:class:`PenReport`) and how reports become strokes.

Tablet parsers (``devices/hid/parsers``) and the evdev decoder both reduce their input to
a :class:`PenReport` in device units; :class:`PenStroker` then turns the sequence of reports
into :class:`~core.events.StrokeSample` events:

- the tip touching down starts a stroke (``down``), further tip-down reports are ``move``;
- the tip lifting (``up``), the pen hovering out of range or leaving proximity all end the
  stroke with an ``up`` sample at the last position;
- :meth:`PenStroker.finish` cancels a stroke still open when the input ends (a cut file).

Samples are in canvas-layout coordinates (``surface="canvas", layout=True``): the canvas
under the pen-down point takes the stroke (see :mod:`devices.area`).
"""
from __future__ import annotations

from typing import NamedTuple

from core.events import StrokeSample


class PenReport(NamedTuple):
    """One decoded pen report, device units.

    ``x``, ``y`` : int, device units (y grows downwards, as on the tablet)
    ``pressure`` : float in [0, 1] (already normalised by the decoder)
    ``tip`` : bool, the tip touches the surface
    ``in_range`` : bool, the pen is in proximity (position valid)
    ``barrel`` : int, bit mask of side buttons (1: first, 2: second)
    ``eraser`` : bool, the eraser end (or an eraser tool)
    ``tilt_x``, ``tilt_y`` : float degrees in [-90, 90] (0 when the device has no tilt)
    ``distance`` : int or None, hover distance in device units
    """

    x: int
    y: int
    pressure: float
    tip: bool
    in_range: bool
    barrel: int = 0
    eraser: bool = False
    tilt_x: float = 0.0
    tilt_y: float = 0.0
    distance: int | None = None


def pressure_max_from_data(observed: int) -> int:
    """The pressure maximum taken when only the data tells it (a capture without ranges, or
    values past the declared maximum): the smallest ``2**k - 1`` at or above ``observed``
    (at least 1) -- pressure sensors count in whole bits."""
    return (1 << max(1, int(observed).bit_length())) - 1


def clamp_tilt(v: float) -> float:
    return -90.0 if v < -90.0 else 90.0 if v > 90.0 else float(v)


class PenStroker:
    """Turn a sequence of :class:`PenReport` into stroke samples.

    Parameters
    ----------
    mapping : callable (x, y) -> (u, v), device units to canvas-layout coordinates
        (an :class:`devices.area.AreaMapping`)
    source : str, the ``source`` field of the samples
    character : str, the ``character`` field
    first_stroke : int, id of the first stroke (ids then count up)
    """

    def __init__(self, mapping, *, source: str = "tablet", character: str = "default",
                 first_stroke: int = 1):
        self.mapping = mapping
        self.source = source
        self.character = character
        self.next_stroke = first_stroke
        self.active = None          # stroke id while the tip is down
        self._last = None           # (u, v, pressure, tilt_x, tilt_y) of the last sample

    def _sample(self, t, phase, u, v, pressure, tilt_x, tilt_y):
        self._last = (u, v, pressure, tilt_x, tilt_y)
        return StrokeSample(t=t, stroke=self.active, phase=phase, surface="canvas",
                            character=self.character, source=self.source, x=u, y=v, layout=True,
                            pressure=pressure, tilt_x=tilt_x, tilt_y=tilt_y)

    def feed(self, r: PenReport, t: float):
        """The sample this report produces at source time ``t`` (seconds), or None."""
        if not r.in_range:
            return self._end(t, "up")
        if r.tip:
            u, v = self.mapping(r.x, r.y)
            if self.active is None:
                self.active = self.next_stroke
                self.next_stroke += 1
                return self._sample(t, "down", u, v, r.pressure, r.tilt_x, r.tilt_y)
            return self._sample(t, "move", u, v, r.pressure, r.tilt_x, r.tilt_y)
        if self.active is not None:
            u, v = self.mapping(r.x, r.y)
            s = self._sample(t, "up", u, v, 0.0, r.tilt_x, r.tilt_y)
            self.active = None
            return s
        return None

    def _end(self, t, phase):
        if self.active is None:
            return None
        u, v, _, tx, ty = self._last
        s = self._sample(t, phase, u, v, 0.0, tx, ty)
        self.active = None
        return s

    def finish(self, t: float):
        """Cancel a stroke still open when the input ends; the ``cancel`` sample or None."""
        return self._end(t, "cancel")
