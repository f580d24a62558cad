"""UC-Logic and the tablets built on it: Huion, Gaomon, XP-Pen, Ugee (vendor ids 5543, 256c,
28bd).

Facts, from the Linux ``hid-uclogic`` driver (drivers/hid/hid-uclogic-params.c,
hid-uclogic-core.c, hid-uclogic-rdesc.c; DIGImend project, Nikolai Kondrashov et al.):

- **Default mode.** Until initialised these tablets send the descriptor's "mouse mode" report
  (id 9: buttons, X / Y scaled to 0..2048 on Huion, pressure) -- decoded from the descriptor.
- **Initialisation is reading string descriptors** (``uclogic_params_huion_init``): string
  201 holds the firmware version; unless it is ``HUION_T153_160607`` string 200 is read
  (``uclogic_params_pen_init_v2``): at least 18 bytes, not plain UTF-16 text, giving X max
  = 24-bit LE at byte 2, Y max = 24-bit LE at byte 5, pressure max = LE16 at byte 8,
  resolution = LE16 at byte 10; reading it switches the tablet to **v2**. Otherwise string
  100 (12 bytes, ``uclogic_params_pen_init_v1``): X max LE16 at 2, Y max at 4, pressure max
  at 8, resolution at 10; reading it switches the tablet to **v1**.
- **v1 reports** are id 7: byte 1 = tip 0x01, barrels 0x02 / 0x04, in range 0x40 -- but the
  in-range bit is **inverted** (``UCLOGIC_PARAMS_PEN_INRANGE_INVERTED``: the driver does
  ``data[1] ^= 0x40``); X, Y, pressure LE16 at bytes 2, 4, 6.
- **v2 reports** are id 8 (declared as vendor bytes in the device's own descriptor):
  "fragmented high-resolution" coordinates -- X = LE16 bytes 2-3 with bits 16-23 in byte 8,
  Y = LE16 bytes 4-5 with bits 16-23 in byte 9, pressure LE16 bytes 6-7, tilt X / Y signed
  bytes 10 / 11 with Y flipped; no in-range bit (``UCLOGIC_PARAMS_PEN_INRANGE_NONE``: every
  report is in range, the pen leaves when reports stop). A byte 1 of 0xE0 and above is a frame
  sub-report (buttons 0xE0, touch ring / strip 0xF0, dial 0xF1, battery 0xF2), not the pen.
  The driver rearranges the bytes to X 24-bit at 2, Y 24-bit at 5, pressure at 8 and decodes
  them with its ``uclogic_rdesc_v2_pen_template_arr``; this module does the same (the
  template from :mod:`.template`).

In a **capture** there are no string descriptors: v2 is recognised by its vendor-defined id 8
report, its ranges are learnt from the data; v1's inverted in-range bit shows in the data as
the tip touching "out of range" (on a family device sending report 7 with no such evidence
either way, v1 is assumed as the driver does).
"""
from __future__ import annotations

from ...pen import pressure_max_from_data
from ..descriptor import ReportDescriptor
from ..parsers.generic import pen_roles
from .template import pen_descriptor

VENDOR_IDS = {0x5543: "UC-Logic", 0x256C: "Huion", 0x28BD: "XP-Pen / Ugee"}
DESCRIBE = "uclogic (v2 id 8 or v1 id 7 after reading the parameter strings; else the descriptor)"
TRANSITION_FIRMWARE = "HUION_T153_160607"
V1_ID, V2_ID, IN_RANGE = 7, 8, 0x40


def le(b: bytes, off: int, n: int) -> int:
    return int.from_bytes(b[off:off + n], "little")


def only_text(buf: bytes) -> bool:
    """True when a string descriptor holds only printable UTF-16 text (some tablets answer every
    unknown string with their model name: no parameters)."""
    return all(0x20 <= buf[i] < 0x7F and buf[i + 1] == 0 for i in range(2, len(buf) - 1, 2))


def parse_v2_params(buf: bytes):
    """(x_max, y_max, pressure_max, resolution) from string descriptor 200 (raw bytes with
    its two header bytes), or None when it is too short or only text."""
    if len(buf) < 18 or only_text(buf):
        return None
    x, y, p, res = le(buf, 2, 3), le(buf, 5, 3), le(buf, 8, 2), le(buf, 10, 2)
    return (x, y, p, res) if x and y and p else None


def parse_v1_params(buf: bytes):
    """(x_max, y_max, pressure_max, resolution) from string descriptor 100, or None (not 12
    bytes, only text -- the text check is ours, hid-uclogic's v1 probe checks the length --
    or a zero maximum)."""
    if len(buf) != 12 or only_text(buf):
        return None
    x, y, p, res = le(buf, 2, 2), le(buf, 4, 2), le(buf, 8, 2), le(buf, 10, 2)
    return (x, y, p, res) if x and y and p else None


def v1_fix(r: bytes):
    """A v1 report with its in-range bit the right way round (others unchanged)."""
    if len(r) >= 2 and r[0] == V1_ID:
        return bytes([r[0], r[1] ^ IN_RANGE]) + r[2:]
    return r


def v2_fix(r: bytes):
    """A v2 pen report rearranged to the template's layout (X 24-bit at byte 2, Y at 5,
    pressure at 8, tilt at 10 / 11 with Y un-flipped, in range set); None for frame
    sub-reports and other reports."""
    if len(r) < 10 or r[0] != V2_ID or r[1] >= 0xE0:
        return None
    d = bytearray(r) + bytes(max(0, 12 - len(r)))
    lo, hi = d[6], d[7]
    d[6], d[5], d[4], d[7], d[8], d[9] = d[5], d[4], d[8], d[9], lo, hi
    d[1] |= IN_RANGE
    d[11] = -d[11] & 0xFF
    return bytes(d)


def _v2_protocol(Protocol, x_max, y_max, p_max, notes, init=()):
    desc = pen_descriptor(V2_ID, x_max, y_max, p_max, xy_bits=24, tilt=True)
    return Protocol("uclogic-v2", desc, v2_fix, list(init), notes)


def _v1_protocol(Protocol, descriptor, notes, init=()):
    return Protocol("uclogic-v1", descriptor, v1_fix, list(init), notes)


def _is_v2_layout(d: ReportDescriptor) -> bool:
    rep = d.reports.get(("input", V2_ID))
    if rep is None or rep.size < 10 or pen_roles(rep):
        return False
    return all(u >> 16 >= 0xFF00 for f in rep.fields for u in f.usages)


def for_capture(vid, descriptor: bytes, reports, Protocol):
    d = ReportDescriptor(descriptor)
    if _is_v2_layout(d):
        pen = [f for f in (v2_fix(r) for r in reports) if f is not None]
        if not pen:
            return None
        x_max = max(le(r, 2, 3) for r in pen)
        y_max = max(le(r, 5, 3) for r in pen)
        p = max(le(r, 8, 2) for r in pen)
        p_max = pressure_max_from_data(p)
        pressure = f"pressure 0..{p_max}" if p else "pressure never above 0"
        note = (f"uclogic v2 (vendor-defined report 8): a capture has no parameter string, so the "
                f"ranges are taken from the data: X 0..{x_max}, Y 0..{y_max}, {pressure}")
        return _v2_protocol(Protocol, max(x_max, 1), max(y_max, 1), p_max, [note])
    rep = d.reports.get(("input", V1_ID))
    if rep is None:
        return None
    roles = pen_roles(rep)
    if "in_range" not in roles or "tip" not in roles:
        return None
    (rf, ri), (tf, ti) = roles["in_range"], roles["tip"]
    if rf.bit_offset + ri * rf.size != 14:          # the in-range bit must be 0x40 of byte 1
        return None
    inverted = normal = sent = 0
    for r in reports:
        if len(r) < rep.size or r[0] != V1_ID:
            continue
        sent += 1
        if tf.get(r, ti):
            if rf.get(r, ri):
                normal += 1
            else:
                inverted += 1
    if inverted > normal:
        why = f"{inverted} tip reports say 'out of range'"
    elif vid in VENDOR_IDS and sent and not normal:
        why = "no tip contact to tell; v1 firmware inverts it"
    else:
        return None
    return _v1_protocol(Protocol, descriptor, [f"uclogic v1: report 7's in-range bit read inverted ({why})"])


def string_bytes(device, index: int):
    """String descriptor ``index`` as raw bytes (its 2 header bytes rebuilt) through hidapi's
    ``get_indexed_string``, or None when the device or backend cannot read it."""
    try:
        s = device.get_indexed_string(index)
    except (OSError, IOError, ValueError, AttributeError, TypeError):
        return None
    if not s:
        return None
    data = s.encode("utf-16-le", "surrogatepass")
    return bytes([len(data) + 2, 3]) + data


def for_device(device, vid, pid, descriptor: bytes, Protocol):
    init = []
    ver = string_bytes(device, 201)
    version = ver[2:].decode("utf-16-le", "replace") if ver else ""
    init.append(f"read string 201 (firmware {version or 'unknown'})")
    if version != TRANSITION_FIRMWARE:
        buf = string_bytes(device, 200)
        init.append("read string 200 (v2 parameters)")
        params = parse_v2_params(buf) if buf else None
        if params is not None:
            x, y, p, res = params
            return _v2_protocol(Protocol, x, y, p, [f"uclogic v2: X 0..{x}, Y 0..{y}, pressure 0..{p}"
                                                    f" ({res} lpi) from string 200"], init)
    buf = string_bytes(device, 100)
    init.append("read string 100 (v1 parameters)")
    params = parse_v1_params(buf) if buf else None
    if params is not None:
        x, y, p, res = params
        return _v1_protocol(Protocol, pen_descriptor(V1_ID, x, y, p),
                            [f"uclogic v1: X 0..{x}, Y 0..{y}, pressure 0..{p} ({res} lpi) from "
                             "string 100; in-range bit inverted"], init)
    return Protocol("generic", descriptor, None, init,
                    ["uclogic: no parameter strings (not a UC-Logic pen interface, or the hidapi "
                     "backend cannot read string descriptors -- try backend=hid): decoding the "
                     "descriptor's reports (the tablet stays in its default mode)"])
