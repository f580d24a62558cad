"""KYE Systems / Genius tablets (vendor id 0458: EasyPen, MousePen).

Facts, from the Linux ``hid-kye`` driver (drivers/hid/hid-kye.c, Jiri Kosina, Nikolai
Kondrashov, David Yang):

- In their default mode the tablets send report 9: buttons 1-3 (1 = the tip), an in-range bit
  and absolute X / Y -- no pressure. The descriptor describes it, so it is decoded from the
  descriptor (the first button is the tip; pressure is 1.0 while it is down).
- ``kye_tablet_enable`` switches them to the full pen report (id 16, with pressure): a
  SET_REPORT of **feature report 5** whose first field has at least 7 values, set to
  ``12 10 11 12 00 00 00``. Sent on a live device whose descriptor has that report.
- Some models (MousePen i608X) send X past the descriptor's maximum (to 40,951 against
  32,767; the driver replaces their descriptor): a capture's range is learnt from its data.
"""
from __future__ import annotations

from ..descriptor import ReportDescriptor

VENDOR_IDS = {0x0458: "KYE / Genius"}
DESCRIBE = "kye (feature report 5 enables report 16 with pressure; else the descriptor)"
ENABLE = bytes([0x05, 0x12, 0x10, 0x11, 0x12, 0x00, 0x00, 0x00])


def has_enable_report(descriptor: bytes) -> bool:
    rep = ReportDescriptor(descriptor).reports.get(("feature", 5))
    return rep is not None and bool(rep.fields) and rep.fields[0].count >= 7


def for_capture(vid, descriptor: bytes, reports, Protocol):
    if vid not in VENDOR_IDS:
        return None
    ids = {r[0] for r in reports if r}
    notes = []
    if ids and ids <= {9}:
        notes.append("kye: the tablet sent report 9 only (not enabled: no pressure; feature report "
                     "5 switches it to report 16): pressure is 1.0 while the tip is down")
    return Protocol("kye", descriptor, None, [], notes)


def for_device(device, vid, pid, descriptor: bytes, Protocol):
    if not has_enable_report(descriptor):
        return Protocol("kye", descriptor, None, [], ["kye: no feature report 5 to enable the pen report"])
    try:
        device.send_feature_report(list(ENABLE))
    except (OSError, IOError, ValueError) as e:
        return Protocol("kye", descriptor, None, [], [f"kye: enabling feature report failed ({e}): "
                                                      "decoding report 9 (no pressure)"])
    return Protocol("kye", descriptor, None, ["sent feature report 05 12 10 11 12 00 00 00"], [])
