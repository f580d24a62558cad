"""A pen tablet over hidapi as a :class:`~devices.source.Source`.

Opens the device by path (default: the first supported tablet), sends the model's init
feature report (leaving mouse mode) -- or, for a tablet not in the table, runs its family's
vendor initialisation (``devices/hid/vendors``: UC-Logic parameter strings, the KYE enable
report) -- reads reports without blocking, decodes them with the model's parser (or the
descriptor-driven one, with the vendor protocol's fix) and turns them into strokes. The
decisions (protocol, ranges) are in ``describe()["notes"]``.
"""
from __future__ import annotations

import time

from ..area import AreaMapping, parse_area, parse_flag
from ..errors import DeviceError
from ..pen import PenStroker
from ..source import DeviceSource
from .enumerate import hid_module, list_tablets
from .choose import device_parser
from .models import match

READ_SIZE = 64


class HidTabletSource(DeviceSource):
    """Pen tablet over hidapi.

    Parameters
    ----------
    path : hidapi path (str or bytes); default the first tablet with a parser
    backend : ``auto`` | ``hidraw`` | ``hid`` (see :func:`devices.hid.enumerate.hid_module`)
    area : sub-area ``x0,y0,x1,y1`` (fractions of the tablet); keep_aspect : bool
    character : the ``character`` field of the events
    device : an opened hidapi-like device object (tests, simulated tablets); then ``vid``
        and ``pid`` must be given
    clock : callable returning seconds (default ``time.monotonic``)
    """

    kind = "hid"

    def __init__(self, path=None, *, backend="auto", area=None, keep_aspect=None,
                 character="default", device=None, vid=None, pid=None, clock=time.monotonic):
        self._clock = clock
        if device is None:
            mod = hid_module(backend)
            if path is None:
                found = [t for t in list_tablets(backend) if t.supported()]
                if not found:
                    raise DeviceError("no tablets found (run `sketchx devices`)")
                path, vid, pid = found[0].path, found[0].vid, found[0].pid
            else:
                path = path.encode() if isinstance(path, str) else path
                info = next((d for d in mod.enumerate() if d.get("path") == path), None)
                if info is None:
                    raise DeviceError(f"hid: no device at path {path!r} (run `sketchx devices`)")
                vid, pid = info["vendor_id"], info["product_id"]
            device = mod.device()
            try:
                device.open_path(path)
            except (OSError, IOError) as e:
                raise DeviceError(f"hid {path!r}: cannot open ({e}); see docs/tablets.md for "
                                  "permissions (udev rule)") from e
        if vid is None or pid is None:
            raise DeviceError("hid: vid and pid are needed with an opened device")
        self.vid, self.pid, self.path = int(vid), int(pid), path
        self.device = device
        model = match(self.vid, self.pid)
        descriptor = None
        if model is None:
            try:
                descriptor = bytes(device.get_report_descriptor())
            except (OSError, IOError, AttributeError) as e:
                raise DeviceError(f"hid {self.vidpid}: unknown model and no report descriptor ({e})") from e
        self.parser, self.model, self.protocol = device_parser(device, self.vid, self.pid, descriptor)
        if self.model is not None and self.model.init_feature:
            try:
                device.send_feature_report(list(self.model.init_feature))
            except (OSError, IOError) as e:
                raise DeviceError(f"hid {self.vidpid}: init feature report failed ({e})") from e
        device.set_nonblocking(1)
        self.mapping = AreaMapping(self.parser.x_range, self.parser.y_range, area=parse_area(area),
                                   keep_aspect=parse_flag(keep_aspect))
        self.stroker = PenStroker(self.mapping, source=f"hid:{self.vidpid}", character=character)
        self._t0 = clock()
        self.reports = 0

    @property
    def vidpid(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}"

    def poll(self, timeout: float = 0.0) -> list:
        if self.device is None:
            return []
        out = []
        wait_ms = max(0, int(timeout * 1000))
        while True:
            try:
                data = self.device.read(READ_SIZE, wait_ms) if wait_ms else self.device.read(READ_SIZE)
            except (OSError, IOError, ValueError) as e:
                raise DeviceError(f"hid {self.vidpid}: read failed ({e}); device unplugged?") from e
            wait_ms = 0
            if not data:
                return out
            self.reports += 1
            t = self._clock() - self._t0
            r = self.parser.parse(bytes(data))
            if r is not None:
                s = self.stroker.feed(r, t)
                if s is not None:
                    out.append(s)

    def describe(self) -> dict:
        return {"kind": self.kind, "id": f"hid:{self.vidpid}",
                "model": self.model.name if self.model else None, "parser": self.parser.name,
                "init": list(self.protocol.init) if self.protocol else [],
                "notes": list(getattr(self.parser, "notes", [])),
                "x_range": list(self.parser.x_range), "y_range": list(self.parser.y_range),
                "area": self.mapping.describe()["rect"]}
