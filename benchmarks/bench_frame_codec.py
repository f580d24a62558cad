"""Pose frame encode + decode (issue "Posing service": target <= 5 us for 64 joints).

Measures :class:`service.protocol.PoseFrame` ``encode()`` (header msgpack + float32 joint
data) and :func:`service.protocol.decode_update` (header check + ``np.frombuffer``) for 29
and 64 joints, beside a floor measured in the same run: the bare joint-array round trip
(``astype('<f4').tobytes()`` + ``np.frombuffer``), i.e. the part no protocol can avoid.
Median of many timed batches; run: ``python benchmarks/bench_frame_codec.py``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service.protocol import PoseFrame, decode_update  # noqa: E402

REGIONS = ("brow_l", "brow_r", "jaw")


def per_call_us(fn, batch: int, batches: int) -> float:
    """Median over ``batches`` of the mean time of ``batch`` calls, in microseconds."""
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter() - t0) / batch)
    return statistics.median(times) * 1e6


def measure(joints: int, batch: int, batches: int) -> dict:
    pos = np.random.default_rng(joints).normal(size=(joints, 3))
    frame = PoseFrame("default", 123456, 987654321, 12.345678, 1.7e9, REGIONS, "0123456789abcdef", pos)
    frames = frame.encode()
    raw = pos.astype("<f4").tobytes()

    def floor():
        np.frombuffer(pos.astype("<f4").tobytes(), dtype="<f4").reshape(joints, 3)

    def encode():
        PoseFrame("default", 123456, 987654321, 12.345678, 1.7e9, REGIONS, "0123456789abcdef", pos).encode()

    def decode():
        decode_update(frames)

    def both():
        decode_update(PoseFrame("default", 123456, 987654321, 12.345678, 1.7e9, REGIONS,
                                "0123456789abcdef", pos).encode())

    out = {"floor": per_call_us(floor, batch, batches), "encode": per_call_us(encode, batch, batches),
           "decode": per_call_us(decode, batch, batches), "both": per_call_us(both, batch, batches)}
    out["bytes"] = sum(len(f) for f in frames)
    out["payload"] = len(raw)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=2000)
    p.add_argument("--batches", type=int, default=50)
    args = p.parse_args(argv)
    print("### Pose frame encode + decode\n")
    print(f"median of {args.batches} batches of {args.batch} calls; Python {sys.version.split()[0]}, "
          f"numpy {np.__version__}; load average {' / '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print("| joints | frame bytes (topic+header+data) | floor: array round trip (us) | encode (us) "
          "| decode (us) | encode + decode (us) | target | ")
    print("|---:|---:|---:|---:|---:|---:|:---|")
    for j in (29, 64):
        m = measure(j, args.batch, args.batches)
        target = ("<= 5 us: met" if m["both"] <= 5.0 else "<= 5 us: NOT met") if j == 64 else "-"
        print(f"| {j} | {m['bytes']} | {m['floor']:.2f} | {m['encode']:.2f} | {m['decode']:.2f} "
              f"| {m['both']:.2f} | {target} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
