"""A descriptor-driven pen parser: reads the digitizer usages the report descriptor declares.

It looks for the input report that carries X and Y (Generic Desktop 0x30 / 0x31) and a tip
(Digitizer Tip Switch 0x42 or Tip Pressure 0x30), and reads, where present: tip pressure,
in range (0x32), tip switch, barrel switches (0x44, 0x5A), eraser / invert (0x45, 0x3C),
X / Y tilt (0x3D / 0x3E), hover distance (Generic Desktop Z). Wacom's vendor page 0xFF0D is read the way the Linux driver does
(``wacom_equivalent_usage``): a usage 0xSSUU on it means usage UU of sub-page SS (0x00:
Digitizer, 0x01: Generic Desktop), so 0xFF0D:0x0130 is X.

Each value is compiled once into (shift, mask, sign bit); :meth:`parse` converts the report
to one integer and shifts. A report whose id is not the pen report's gives None.
"""
from __future__ import annotations

from ...errors import ReportError
from ...pen import PenReport, clamp_tilt
from ..descriptor import ReportDescriptor

GD, DIG, WACOM_DIG = 0x01, 0x0D, 0xFF0D


def _u(page, uid):
    return page << 16 | uid


X, Y = _u(GD, 0x30), _u(GD, 0x31)
TIP_PRESSURE, IN_RANGE, INVERT = _u(DIG, 0x30), _u(DIG, 0x32), _u(DIG, 0x3C)
TILT_X, TILT_Y = _u(DIG, 0x3D), _u(DIG, 0x3E)
TIP_SWITCH, BARREL, ERASER, BARREL2 = _u(DIG, 0x42), _u(DIG, 0x44), _u(DIG, 0x45), _u(DIG, 0x5A)
DISTANCE = _u(GD, 0x32)  # Wacom reports hover distance as Generic Desktop Z
ROLES = {"x": X, "y": Y, "distance": DISTANCE, "pressure": TIP_PRESSURE, "in_range": IN_RANGE, "invert": INVERT,
         "tilt_x": TILT_X, "tilt_y": TILT_Y, "tip": TIP_SWITCH, "barrel": BARREL,
         "eraser": ERASER, "barrel2": BARREL2}


def equivalent_usage(usage: int) -> int:
    """Map a Wacom vendor-page usage to its standard equivalent (others unchanged)."""
    page, uid = usage >> 16, usage & 0xFFFF
    if page == WACOM_DIG:
        sub, u = uid >> 8, uid & 0xFF
        if sub == 0x00:
            return _u(DIG, u)
        if sub == 0x01:
            return _u(GD, u)
    return usage


class _Value:
    __slots__ = ("shift", "mask", "sign", "lmin", "lmax", "pmin", "pmax")

    def __init__(self, field, index):
        self.shift = field.bit_offset + index * field.size
        self.mask = (1 << field.size) - 1
        self.sign = 1 << (field.size - 1) if field.signed else 0
        self.lmin, self.lmax = field.logical_min, field.logical_max
        self.pmin, self.pmax = field.physical_min, field.physical_max

    def read(self, v: int) -> int:
        x = (v >> self.shift) & self.mask
        if self.sign and x & self.sign:
            x -= self.mask + 1
        return x


class DescriptorParser:
    """Parse pen reports as the report descriptor lays them out.

    Parameters
    ----------
    descriptor : ReportDescriptor or bytes
    report_id : int, optional: the pen report to use (default: the first that qualifies)
    """

    name = "generic"

    def __init__(self, descriptor, report_id: int | None = None, **_):
        if not isinstance(descriptor, ReportDescriptor):
            descriptor = ReportDescriptor(descriptor)
        self.descriptor = descriptor
        chosen = None
        for rep in descriptor.input_reports():
            if report_id is not None and rep.report_id != report_id:
                continue
            found = self._roles(rep)
            if "x" in found and "y" in found and ("tip" in found or "pressure" in found):
                chosen = (rep, found)
                break
        if chosen is None:
            which = f"report {report_id}" if report_id is not None else "any input report"
            raise ReportError(f"report descriptor: {which} has no pen usages (X, Y and a tip "
                              "switch or tip pressure)")
        rep, found = chosen
        self.report = rep
        self.report_id = rep.report_id if descriptor.uses_report_ids else None
        self.report_length = rep.size
        self.roles = sorted(found)
        v = {k: _Value(f, i) for k, (f, i) in found.items()}
        self._v = v
        self.x_range = (v["x"].lmin, v["x"].lmax)
        self.y_range = (v["y"].lmin, v["y"].lmax)
        p = v.get("pressure")
        self._pmin = p.lmin if p else 0
        self._pscale = 1.0 / (p.lmax - p.lmin) if p and p.lmax > p.lmin else 0.0
        self._tilt = {}
        for k in ("tilt_x", "tilt_y"):
            t = v.get(k)
            if t is not None:
                if t.pmax != t.pmin and t.lmax != t.lmin:  # physical range: taken as degrees
                    a = (t.pmax - t.pmin) / (t.lmax - t.lmin)
                    self._tilt[k] = (a, t.pmin - t.lmin * a)
                else:
                    self._tilt[k] = (1.0, 0.0)
        self._x, self._y, self._p = v["x"], v["y"], p
        self._tip, self._range = v.get("tip"), v.get("in_range")
        self._b1, self._b2 = v.get("barrel"), v.get("barrel2")
        self._er, self._inv = v.get("eraser"), v.get("invert")
        self._tx, self._ty = v.get("tilt_x"), v.get("tilt_y")
        self._d = v.get("distance")

    @staticmethod
    def _roles(rep) -> dict:
        found = {}
        for f in rep.fields:
            if f.constant or not f.variable:
                continue
            for i, u in enumerate(f.usages):
                u = equivalent_usage(u)
                for role, usage in ROLES.items():
                    if u == usage and role not in found:
                        found[role] = (f, i)
        return found

    def parse(self, r: bytes):
        if self.report_id is not None and (not r or r[0] != self.report_id):
            return None
        if len(r) < self.report_length:
            return None
        v = int.from_bytes(r, "little")
        in_range = bool(self._range.read(v)) if self._range else True
        if not in_range:
            return PenReport(0, 0, 0.0, False, False)
        p = (self._p.read(v) - self._pmin) * self._pscale if self._p else 0.0
        p = 0.0 if p < 0.0 else 1.0 if p > 1.0 else p
        tip = bool(self._tip.read(v)) if self._tip else p > 0.0
        barrel = (1 if self._b1 and self._b1.read(v) else 0) | (2 if self._b2 and self._b2.read(v) else 0)
        eraser = bool((self._er and self._er.read(v)) or (self._inv and self._inv.read(v)))
        tx = ty = 0.0
        if self._tx:
            a, b = self._tilt["tilt_x"]
            tx = clamp_tilt(self._tx.read(v) * a + b)
        if self._ty:
            a, b = self._tilt["tilt_y"]
            ty = clamp_tilt(self._ty.read(v) * a + b)
        d = self._d.read(v) if self._d else None
        return PenReport(self._x.read(v), self._y.read(v), p, tip, True, barrel, eraser, tx, ty, d)
