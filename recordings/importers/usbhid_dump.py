"""usbhid-dump captures (``usbhid-dump -es``, as the DIGImend project publishes them) with the
report descriptor given separately, decoded like hid-recorder captures.

Format (usbhid-dump): blocks of a header line ``BUS:DEV:IFACE:STREAM <sec>.<usec>`` (decimal
bus / device / interface, unix time) followed by the report bytes in hex on one or more lines,
ended by a blank line. ``usbhid-dump -ed`` writes descriptors the same way with
``DESCRIPTOR`` for ``STREAM``; the descriptor file (``--descriptor``) may be such a dump or
plain hex bytes.

**The interface.** A dump holds the reports of every interface of the device. The reports
decoded are those of the descriptor's interface: the one its ``DESCRIPTOR`` header names,
else ``interface=`` when given, else the interface whose reports the descriptor describes best
(report ids and lengths), said in a note. Times are made relative to the first report kept;
a time that goes backwards (interleaved interfaces) is repaired to the previous one and
counted (``time_backwards_fixed``). Vendor and product ids are not in a dump: ``vid_pid``
gives them (for the matching table and the vendor protocols), else the vendor protocols
decide from the descriptor and the data alone.
"""
from __future__ import annotations

import re
from pathlib import Path

from devices.errors import DeviceError
from devices.hid.descriptor import ReportDescriptor

from ..errors import MalformedInput
from .hid_recorder import HidRecording, check_time, decode_reports

HEADER = re.compile(r"^(\d+):(\d+):(\d+):(STREAM|DESCRIPTOR)\s+(\S+)\s*$")


def read_blocks(path, kind: str | None = None) -> list:
    """[(line, (bus, dev, iface), kind, time, bytes)] of a usbhid-dump file; text that is only
    hex bytes (a descriptor saved without a header) is one block with no interface."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise MalformedInput(path, None, None, f"cannot read ({e.strerror or e})") from None
    blocks, cur = [], None
    for n, line in enumerate(lines, 1):
        s = line.strip()
        m = HEADER.match(s)
        if m:
            try:
                t = float(m.group(5))
            except ValueError:
                raise MalformedInput(path, n, m.group(4), f"bad time {m.group(5)!r}") from None
            cur = [n, tuple(int(g) for g in m.group(1, 2, 3)), m.group(4), t, bytearray()]
            blocks.append(cur)
        elif s and not s.startswith("#"):
            if cur is None:
                cur = [n, None, "DESCRIPTOR", 0.0, bytearray()]
                blocks.append(cur)
            try:
                cur[4] += bytes(int(t, 16) for t in s.split())
            except ValueError:
                raise MalformedInput(path, n, "bytes", f"not hex bytes: {s[:60]!r}") from None
        elif not s and cur is not None and cur[1] is not None:
            cur = None
    return [(b[0], b[1], b[2], b[3], bytes(b[4])) for b in blocks if kind is None or b[2] == kind]


def read_descriptor(path, interface: int | None = None):
    """(descriptor bytes, (bus, dev, iface) or None) from a descriptor file."""
    blocks = [b for b in read_blocks(path) if b[2] == "DESCRIPTOR"]
    if interface is not None and any(b[1] for b in blocks):
        blocks = [b for b in blocks if b[1] is None or b[1][2] == interface]
    if not blocks or not blocks[0][4]:
        raise MalformedInput(path, None, "descriptor", "no report descriptor bytes"
                             + (f" for interface {interface}" if interface is not None else ""))
    if len(blocks) > 1:
        ifaces = ", ".join(str(b[1][2]) for b in blocks if b[1])
        raise MalformedInput(path, None, "descriptor", f"descriptors of interfaces {ifaces}: pass "
                             "the interface to use")
    return blocks[0][4], blocks[0][1]


def _described(descriptor: bytes, reports) -> float:
    """The fraction of ``reports`` whose id and length an input report of the descriptor has."""
    d = ReportDescriptor(descriptor)
    sizes = {rid: rep.size for (k, rid), rep in d.reports.items() if k == "input"}
    ok = 0
    for r in reports:
        rid = r[0] if d.uses_report_ids and r else 0
        ok += rid in sizes and len(r) >= sizes[rid]
    return ok / len(reports) if reports else 0.0


def read_usbhid_dump(path, descriptor_path, *, interface: int | None = None, vid_pid=None) -> HidRecording:
    """The reports of the descriptor's interface in a usbhid-dump file."""
    path = Path(path)
    if descriptor_path is None:
        raise MalformedInput(path, None, "descriptor", "a usbhid-dump has no report descriptor: "
                             "pass --descriptor RD (the descriptor's hex text)")
    descriptor, where = read_descriptor(descriptor_path, interface)
    try:
        ReportDescriptor(descriptor)
    except DeviceError as e:
        raise MalformedInput(descriptor_path, None, "descriptor", str(e)) from None
    streams = read_blocks(path, "STREAM")
    if not streams:
        raise MalformedInput(path, None, None, "no STREAM blocks (not a usbhid-dump capture?)")
    by_iface = {}
    for b in streams:
        by_iface.setdefault(b[1], []).append(b)
    notes = []
    if where is not None and interface is None:
        interface = where[2]
    if interface is not None:
        chosen = [k for k in by_iface if k[2] == interface and (where is None or k[:2] == where[:2])] \
            or [k for k in by_iface if k[2] == interface]
        if not chosen:
            have = ", ".join(str(k[2]) for k in sorted(by_iface))
            raise MalformedInput(path, None, "interface", f"no reports of interface {interface} "
                                 f"(the dump has interfaces {have})")
        key = max(chosen, key=lambda k: len(by_iface[k]))
    else:
        score = {k: _described(descriptor, [b[4] for b in v]) for k, v in by_iface.items()}
        key = max(by_iface, key=lambda k: (score[k], len(by_iface[k])))
        if len(by_iface) > 1:
            notes.append(f"interface {key[2]} chosen: the descriptor describes {score[key]:.0%} of "
                         f"its {len(by_iface[key])} reports")
    kept = by_iface[key]
    dropped = {str(k[2]): len(v) for k, v in sorted(by_iface.items()) if k != key}
    vid = pid = None
    if vid_pid is not None:
        vid, pid = vid_pid
    rec = HidRecording(name=f"usbhid-dump {key[0]:03d}:{key[1]:03d} interface {key[2]}", bus=key[0],
                       vid=vid, pid=pid, descriptor=descriptor, kind="usbhid-dump")
    t0, last, fixed = kept[0][3], 0.0, 0
    for n, _, _, t, data in kept:
        rt = round(t - t0, 6)                   # usbhid-dump times are in microseconds
        if rt < last:                           # before the one before it (or the first)
            rt, fixed = last, fixed + 1
        last = check_time(rt, path, n, "STREAM")
        rec.reports.append((rt, data))
    if fixed:
        notes.append(f"{fixed} report times went backwards: each set to the time before it")
    rec.repaired = {"interface": key[2], "other_interfaces_dropped": dropped,
                    "time_backwards_fixed": fixed, "dump_notes": notes}
    return rec


def import_usbhid_dump(path, *, descriptor=None, interface=None, vid_pid=None, area=None,
                       keep_aspect=None, character="default"):
    """(events, source description, stats) of a usbhid-dump capture."""
    rec = read_usbhid_dump(path, descriptor, interface=interface, vid_pid=vid_pid)
    events, desc, stats = decode_reports(rec, path, area=area, keep_aspect=keep_aspect, character=character)
    stats["notes"] = stats.pop("dump_notes") + stats["notes"]
    desc["descriptor_file"] = Path(descriptor).name
    return events, desc, stats
