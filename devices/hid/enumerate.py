"""Find pen tablets among the HID devices hidapi sees, and say how to use each.

``list_tablets()`` never opens a device (with hidapi's libusb backend opening would detach
the kernel driver); it checks file permissions instead and explains what to do about them.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass

from . import vendors
from .models import DIGITIZER_PAGES, TABLET_VENDORS, match

UDEV_HINT = ("no permission: install a udev rule (docs/tablets.md), e.g. "
             "KERNEL==\"hidraw*\", ATTRS{idVendor}==\"%04x\", TAG+=\"uaccess\"")


def hid_module(backend: str = "auto"):
    """The hidapi module for a backend: ``hidraw`` (Linux kernel hidraw, no driver detaching),
    ``hid`` (the PyPI build: libusb on Linux) or ``auto`` (hidraw where available)."""
    if backend not in ("auto", "hid", "hidraw"):
        from ..errors import DeviceError
        raise DeviceError(f"hid backend: {backend!r} is not one of auto, hid, hidraw")
    if backend in ("auto", "hidraw") and sys.platform.startswith("linux"):
        try:
            import hidraw
            return hidraw
        except ImportError:
            if backend == "hidraw":
                raise
    import hid
    return hid


@dataclass(frozen=True)
class TabletInfo:
    path: bytes
    vid: int
    pid: int
    interface: int
    usage_page: int
    usage: int
    product: str
    parser: str
    permission: str

    @property
    def vidpid(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}"

    def supported(self) -> bool:
        return not self.parser.startswith("none")


def device_node(path: bytes) -> str | None:
    """The file a hidapi path needs access to on Linux (hidraw node or usbfs node)."""
    p = path.decode(errors="replace") if isinstance(path, bytes) else str(path)
    if p.startswith("/dev/"):
        return p
    parts = p.split(":")
    if len(parts) == 3 and all(len(x) == 4 or len(x) == 2 for x in parts):
        try:  # libusb backend path: bus:device:interface, in hex
            return f"/dev/bus/usb/{int(parts[0], 16):03d}/{int(parts[1], 16):03d}"
        except ValueError:
            return None
    return None


def permission_hint(path: bytes, vid: int) -> str:
    node = device_node(path)
    if node is None or not sys.platform.startswith("linux"):
        return "ok"
    if not os.path.exists(node):
        return f"{node} missing"
    if os.access(node, os.R_OK | os.W_OK):
        return "ok"
    return UDEV_HINT % vid


def sysfs_descriptor(path) -> bytes | None:
    """The report descriptor of a hidraw node, read from sysfs without opening the device
    (``/sys/class/hidraw/hidrawN/device/report_descriptor``), or None."""
    p = path.decode(errors="replace") if isinstance(path, bytes) else str(path)
    if not p.startswith("/dev/hidraw"):
        return None
    try:
        with open(f"/sys/class/hidraw/{os.path.basename(p)}/device/report_descriptor", "rb") as f:
            return f.read()
    except OSError:
        return None


def _pen_reports(descriptor) -> str | None:
    """``"7, 9"``: the ids of the pen reports a descriptor describes ("" for none), or None
    when there is no (readable) descriptor."""
    if not descriptor:
        return None
    from ..errors import ReportError
    from .parsers import DescriptorParser
    try:
        ids = DescriptorParser(descriptor).report_ids
    except ReportError:
        return ""
    return ", ".join("none" if i is None else str(i) for i in ids)


def _parser_note(vid, pid, usage_page, descriptor=None) -> str:
    m = match(vid, pid)
    if m is not None:
        return f"{m.parser} ({m.name})"
    pens = _pen_reports(descriptor)
    if vendors.family_of(vid) is not None:
        return vendors.parser_name(vid, pid) + (f"; descriptor pen reports: {pens}" if pens else "")
    if pens:
        return f"generic (descriptor pen reports: {pens})"
    if pens == "":
        return "none (the report descriptor describes no pen report)"
    if usage_page in DIGITIZER_PAGES:
        return "generic (from the report descriptor)"
    return "none (not a pen interface, or an unknown report format)"


def list_tablets(backend: str = "auto", devices=None, read_descriptor=sysfs_descriptor) -> list:
    """TabletInfo for every HID interface that looks like a pen tablet; the parser named is
    the one the ``hid`` source would use (from the descriptor where it can be read without
    opening the device: hidraw's sysfs node).

    ``devices`` : an ``hid.enumerate()`` result to use instead of asking hidapi (tests);
    ``read_descriptor`` : path -> descriptor bytes or None.
    """
    if devices is None:
        devices = hid_module(backend).enumerate()
    out = []
    for d in devices:
        vid, pid, page = d.get("vendor_id", 0), d.get("product_id", 0), d.get("usage_page", 0)
        if vid not in TABLET_VENDORS and page not in DIGITIZER_PAGES:
            continue
        path = d.get("path", b"")
        out.append(TabletInfo(path, vid, pid, d.get("interface_number", -1), page, d.get("usage", 0),
                              (d.get("product_string") or TABLET_VENDORS.get(vid, "")).strip(),
                              _parser_note(vid, pid, page, read_descriptor(path)), permission_hint(path, vid)))
    return sorted(out, key=lambda t: (t.vid, t.pid, t.interface, t.path))
