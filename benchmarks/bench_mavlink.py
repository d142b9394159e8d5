"""Benchmark of imuflow.io.mavlink: MAVLink messages decoded per second from a file.

Target (issue 3): at least 20,000 MAVLink messages/s decoded from a file. The shared SITL
tlog (23,894 messages) is repeated ``--repeat`` times into a temporary file (each repetition
looks like a vehicle reboot to the decoder, which handles and counts it) and read with
:func:`imuflow.io.mavlink.read_tlog`. For comparison: pymavlink's own tlog reader on the same
file, the bare frame decode, and the decoder's own cost per message. Also a synthetic
DataFlash log through :func:`read_dataflash`, and the resident-memory growth while reading
(bounded memory: it must not grow with the file).

    /work/main/.venv/bin/python benchmarks/bench_mavlink.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import os
import struct
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
import numpy as np  # noqa: E402
import psutil  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from imuflow.io import mavlink as mv  # noqa: E402
from imuflow.io.mavlink.dialect import mavlink2  # noqa: E402

TLOG = REPO.parent / "shared" / "data" / "mavlink" / "vtol-quadplane-sitl.tlog"


def best_of(n, fn):
    times = []
    outs = []
    for _ in range(n):
        t0 = time.perf_counter()
        outs.append(fn())
        times.append(time.perf_counter() - t0)
    return min(times), outs[int(np.argmin(times))], outs


def bench_tlog(path: Path, runs: int) -> None:
    proc = psutil.Process()

    def read():
        dec = mv.MavlinkDecoder(reorder_window_s=5.0)
        rss0 = proc.memory_info().rss
        peak = rss0
        samples = 0
        for batch in mv.read_tlog(path, decoder=dec):
            samples += sum(len(b["t_ns"]) for b in batch.values())
            peak = max(peak, proc.memory_info().rss)
        return dec, samples, (peak - rss0) / 1e6

    dt, (dec, samples, _), outs = best_of(runs, read)
    grow_mb = max(o[2] for o in outs)   # the first run allocates; later ones reuse
    n = dec.counters["decoded"]
    print(f"read_tlog:           {n:9d} messages in {dt:6.3f} s = {n / dt:9.0f} msg/s "
          f"({samples / dt:8.0f} samples/s; reboots counted {dec.counters['reboots']}, "
          f"RSS growth while reading {grow_mb:.1f} MB)")

    from pymavlink import mavutil

    def pymav():
        m = mavutil.mavlink_connection(str(path), dialect=mv.DIALECT)
        k = 0
        while m.recv_match() is not None:
            k += 1
        m.close()
        return k

    dt2, k, _ = best_of(1, pymav)
    print(f"pymavlink recv_match: {k:9d} messages in {dt2:6.3f} s = {k / dt2:9.0f} msg/s "
          f"(reading only, for comparison)")

    frames = [fr for _, fr in mv.iter_tlog_frames(TLOG)]
    parser = mavlink2.MAVLink(None)

    def decode_only():
        return [parser.decode(bytearray(f)) for f in frames]

    dt3, msgs, _ = best_of(runs, decode_only)
    print(f"pymavlink decode:     {len(frames):9d} frames   in {dt3:6.3f} s = "
          f"{len(frames) / dt3:9.0f} msg/s (bare frame decode, the floor)")

    def feed_only():
        dec = mv.MavlinkDecoder(reorder_window_s=5.0)
        for i, m in enumerate(msgs):
            dec.feed(m, i)
        dec.drain(final=True)
        return dec

    dt4, _, _ = best_of(runs, feed_only)
    print(f"decoder feed+drain:   {len(msgs):9d} messages in {dt4:6.3f} s = "
          f"{len(msgs) / dt4:9.0f} msg/s ({dt4 / len(msgs) * 1e6:.2f} us/message on top of decode)")


def write_dataflash(path: Path, n: int) -> int:
    st_imu = struct.Struct("<QBffffffIIfBBHH")
    fmt = struct.Struct("<BB4s16s64s")
    buf = bytearray()
    buf += b"\xa3\x95\x80" + fmt.pack(128, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")
    buf += b"\xa3\x95\x80" + fmt.pack(130, 3 + st_imu.size, b"IMU", b"QBffffffIIfBBHH",
                                      b"TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz")
    head = b"\xa3\x95\x82"
    rec = bytearray()
    for k in range(n):
        rec += head + st_imu.pack(1_000_000 + 2500 * k, k & 1, 0.01, -0.02, 0.003, 0.1, -0.2,
                                  -9.8, 0, 0, 40.0, 1, 1, 400, 400)
    buf += rec
    path.write_bytes(bytes(buf))
    return n


def bench_dataflash(tmp: Path, n: int, runs: int) -> None:
    path = tmp / "imu.bin"
    write_dataflash(path, n)

    def read():
        samples = 0
        for batch in mv.read_dataflash(path):
            samples += sum(len(b["t_ns"]) for b in batch.values())
        return samples

    dt, samples, _ = best_of(runs, read)
    print(f"read_dataflash:       {n:9d} messages in {dt:6.3f} s = {n / dt:9.0f} msg/s "
          f"({samples} IMU samples, {path.stat().st_size / 1e6:.1f} MB)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=20, help="copies of the shared tlog (default 20)")
    p.add_argument("--runs", type=int, default=3, help="best of this many runs (default 3)")
    p.add_argument("--dataflash", type=int, default=500_000,
                   help="IMU messages in the synthetic DataFlash log (default 500000)")
    args = p.parse_args(argv)
    if not TLOG.is_file():
        print(f"shared SITL log absent: {TLOG}", file=sys.stderr)
        return 1
    data = TLOG.read_bytes()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        big = tmp / "repeated.tlog"
        big.write_bytes(data * args.repeat)
        print(f"file: {TLOG.name} x {args.repeat} = {big.stat().st_size / 1e6:.1f} MB; "
              f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} cores")
        bench_tlog(big, args.runs)
        bench_dataflash(tmp, args.dataflash, args.runs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
