"""The tablet matching table (``tablets.json``, data, not code) and parser construction.

A :class:`TabletModel` says which parser decodes a device's pen reports, with the device's
maximum values and the feature report that switches it into tablet mode. Devices not in the
table use the descriptor-driven parser if their descriptor declares pen usages.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from core import fields

from ..errors import DeviceError
from .parsers import PARSERS, DescriptorParser

TABLE = Path(__file__).with_name("tablets.json")

#: vendors whose HID devices ``sketchx devices`` lists as tablets even without a parser
TABLET_VENDORS = {0x056A: "Wacom", 0x256C: "Huion", 0x28BD: "XP-Pen", 0x5543: "UC-Logic",
                  0x172F: "Waltop", 0x0B57: "Hanvon", 0x0458: "KYE / Genius"}
DIGITIZER_PAGES = (0x0D, 0xFF0D)


@dataclass(frozen=True)
class TabletModel:
    name: str
    vid: int
    pid: int
    parser: str
    report_length: int
    x_max: int
    y_max: int
    pressure_max: int
    init_feature: bytes | None

    @property
    def vidpid(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}"

    def make_parser(self):
        return PARSERS[self.parser](x_max=self.x_max, y_max=self.y_max, pressure_max=self.pressure_max)


def _hex16(entry, key, where):
    v = entry.get(key)
    try:
        n = int(v, 16)
    except (TypeError, ValueError):
        raise DeviceError(f"{where}.{key}: expected 4 hex digits, got {v!r}") from None
    if not 0 <= n <= 0xFFFF:
        raise DeviceError(f"{where}.{key}: {v!r} out of range")
    return n


def load_table(path=TABLE) -> tuple:
    """Read and validate the matching table; raises DeviceError naming the entry and field."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DeviceError(f"{path}: {e}") from None
    models, seen = [], set()
    for i, e in enumerate(doc.get("models", [])):
        where = f"{Path(path).name}: models[{i}]"
        vid, pid = _hex16(e, "vid", where), _hex16(e, "pid", where)
        parser = e.get("parser")
        if parser not in PARSERS or parser == DescriptorParser.name:
            raise DeviceError(f"{where}.parser: unknown parser {parser!r} (have {sorted(PARSERS)})")
        nums = {}
        for k in ("report_length", "x_max", "y_max", "pressure_max"):
            nums[k] = fields.integer(e.get(k), f"{where}.{k}", lo=1,       # core/fields.py
                                     error=lambda f, problem: DeviceError(f"{f}: {problem}"))
        if nums["report_length"] < PARSERS[parser].report_length and parser != "intuos3":
            raise DeviceError(f"{where}.report_length: {parser} reports need "
                              f"{PARSERS[parser].report_length} bytes")
        init = e.get("init_feature")
        if init is not None:
            try:
                init = bytes.fromhex(init)
            except (TypeError, ValueError):
                raise DeviceError(f"{where}.init_feature: not hex bytes: {init!r}") from None
        key = (vid, pid, nums["report_length"])
        if key in seen:
            raise DeviceError(f"{where}: duplicate vid/pid/report length {vid:04x}:{pid:04x}")
        seen.add(key)
        models.append(TabletModel(str(e.get("name") or f"{vid:04x}:{pid:04x}"), vid, pid, parser,
                                  init_feature=init, **nums))
    return tuple(models)


@lru_cache(maxsize=1)
def models() -> tuple:
    return load_table()


def match(vid: int, pid: int, report_length: int | None = None):
    """The model for this device (and report length, when known), or None."""
    for m in models():
        if m.vid == vid and m.pid == pid and (report_length is None or m.report_length == report_length):
            return m
    return None
