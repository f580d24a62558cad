"""Decode of one tablet report (issue "Input"): median time per report for each parser.

Reports are built from the documented layouts (and, for the PenPartner layout, the real
hid-recorder capture when ../shared is present); the floor is a bare
``int.from_bytes(report, "little")`` measured in the same run. Target: <= 5 us median.
Run: ``python benchmarks/bench_tablet_decode.py [--shared ../shared]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from devices.hid.models import match  # noqa: E402
from devices.hid.parsers import DescriptorParser, GraphireParser, Intuos3Parser, Intuos10Parser  # noqa: E402

TARGET_US = 5.0
CTL4100 = "assets/tablets/hid/Wacom-Intuos-S-3rd-gen-CTL-4100.056A-0374.hid.bin"
PENPARTNER = "assets/tablets/hid/Wacom-PenPartner.hidrecord.txt"


def median_us(fn, reports, rounds=15, inner=2000):
    """Median over rounds of the mean time of ``fn(report)`` (us), cycling through reports."""
    n = len(reports)
    batch = [reports[i % n] for i in range(inner)]
    out = []
    pc = time.perf_counter
    for _ in range(rounds):
        t0 = pc()
        for r in batch:
            fn(r)
        out.append((pc() - t0) / inner * 1e6)
    return statistics.median(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    args = ap.parse_args(argv)

    g_reports = [GraphireParser.build(x=1000 + i, y=800 + i, pressure=i % 256, tip=bool(i % 3)) for i in range(64)]
    pp = args.shared / PENPARTNER
    if pp.exists():
        from recordings.importers.hid_recorder import read_hid_recording
        g_reports = [d for _, d in read_hid_recording(pp).reports if d[0] == 2]
        g_src = "PenPartner capture"
    else:
        g_src = "built"
    i10 = [Intuos10Parser.build(x=100 * i, y=50 * i, pressure=i * 16, tip=bool(i % 2)) for i in range(64)]
    i3 = [Intuos3Parser.build(x=200 * i, y=120 * i, pressure=i * 60, tip=bool(i % 2), barrel=i % 4) for i in range(64)]
    rows = []
    floor = median_us(lambda r: int.from_bytes(r, "little"), i3)
    rows.append(("floor: int.from_bytes(report)", "27 B", floor))
    rows.append((f"graphire (PenStation2, {g_src})", "8 B", median_us(match(0x056A, 0x0061).make_parser().parse, g_reports)))
    rows.append(("intuos10 (CTL-472)", "10 B", median_us(match(0x056A, 0x037A).make_parser().parse, i10)))
    rows.append(("intuos3 0x10 (CTL-4100)", "27 B", median_us(match(0x056A, 0x0374).make_parser().parse, i3)))
    desc = args.shared / CTL4100
    if desc.exists():
        rows.append(("generic, CTL-4100 descriptor", "27 B", median_us(DescriptorParser(desc.read_bytes()).parse, i3)))
    else:
        print(f"note: {desc} not found; the descriptor-driven parser is not measured")
    print(f"{'parser':<44} {'report':>6} {'median us':>10} {'x floor':>8}  target <= {TARGET_US} us")
    ok = True
    for name, size, us in rows:
        mark = "" if name.startswith("floor") else ("ok" if us <= TARGET_US else "SLOW")
        ok &= mark != "SLOW"
        print(f"{name:<44} {size:>6} {us:>10.3f} {us / floor:>8.1f}  {mark}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
