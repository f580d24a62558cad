"""Pen devices through the Linux kernel driver (``/dev/input/event*``, python-evdev).

The kernel keeps its driver (nothing is detached, unlike hidapi's libusb backend); the
device is only grabbed (exclusive) when ``grab=True``. Events go through the same decoder
as evemu recordings (:mod:`devices.evdev_decode`) and become strokes the same way.
"""
from __future__ import annotations

import select

from .area import AreaMapping, parse_area, parse_flag
from .errors import DeviceError
from .evdev_decode import (ABS_PRESSURE, ABS_X, BTN_TOOL_PEN, BTN_TOUCH, EV_ABS, EV_KEY, AbsInfo,
                           EvdevPenDecoder, reports_proximity)

ABS_MT_POSITION_X = 0x35
BTN_TOOL_FINGER = 0x145


def is_pen(caps) -> bool:
    """A pen: ABS_X and BTN_TOOL_PEN, or (tablets without proximity, e.g. UC-Logic on the
    generic HID driver) ABS_X + ABS_PRESSURE + BTN_TOUCH and nothing of a touchpad/screen."""
    keys, axes = caps.get(EV_KEY, []), caps.get(EV_ABS, [])
    axes = [a[0] if isinstance(a, tuple) else a for a in axes]
    if ABS_X not in axes:
        return False
    if BTN_TOOL_PEN in keys:
        return True
    return (BTN_TOUCH in keys and ABS_PRESSURE in axes and BTN_TOOL_FINGER not in keys
            and ABS_MT_POSITION_X not in axes)
from .pen import PenStroker
from .source import DeviceSource


def _evdev():
    try:
        import evdev
    except ImportError as e:  # not Linux, or python-evdev not installed
        raise DeviceError(f"evdev: python-evdev is not available ({e})") from e
    return evdev


def list_pens() -> list:
    """[(path, name, vid:pid, readable)] of input devices that report a pen tool and ABS_X."""
    try:
        evdev = _evdev()
        paths = evdev.list_devices()
    except (DeviceError, OSError):
        return []
    out = []
    for p in paths:
        try:
            d = evdev.InputDevice(p)
        except OSError:
            out.append((p, "?", "?", False))
            continue
        try:
            caps = d.capabilities()
            if is_pen(caps):
                out.append((p, d.name, f"{d.info.vendor:04x}:{d.info.product:04x}", True))
        finally:
            d.close()
    return out


class EvdevSource(DeviceSource):
    """A pen from ``/dev/input/eventN``.

    Parameters
    ----------
    path : the event device (default: the first pen found)
    grab : take the device exclusively (the desktop stops seeing the pen)
    area, keep_aspect, character : as for :class:`devices.hid.source.HidTabletSource`
    """

    kind = "evdev"

    def __init__(self, path=None, *, grab=False, area=None, keep_aspect=None, character="default"):
        evdev = _evdev()
        if path is None:
            pens = [p for p in list_pens() if p[3]]
            if not pens:
                raise DeviceError("evdev: no pen devices found in /dev/input (permissions: "
                                  "add yourself to the 'input' group, see docs/tablets.md)")
            path = pens[0][0]
        try:
            self.device = evdev.InputDevice(path)
        except OSError as e:
            raise DeviceError(f"evdev {path}: cannot open ({e})") from e
        self.path = path
        caps = self.device.capabilities(absinfo=True)
        absinfo = {code: AbsInfo(i.min, i.max, i.resolution) for code, i in caps.get(EV_ABS, [])}
        self.decoder = EvdevPenDecoder(absinfo, proximity=reports_proximity(caps.get(EV_KEY, [])))
        if parse_flag(grab):
            self.device.grab()
        self.mapping = AreaMapping(self.decoder.x_range, self.decoder.y_range, area=parse_area(area),
                                   keep_aspect=parse_flag(keep_aspect))
        self.stroker = PenStroker(self.mapping, source=f"evdev:{self.device.name}"[:128],
                                  character=character)
        self._t0 = None

    def poll(self, timeout: float = 0.0) -> list:
        if self.device is None:
            return []
        r, _, _ = select.select([self.device.fd], [], [], max(0.0, timeout))
        if not r:
            return []
        out = []
        try:
            for e in self.device.read():
                t = e.timestamp()
                if self._t0 is None:
                    self._t0 = t
                rep = self.decoder.feed(e.type, e.code, e.value)
                if rep is not None:
                    s = self.stroker.feed(rep, max(0.0, t - self._t0))
                    if s is not None:
                        out.append(s)
        except BlockingIOError:
            pass
        except OSError as e:
            raise DeviceError(f"evdev {self.path}: read failed ({e}); device unplugged?") from e
        return out

    def describe(self) -> dict:
        return {"kind": self.kind, "id": f"evdev:{self.path}", "name": self.device.name if self.device else None,
                "x_range": list(self.decoder.x_range), "y_range": list(self.decoder.y_range),
                "area": self.mapping.describe()["rect"]}
