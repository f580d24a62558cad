"""The evdev decoding path: kernel input events (type, code, value) -> :class:`PenReport`.

Shared by the live :mod:`devices.evdev_source` and the evemu importer. Pure (it does not
need python-evdev): codes are the kernel's ``linux/input-event-codes.h`` values.

Per ``SYN_REPORT`` frame the decoder updates its state from ``EV_ABS`` (X, Y, pressure,
distance, tilt) and ``EV_KEY`` (``BTN_TOOL_*`` = in proximity, ``BTN_TOUCH`` = tip,
``BTN_STYLUS``/``BTN_STYLUS2`` = barrel buttons) and emits one report. After
``SYN_DROPPED`` the events up to the next ``SYN_REPORT`` are discarded, as libevdev does.

Pens without proximity: many UC-Logic, Huion and XP-Pen tablets on the generic HID driver
report no ``BTN_TOOL_*`` code at all, only ``BTN_TOUCH`` (kernel
``Documentation/input/event-codes.rst``: BTN_TOOL_<name> "should be set" by tablets, but
BTN_TOUCH alone is the minimum for a touch/pen contact). For such a device the tip contact
alone is the pen "in range": ``BTN_TOUCH`` 1 starts a stroke, 0 ends it. ``proximity``
says which kind the device is (from its capabilities: :func:`reports_proximity`); with
``None`` the decoder decides from the data: tip alone until the first ``BTN_TOOL_*`` event.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .pen import PenReport, clamp_tilt

EV_SYN, EV_KEY, EV_ABS, EV_MSC = 0x00, 0x01, 0x03, 0x04
SYN_REPORT, SYN_DROPPED = 0x00, 0x03
ABS_X, ABS_Y, ABS_PRESSURE, ABS_DISTANCE, ABS_TILT_X, ABS_TILT_Y = 0x00, 0x01, 0x18, 0x19, 0x1A, 0x1B
BTN_TOOL_PEN, BTN_TOOL_RUBBER, BTN_TOOL_BRUSH, BTN_TOOL_PENCIL, BTN_TOOL_AIRBRUSH = range(0x140, 0x145)
BTN_TOUCH, BTN_STYLUS, BTN_STYLUS2 = 0x14A, 0x14B, 0x14C
PEN_TOOLS = {BTN_TOOL_PEN, BTN_TOOL_RUBBER, BTN_TOOL_BRUSH, BTN_TOOL_PENCIL, BTN_TOOL_AIRBRUSH}
ABS_NAMES = {ABS_X: "ABS_X", ABS_Y: "ABS_Y", ABS_PRESSURE: "ABS_PRESSURE",
             ABS_DISTANCE: "ABS_DISTANCE", ABS_TILT_X: "ABS_TILT_X", ABS_TILT_Y: "ABS_TILT_Y"}


#: The decoder's state attribute each absolute axis sets.
_ABS_STATE = {ABS_X: "x", ABS_Y: "y", ABS_PRESSURE: "pressure", ABS_TILT_X: "tilt_x",
              ABS_TILT_Y: "tilt_y", ABS_DISTANCE: "distance"}


def reports_proximity(key_codes) -> bool:
    """Whether a device with these ``EV_KEY`` capability codes reports proximity (any BTN_TOOL_*)."""
    return any(c in PEN_TOOLS for c in key_codes)


class AbsInfo(NamedTuple):
    """An absolute axis: range and resolution (units per mm; per radian for tilt)."""

    minimum: int
    maximum: int
    resolution: int = 0


def tilt_degrees(value: int, info: AbsInfo | None) -> float:
    """A tilt axis value in degrees."""
    if info is None:
        return clamp_tilt(value)
    if info.resolution > 0:
        return clamp_tilt(math.degrees(value / info.resolution))
    if info.minimum >= 0:  # old Wacom style 0..127, centred
        return clamp_tilt(value - (info.minimum + info.maximum + 1) / 2)
    return clamp_tilt(value)


class EvdevPenDecoder:
    """Accumulate evdev events into one :class:`PenReport` per ``SYN_REPORT``.

    Parameters
    ----------
    absinfo : {code: AbsInfo}; must contain ABS_X and ABS_Y (ABS_PRESSURE to get pressure)
    proximity : True (the device reports BTN_TOOL_*), False (it does not: the tip contact
        alone starts and ends strokes) or None (decide from the data: tip alone until a
        BTN_TOOL_* event is seen)
    """

    def __init__(self, absinfo: dict, proximity: bool | None = None):
        from .errors import DeviceError
        for code in (ABS_X, ABS_Y):
            if code not in absinfo:
                raise DeviceError(f"evdev: the device has no {ABS_NAMES[code]} axis")
        self.absinfo = dict(absinfo)
        self.x_range = (absinfo[ABS_X].minimum, absinfo[ABS_X].maximum)
        self.y_range = (absinfo[ABS_Y].minimum, absinfo[ABS_Y].maximum)
        p = absinfo.get(ABS_PRESSURE)
        self._pmin = p.minimum if p else 0
        self._pscale = 1.0 / (p.maximum - p.minimum) if p and p.maximum > p.minimum else 0.0
        self.x = self.y = self.pressure = self.tilt_x = self.tilt_y = 0
        self.distance = None
        self.tool = None
        self.eraser = False
        self.touch = False
        self.buttons = 0
        self._dropped = False
        self.frames = 0
        self.proximity = proximity

    def feed(self, etype: int, code: int, value: int):
        """Consume one event; at ``SYN_REPORT`` return the frame's PenReport, else None."""
        if etype == EV_SYN:
            if code == SYN_DROPPED:
                self._dropped = True
                return None
            if code != SYN_REPORT:
                return None
            if self._dropped:
                self._dropped = False
                return None
            self.frames += 1
            return self.report()
        if self._dropped:
            return None
        if etype == EV_ABS:
            attr = _ABS_STATE.get(code)
            if attr is not None:
                setattr(self, attr, value)
        elif etype == EV_KEY:
            if code in PEN_TOOLS:
                if self.proximity is None:
                    self.proximity = True
                if value:
                    self.tool, self.eraser = code, code == BTN_TOOL_RUBBER
                elif self.tool == code:
                    self.tool = None
            elif code == BTN_TOUCH:
                self.touch = bool(value)
            elif code == BTN_STYLUS:
                self.buttons = (self.buttons | 1) if value else (self.buttons & ~1)
            elif code == BTN_STYLUS2:
                self.buttons = (self.buttons | 2) if value else (self.buttons & ~2)
        return None

    def report(self) -> PenReport:
        if self.tool is None and (self.proximity or not self.touch):
            return PenReport(self.x, self.y, 0.0, False, False)
        p = (self.pressure - self._pmin) * self._pscale
        p = 0.0 if p < 0.0 else 1.0 if p > 1.0 else p
        return PenReport(self.x, self.y, p, self.touch, True, self.buttons, self.eraser,
                         tilt_degrees(self.tilt_x, self.absinfo.get(ABS_TILT_X)),
                         tilt_degrees(self.tilt_y, self.absinfo.get(ABS_TILT_Y)), self.distance)
