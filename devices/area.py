"""Tablet area -> canvas layout, and layout strokes -> canvas strokes.

:class:`AreaMapping` maps device units onto the character's canvas layout ([0, 1]^2, x to
the right, y up). By default the whole tablet area covers the whole layout (like a tablet
driver's "full area" mode: the two aspect ratios may differ). ``area`` picks a sub-area
(fractions of the tablet, y down as on the tablet); with ``keep_aspect`` (the default when
an area is given) the area is shrunk about its centre to the layout's aspect ratio, so a
circle drawn stays a circle (device units are taken as square, true of the tablets we know).

:class:`LayoutResolver` does what the posing session does with ``layout=True`` samples, for
callers that know the setup (importers given ``--character``): the canvas under the pen-down
point takes the whole stroke, and every sample is converted to that canvas's coordinates.
A pen-down that misses every canvas by at most ``snap`` (layout units, default 0.05) goes
to the nearest canvas: a pen on a tablet has no cursor to aim with.
"""
from __future__ import annotations

from dataclasses import replace

from core.events import StrokeSample

from .errors import DeviceError


def parse_area(area):
    """A sub-area from ``"x0,y0,x1,y1"`` (command-line form), a 4-sequence or None."""
    if area is None or isinstance(area, (tuple, list)):
        return area
    try:
        vals = tuple(float(v) for v in str(area).split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4:
        raise DeviceError(f"tablet area: expected x0,y0,x1,y1 fractions, got {area!r}")
    return vals


def parse_flag(v):
    """A boolean option that may arrive as a command-line string (None stays None)."""
    if v is None:
        return None
    if isinstance(v, str):
        return v.strip().lower() not in ("0", "false", "no", "off", "")
    return bool(v)


class AreaMapping:
    """Device units -> canvas-layout coordinates.

    Parameters
    ----------
    x_range, y_range : (min, max) device units of the tablet
    area : (x0, y0, x1, y1) fractions of the tablet area in [0, 1] (y down), default whole
    keep_aspect : shrink ``area`` about its centre to ``layout_aspect`` (width / height);
        None (default): only when ``area`` is given
    layout_aspect : float, aspect ratio of the canvas layout as drawn (1.0: square)
    """

    def __init__(self, x_range, y_range, *, area=None, keep_aspect: bool | None = None,
                 layout_aspect: float = 1.0):
        (xmin, xmax), (ymin, ymax) = x_range, y_range
        if not xmax > xmin or not ymax > ymin:
            raise DeviceError(f"tablet area: empty range x {x_range}, y {y_range}")
        a0, b0, a1, b1 = area if area is not None else (0.0, 0.0, 1.0, 1.0)
        if not (0.0 <= a0 < a1 <= 1.0 and 0.0 <= b0 < b1 <= 1.0):
            raise DeviceError(f"tablet area: sub-area {area} is not inside [0, 1]^2")
        x0, x1 = xmin + a0 * (xmax - xmin), xmin + a1 * (xmax - xmin)
        y0, y1 = ymin + b0 * (ymax - ymin), ymin + b1 * (ymax - ymin)
        if keep_aspect is None:
            keep_aspect = area is not None
        if keep_aspect:
            if layout_aspect <= 0:
                raise DeviceError(f"tablet area: layout aspect {layout_aspect} must be > 0")
            w, h = x1 - x0, y1 - y0
            if w / h > layout_aspect:
                cx, w = (x0 + x1) / 2, h * layout_aspect
                x0, x1 = cx - w / 2, cx + w / 2
            else:
                cy, h = (y0 + y1) / 2, w / layout_aspect
                y0, y1 = cy - h / 2, cy + h / 2
        self.rect = (x0, y0, x1, y1)
        self._sx = 1.0 / (x1 - x0)
        self._sy = 1.0 / (y1 - y0)

    def __call__(self, x, y) -> tuple:
        """(u, v) in [0, 1]^2, v up; points outside the area are clamped to its edge."""
        u = (x - self.rect[0]) * self._sx
        v = 1.0 - (y - self.rect[1]) * self._sy
        return (0.0 if u < 0.0 else 1.0 if u > 1.0 else u,
                0.0 if v < 0.0 else 1.0 if v > 1.0 else v)

    def describe(self) -> dict:
        return {"rect": [float(c) for c in self.rect]}


class LayoutResolver:
    """Resolve ``layout=True`` canvas samples into samples on one named canvas.

    ``feed(sample)`` returns the resolved sample, the sample unchanged (not a layout sample)
    or None (the stroke started outside every canvas: the whole stroke is dropped and
    counted in ``dropped_strokes``).
    """

    def __init__(self, setup, snap: float = 0.05):
        self.setup = setup
        self.snap = float(snap)
        self._canvas = {}          # (source, stroke) -> Canvas or None
        self.dropped_strokes = 0

    def feed(self, s):
        if not isinstance(s, StrokeSample) or s.surface != "canvas" or not s.layout:
            return s
        key = (s.source, s.stroke)
        if s.phase == "down" or key not in self._canvas:
            c = self.setup.canvas_at((s.x, s.y)) or self._nearest(s.x, s.y)
            self._canvas[key] = c
            if c is None:
                self.dropped_strokes += 1
        c = self._canvas[key]
        if s.phase in ("up", "cancel"):
            self._canvas.pop(key, None)
        if c is None:
            return None
        x, y = c.to_canvas((s.x, s.y))
        return replace(s, canvas=c.name, layout=False, x=min(max(x, -1.0), 2.0),
                       y=min(max(y, -1.0), 2.0))

    def _nearest(self, x, y):
        best, dist = None, self.snap
        for c in self.setup.canvases:
            x0, y0, x1, y1 = c.rect
            dx, dy = max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)
            d = (dx * dx + dy * dy) ** 0.5
            if d <= dist:
                best, dist = c, d
        return best
