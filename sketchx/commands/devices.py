"""``sketchx devices``: list pen tablets (hidapi and evdev) and the registered sources.

For each HID tablet interface: VID:PID, interface, usage page, product, which parser
decodes it and what to do about permissions. Prints "no tablets found" (exit 0) when
there are none.
"""
from __future__ import annotations

import json

NAME = "devices"
HELP = "list pen tablets (VID:PID, interface, usage page, parser, permissions) and sources"


def add_arguments(p) -> None:
    p.add_argument("--backend", choices=("auto", "hidraw", "hid"), default="auto",
                   help="hidapi backend: hidraw (Linux kernel, default where available) or hid "
                        "(libusb on Linux: detaches the kernel driver while open)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from devices.errors import DeviceError
    from devices.evdev_source import list_pens
    from devices.hid.enumerate import list_tablets
    from devices.source import available_sources

    from ..errors import CliError
    try:
        tablets = list_tablets(args.backend)
    except (DeviceError, ImportError, OSError) as e:
        raise CliError(f"cannot enumerate HID devices ({e})") from None
    pens = list_pens()
    if args.json:
        print(json.dumps({
            "hid": [{"vid_pid": t.vidpid, "path": t.path.decode(errors="replace"), "interface": t.interface,
                     "usage_page": t.usage_page, "usage": t.usage, "product": t.product,
                     "parser": t.parser, "permission": t.permission} for t in tablets],
            "evdev": [{"path": p, "name": n, "vid_pid": vp, "readable": ok} for p, n, vp, ok in pens],
            "sources": available_sources()}, indent=2))
        return 0
    if not tablets and not pens:
        print("no tablets found")
    if tablets:
        print(f"HID tablets (backend {args.backend}):")
        for t in tablets:
            print(f"  {t.vidpid}  interface {t.interface}  usage page 0x{t.usage_page:04x}  "
                  f"{t.product or '?'}\n      path {t.path.decode(errors='replace')}\n"
                  f"      parser: {t.parser}\n      access: {t.permission}")
    if pens:
        print("evdev pens:")
        for p, n, vp, ok in pens:
            print(f"  {p}  {vp}  {n}" + ("" if ok else "  (no permission: see docs/tablets.md)"))
    print("sources: " + ", ".join(available_sources()))
    return 0
