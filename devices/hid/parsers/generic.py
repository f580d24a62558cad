"""A descriptor-driven pen parser: reads the digitizer usages the report descriptor declares.

**Which report.** Every input report whose descriptor gives absolute X and Y (Generic Desktop
0x30 / 0x31) plus something that says the pen is there -- a tip (Digitizer Tip Switch 0x42),
Tip Pressure (0x30), In Range (0x32) or a first button (Button page 1, the tip of a pen in a
"mouse mode" report such as UC-Logic's and KYE's id 9) -- is a pen report, and each arriving
report is decoded by its own id. Reports of a Touch Screen or Touch Pad application are
fingers, not pens, and are left out. Devices do not always send the first such report: Huion,
UC-Logic, Ugee and KYE tablets send id 9 in their default mode although id 7 (or 16) comes
first in the descriptor.

**What is read**, where present: tip pressure, in range, tip switch, barrel switches (0x44,
0x5A; Buttons 2 / 3 in a report without a tip switch), eraser / invert (0x45, 0x3C), X / Y
tilt (0x3D / 0x3E), hover distance (Generic Desktop Z). Wacom's vendor page 0xFF0D is read
the way the Linux driver does (``wacom_equivalent_usage``): a usage 0xSSUU on it means usage
UU of sub-page SS (0x00: Digitizer, 0x01: Generic Desktop), so 0xFF0D:0x0130 is X. A report
without a pressure usage presses with 1.0 while the tip is down (as a mouse does in the
browser source).

**One coordinate range.** Positions of every pen report are given in the range of one of them
(``primary``: the report with the most pen usages, or, after :meth:`learn`, the one the
capture sends most), scaled linearly, so a device that switches reports keeps its strokes in
place.

**Values past the declared maximum** (XP-Pen G430 pressure to 2,047 against 1,023): a capture's
ranges are learnt from its data (:meth:`learn`); on a live device a pressure past the maximum
widens the pressure range to the next ``2**k - 1`` and a position past it is held at the
edge (the area mapping clamps it). Each is reported once in :attr:`notes`. A vendor protocol (``devices/hid/vendors``) may hand in a replacement
descriptor and a ``fix`` applied to every report before decoding, as the Linux drivers do.

Each value is compiled once into (shift, mask, sign bit); :meth:`parse` converts the report
to one integer and shifts. A report of another id gives None.
"""
from __future__ import annotations

from ...errors import ReportError
from ...pen import PenReport, clamp_tilt
from ...pen import pressure_max_from_data as _widened
from ..descriptor import ReportDescriptor

GD, DIG, BUTTON, WACOM_DIG = 0x01, 0x0D, 0x09, 0xFF0D


def _u(page, uid):
    return page << 16 | uid


X, Y = _u(GD, 0x30), _u(GD, 0x31)
TIP_PRESSURE, IN_RANGE, INVERT = _u(DIG, 0x30), _u(DIG, 0x32), _u(DIG, 0x3C)
TILT_X, TILT_Y = _u(DIG, 0x3D), _u(DIG, 0x3E)
TIP_SWITCH, BARREL, ERASER, BARREL2 = _u(DIG, 0x42), _u(DIG, 0x44), _u(DIG, 0x45), _u(DIG, 0x5A)
DISTANCE = _u(GD, 0x32)  # Wacom reports hover distance as Generic Desktop Z
ROLES = {"x": X, "y": Y, "distance": DISTANCE, "pressure": TIP_PRESSURE, "in_range": IN_RANGE, "invert": INVERT,
         "tilt_x": TILT_X, "tilt_y": TILT_Y, "tip": TIP_SWITCH, "barrel": BARREL,
         "eraser": ERASER, "barrel2": BARREL2,
         "button1": _u(BUTTON, 1), "button2": _u(BUTTON, 2), "button3": _u(BUTTON, 3)}
#: what makes a report with X and Y a pen report
PRESENCE = ("tip", "pressure", "in_range", "button1")
#: application collections of fingers, not pens (Digitizer Touch Screen, Touch Pad)
TOUCH_APPLICATIONS = (_u(DIG, 0x04), _u(DIG, 0x05))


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


def pen_roles(rep) -> dict:
    """``{role: (field, index)}`` of the pen usages of one report (absolute values only; none
    for a report of a touch screen or touch pad application: fingers are not pens)."""
    found = {}
    if any(equivalent_usage(f.application) in TOUCH_APPLICATIONS for f in rep.fields):
        return found
    for f in rep.fields:
        if f.constant or not f.variable or f.relative:
            continue
        for i, u in enumerate(f.usages):
            u = equivalent_usage(u)
            for role, usage in ROLES.items():
                if u == usage and role not in found:
                    found[role] = (f, i)
    if "tip" not in found and "button1" in found:      # a "mouse mode" pen report
        found["tip"] = found["button1"]
        for b, role in (("button2", "barrel"), ("button3", "barrel2")):
            if b in found and role not in found:
                found[role] = found[b]
    for b in ("button1", "button2", "button3"):
        found.pop(b, None)
    return found


def is_pen_report(found: dict) -> bool:
    return "x" in found and "y" in found and any(k in found for k in PRESENCE)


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


class _PenReportDecoder:
    """The values of one pen report id, compiled."""

    def __init__(self, rep, found: dict, uses_ids: bool):
        self.report = rep
        self.report_id = rep.report_id if uses_ids else None
        self.length = rep.size
        self.roles = sorted(found)
        v = {k: _Value(f, i) for k, (f, i) in found.items()}
        self.x, self.y, self.p = v["x"], v["y"], v.get("pressure")
        self.tip, self.range = v.get("tip"), v.get("in_range")
        self.b1, self.b2 = v.get("barrel"), v.get("barrel2")
        self.er, self.inv = v.get("eraser"), v.get("invert")
        self.tx, self.ty, self.d = v.get("tilt_x"), v.get("tilt_y"), v.get("distance")
        self.tilt = {}
        for name, t in (("tilt_x", self.tx), ("tilt_y", self.ty)):
            if t is not None:
                if t.pmax != t.pmin and t.lmax != t.lmin:  # physical range: taken as degrees
                    a = (t.pmax - t.pmin) / (t.lmax - t.lmin)
                    self.tilt[name] = (a, t.pmin - t.lmin * a)
                else:
                    self.tilt[name] = (1.0, 0.0)
        self.set_pressure_max(self.p.lmax if self.p else 0)
        self.xs = self.ys = None     # (target min, scale, own min) when not the primary report

    def set_pressure_max(self, pmax: int) -> None:
        self.pmax = pmax
        p = self.p
        self.pmin = p.lmin if p else 0
        self.pscale = 1.0 / (pmax - self.pmin) if p and pmax > self.pmin else 0.0


class DescriptorParser:
    """Parse pen reports as the report descriptor lays them out.

    Parameters
    ----------
    descriptor : ReportDescriptor or bytes
    report_id : int, optional: decode only this report (default: every pen report)
    fix : callable bytes -> bytes or None, optional: applied to each report before decoding
        (a vendor protocol's rewrite; None from it means "not a pen report")
    name : the parser name reported (default ``generic``; a vendor protocol's name with it)
    notes : list, optional: where :attr:`notes` go (a vendor protocol's, shared with its fix)
    """

    name = "generic"

    def __init__(self, descriptor, report_id: int | None = None, fix=None, name: str | None = None,
                 notes: list | None = None, **_):
        if not isinstance(descriptor, ReportDescriptor):
            descriptor = ReportDescriptor(descriptor)
        self.descriptor = descriptor
        if name:
            self.name = name
        self.fix = fix
        self.notes = notes if notes is not None else []
        self._noted = set()
        decoders = []
        for rep in descriptor.input_reports():
            if report_id is not None and rep.report_id != report_id:
                continue
            found = pen_roles(rep)
            if is_pen_report(found):
                decoders.append(_PenReportDecoder(rep, found, descriptor.uses_report_ids))
        if not decoders:
            which = f"report {report_id}" if report_id is not None else "any input report"
            raise ReportError(f"report descriptor: {which} has no pen usages (X and Y with a tip "
                              "switch, tip pressure, in-range bit or first button)")
        self.decoders = decoders
        self._by_id = {d.report_id: d for d in decoders}
        self._set_primary(max(decoders, key=lambda d: len(d.roles)))

    # -- the reports described ------------------------------------------------------------

    @property
    def report_ids(self) -> list:
        """The ids of the pen reports this parser decodes (None: the descriptor uses no ids)."""
        return [d.report_id for d in self.decoders]

    def _set_primary(self, primary) -> None:
        self.primary = primary
        self.report = primary.report
        self.report_id = primary.report_id
        self.report_length = primary.length
        self.roles = primary.roles
        px, py = primary.x, primary.y
        self.x_range = (px.lmin, px.lmax)
        self.y_range = (py.lmin, py.lmax)
        for d in self.decoders:
            if d is primary or ((d.x.lmin, d.x.lmax) == self.x_range and (d.y.lmin, d.y.lmax) == self.y_range):
                d.xs = d.ys = None
            else:
                d.xs = (px.lmin, (px.lmax - px.lmin) / max(1, d.x.lmax - d.x.lmin), d.x.lmin)
                d.ys = (py.lmin, (py.lmax - py.lmin) / max(1, d.y.lmax - d.y.lmin), d.y.lmin)

    def note(self, key, text: str) -> None:
        """Record ``text`` in :attr:`notes` once per ``key``."""
        if key not in self._noted:
            self._noted.add(key)
            self.notes.append(text)

    def _decoder(self, r: bytes):
        if self.fix is not None:
            r = self.fix(r)
            if r is None:
                return None, None
        if None in self._by_id:
            d = self._by_id[None]
        elif not r:
            return None, None
        else:
            d = self._by_id.get(r[0])
        if d is None or len(r) < d.length:
            return None, None
        return d, r

    # -- learning a capture's ranges ------------------------------------------------------

    def learn(self, reports) -> list:
        """Adapt to a whole capture before decoding it: the primary report becomes the pen
        report sent most, and an X, Y or pressure past its declared maximum widens that range
        (X / Y to the largest value seen, pressure to the next ``2**k - 1``). Returns the
        notes added (one line each)."""
        before = len(self.notes)
        seen, top = {}, {}
        for r in reports:
            d, r = self._decoder(r)
            if d is None:
                continue
            seen[id(d)] = seen.get(id(d), 0) + 1
            v = int.from_bytes(r, "little")
            if d.range is not None and not d.range.read(v):
                continue
            t = top.setdefault(id(d), [d.x.lmin, d.y.lmin, d.pmin])
            t[0] = max(t[0], d.x.read(v))
            t[1] = max(t[1], d.y.read(v))
            if d.p is not None:
                t[2] = max(t[2], d.p.read(v))
        for d in self.decoders:
            t = top.get(id(d))
            if t is None:
                continue
            rid = "" if d.report_id is None else f"report {d.report_id}: "
            for axis, val, got in (("X", d.x, t[0]), ("Y", d.y, t[1])):
                if got > val.lmax:
                    self.note(("range", d.report_id, axis), f"{rid}{axis} reaches {got} past the declared "
                              f"maximum {val.lmax}: the range is taken from the data")
                    val.lmax = got
            if d.p is not None and t[2] > d.pmax:
                wide = _widened(t[2])
                self.note(("range", d.report_id, "pressure"), f"{rid}pressure reaches {t[2]} past the "
                          f"declared maximum {d.pmax}: taken as 0..{wide}")
                d.set_pressure_max(wide)
        primary = self.primary
        if seen and id(primary) not in seen:
            primary = next(d for d in self.decoders if seen.get(id(d)) == max(seen.values()))
        self._set_primary(primary)
        return self.notes[before:]

    # -- decoding -------------------------------------------------------------------------

    def parse(self, r: bytes):
        """The :class:`PenReport` of a pen report (out of range: all zero), None for others."""
        d, r = self._decoder(r)
        if d is None:
            return None
        v = int.from_bytes(r, "little")
        if d.range is not None and not d.range.read(v):
            return PenReport(0, 0, 0.0, False, False)
        tip = bool(d.tip.read(v)) if d.tip else None
        if d.p is not None:
            raw = d.p.read(v)
            if raw > d.pmax:
                wide = _widened(raw)
                self.note(("range", d.report_id, "pressure"), f"pressure reaches {raw} past the "
                          f"declared maximum {d.pmax}: taken as 0..{wide} from now on")
                d.set_pressure_max(wide)
            p = (raw - d.pmin) * d.pscale
            p = 0.0 if p < 0.0 else 1.0 if p > 1.0 else p
        else:
            p = 1.0 if tip else 0.0
        if tip is None:
            tip = p > 0.0
        barrel = (1 if d.b1 and d.b1.read(v) else 0) | (2 if d.b2 and d.b2.read(v) else 0)
        eraser = bool((d.er and d.er.read(v)) or (d.inv and d.inv.read(v)))
        tx = ty = 0.0
        if d.tx:
            a, b = d.tilt["tilt_x"]
            tx = clamp_tilt(d.tx.read(v) * a + b)
        if d.ty:
            a, b = d.tilt["tilt_y"]
            ty = clamp_tilt(d.ty.read(v) * a + b)
        dist = d.d.read(v) if d.d else None
        x, y = d.x.read(v), d.y.read(v)
        if x > d.x.lmax or y > d.y.lmax:
            self.note(("range", d.report_id, "xy"), f"a position ({x}, {y}) past the declared maximum "
                      f"({d.x.lmax}, {d.y.lmax}): held at the edge")
        if d.xs is not None:
            x = round(d.xs[0] + (x - d.xs[2]) * d.xs[1])
            y = round(d.ys[0] + (y - d.ys[2]) * d.ys[1])
        return PenReport(x, y, p, tip, True, barrel, eraser, tx, ty, dist)
