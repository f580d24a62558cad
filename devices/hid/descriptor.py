"""HID report descriptors, layered as in hid-tools: item -> field -> report -> descriptor.

- :func:`parse_items` splits the descriptor bytes into :class:`Item` (short items; long
  items are skipped).
- :class:`Field` is one Input/Output/Feature main item: its bit offset in the report, size,
  count, usages and logical range; :meth:`Field.get` reads value ``i`` out of a report.
- :class:`Report` is all fields of one report id and kind; :class:`ReportDescriptor` walks
  the items with the global-state stack and builds the reports.

Usages are 32-bit: ``page << 16 | id``. Bit offsets count from the start of the report as
delivered by hidapi, i.e. including the report-id byte when the descriptor uses report ids.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import ReportError

MAIN, GLOBAL, LOCAL = 0, 1, 2
#: Main item tags (HID 1.11 §6.2.2.4).
INPUT, OUTPUT, FEATURE, COLLECTION, END_COLLECTION = 0x8, 0x9, 0xB, 0xA, 0xC
KINDS = {INPUT: "input", OUTPUT: "output", FEATURE: "feature"}
#: Global item tags (HID 1.11 §6.2.2.7) with hid-tools' names: the global-state key each one
#: sets and whether its data is signed. Push (10) and Pop (11) save and restore that state.
GLOBAL_ITEMS = {
    0: ("Usage Page", "page", False),
    1: ("Logical Minimum", "lmin", True),
    2: ("Logical Maximum", "lmax", True),
    3: ("Physical Minimum", "pmin", True),
    4: ("Physical Maximum", "pmax", True),
    5: ("Unit Exponent", "uexp", True),
    6: ("Unit", "unit", False),
    7: ("Report Size", "size", False),
    8: ("Report ID", "rid", False),
    9: ("Report Count", "count", False),
}
PUSH, POP = 10, 11
#: Local item tags (HID 1.11 §6.2.2.8).
USAGE, USAGE_MINIMUM, USAGE_MAXIMUM = 0, 1, 2


@dataclass(frozen=True)
class Item:
    """One short item: ``offset`` in the descriptor, type (main/global/local), tag, data."""

    offset: int
    type: int
    tag: int
    size: int
    data: bytes

    @property
    def unsigned(self) -> int:
        return int.from_bytes(self.data, "little")

    @property
    def signed(self) -> int:
        return int.from_bytes(self.data, "little", signed=True) if self.data else 0


def parse_items(data: bytes) -> list:
    """The descriptor's short items in order. Raises ReportError on a cut item."""
    items, i, n = [], 0, len(data)
    while i < n:
        prefix = data[i]
        if prefix == 0xFE:  # long item: FE size tag data...
            if i + 2 >= n:
                raise ReportError(f"report descriptor: long item cut at offset {i}")
            i += 3 + data[i + 1]
            continue
        size = (0, 1, 2, 4)[prefix & 3]
        if i + 1 + size > n:
            raise ReportError(f"report descriptor: item at offset {i} needs {size} data bytes, "
                              f"{n - i - 1} left")
        items.append(Item(i, (prefix >> 2) & 3, prefix >> 4, size, bytes(data[i + 1:i + 1 + size])))
        i += 1 + size
    return items


@dataclass(frozen=True)
class Field:
    """One main item's data in a report.

    ``bit_offset`` : first bit in the report bytes (little-endian bit order, as HID)
    ``size`` : bits per value; ``count`` : number of values
    ``usages`` : (count,) usages of a variable field (empty for padding)
    ``logical_min`` / ``logical_max`` : the value range (signed when ``logical_min < 0``)
    ``physical_min`` / ``physical_max``, ``unit``, ``unit_exponent`` : physical scaling
    ``constant`` / ``variable`` / ``relative`` : main item flags; ``application`` : enclosing
    application usage
    """

    kind: str
    report_id: int
    bit_offset: int
    size: int
    count: int
    usages: tuple
    logical_min: int
    logical_max: int
    physical_min: int
    physical_max: int
    unit: int
    unit_exponent: int
    constant: bool
    variable: bool
    application: int
    relative: bool = False

    @property
    def signed(self) -> bool:
        return self.logical_min < 0

    def get(self, report: bytes, i: int = 0) -> int:
        """Value ``i`` of this field in ``report`` (sign-extended when signed)."""
        start = self.bit_offset + i * self.size
        if (start + self.size + 7) // 8 > len(report):
            raise ReportError(f"report {self.report_id}: {len(report)} bytes, field needs bits "
                              f"{start}..{start + self.size - 1}")
        v = (int.from_bytes(report, "little") >> start) & ((1 << self.size) - 1)
        if self.signed and v >> (self.size - 1):
            v -= 1 << self.size
        return v

    def usage_index(self, usage: int):
        try:
            return self.usages.index(usage)
        except ValueError:
            return None


@dataclass(frozen=True)
class Report:
    """All fields of one report id and kind; ``size`` in bytes including the id byte."""

    kind: str
    report_id: int
    fields: tuple
    size: int

    def find(self, usage: int):
        """(field, index) of the first variable value with this usage, or None."""
        for f in self.fields:
            if f.variable and not f.constant:
                i = f.usage_index(usage)
                if i is not None:
                    return f, i
        return None


class ReportDescriptor:
    """A parsed report descriptor: ``reports[(kind, report_id)] -> Report``."""

    def __init__(self, data: bytes):
        self.data = bytes(data)
        self.items = parse_items(self.data)
        self.uses_report_ids = any(it.type == GLOBAL and it.tag == 8 for it in self.items)
        self.reports = _Walk(8 if self.uses_report_ids else 0).run(self.items)

    @classmethod
    def from_bytes(cls, data: bytes) -> "ReportDescriptor":
        return cls(data)

    def input_reports(self) -> list:
        return [r for (k, _), r in sorted(self.reports.items()) if k == "input"]


def _usage(it: Item, page: int) -> int:
    """A Usage item's 32-bit usage: its own page when it has 4 bytes, else the current page."""
    return it.unsigned if it.size == 4 else (page << 16) | it.unsigned


class _Walk:
    """One pass over the items with the parser state of HID 1.11 §6.2.2: the global state
    (and its Push/Pop stack), the pending local usages, the open collections and, per report,
    the bit offset of the next field."""

    def __init__(self, first_bit: int):
        self.first_bit = first_bit       # 8 when reports start with their id byte
        self.g = dict(page=0, lmin=0, lmax=0, pmin=0, pmax=0, unit=0, uexp=0, size=0, count=0, rid=0)
        self.lmax_raw = None             # Logical Maximum read unsigned (see _main)
        self.stack, self.usages, self.umin, self.collections = [], [], None, []
        self.offsets, self.fields = {}, {}

    def run(self, items) -> dict:
        step = {GLOBAL: self._global, LOCAL: self._local, MAIN: self._main}
        for it in items:
            if it.type in step:
                step[it.type](it)
        return {k: Report(k[0], k[1], tuple(fs), (self.offsets[k] + 7) // 8) for k, fs in self.fields.items()}

    def _global(self, it: Item) -> None:
        if it.tag in GLOBAL_ITEMS:
            _, key, signed = GLOBAL_ITEMS[it.tag]
            self.g[key] = it.signed if signed else it.unsigned
            if key == "lmax":
                self.lmax_raw = it.unsigned
        elif it.tag == PUSH:
            self.stack.append((dict(self.g), self.lmax_raw))
        elif it.tag == POP:
            if not self.stack:
                raise ReportError(f"report descriptor: Pop without Push at offset {it.offset}")
            self.g, self.lmax_raw = self.stack.pop()

    def _local(self, it: Item) -> None:
        page = self.g["page"]
        if it.tag == USAGE:
            self.usages.append(_usage(it, page))
        elif it.tag == USAGE_MINIMUM:
            self.umin = _usage(it, page)
        elif it.tag == USAGE_MAXIMUM:
            if self.umin is None:
                raise ReportError(f"report descriptor: Usage Maximum without Minimum at offset {it.offset}")
            self.usages.extend(range(self.umin, _usage(it, page) + 1))
            self.umin = None

    def _main(self, it: Item) -> None:
        if it.tag == COLLECTION:
            self.collections.append((it.unsigned, self.usages[0] if self.usages else 0))
        elif it.tag == END_COLLECTION:
            if not self.collections:
                raise ReportError(f"report descriptor: End Collection without Collection at offset {it.offset}")
            self.collections.pop()
        elif it.tag in KINDS:
            self._field(KINDS[it.tag], it.unsigned)
        self.usages, self.umin = [], None         # a main item ends the local state

    def _field(self, kind: str, flags: int) -> None:
        g, usages = self.g, self.usages
        key = (kind, g["rid"])
        off = self.offsets.get(key, self.first_bit)
        constant, variable, relative = bool(flags & 1), bool(flags & 2), bool(flags & 4)
        lmax = g["lmax"]
        if g["lmin"] >= 0 and lmax < 0:
            lmax = self.lmax_raw  # e.g. Logical Maximum (255) written in one byte
        n = g["count"]
        if constant or not usages:
            us = ()
        elif variable:
            us = tuple(usages[i] if i < len(usages) else usages[-1] for i in range(n))
        else:
            us = tuple(usages)
        app = next((u for ctype, u in self.collections if ctype == 1), 0)
        self.fields.setdefault(key, []).append(
            Field(kind, g["rid"], off, g["size"], n, us, g["lmin"], lmax, g["pmin"], g["pmax"],
                  g["unit"], g["uexp"], constant, variable, app, relative))
        self.offsets[key] = off + g["size"] * n
