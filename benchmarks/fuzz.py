"""Fuzzing of every decoder a byte from outside reaches, seeded with the real logs.

Each decoder is a *target*: seeds (small pieces of the real files in ``../shared/data`` and of
the shipped pipelines), the call a user's input reaches (the reader of ``imuflow info`` /
``allan`` / the file sources, the live MAVLink decoder, the protobuf codec, ``imuflow
check``), and the errors it documents as a clear message (``UserInputError``, ``CodecError``,
``PipelineError``...). Inputs are the seeds mutated (bit flips, interesting values of 1-8
bytes, truncation, splicing of two seeds, insertion and deletion of bytes and of the format's
tokens, and, field-aware where cheap, MAVLink frames whose CRC is recomputed after their
payload was mutated so that they reach the message handlers). Per target it reports

- inputs: how many were run,
- crashes: inputs that raised anything other than the documented clear error (one line per
  distinct place, with the first input saved under ``--out``),
- hangs: inputs that took more than ``--hang-s`` (1 s) of CPU time, twice (a first use
  imports lazily), or ran past ``--timeout-s`` of wall-clock time (then stopped),
- peak memory: the process's peak resident set, MB (address space capped at ``--max-mb``, so
  a runaway allocation is a crash, not a dead machine).

The test suite runs a short seeded slice of the same targets (``tests/test_fuzz_decoders.py``).

    /work/main/.venv/bin/python benchmarks/fuzz.py --decoder tlog --inputs 100000 [--seed 1]
    /work/main/.venv/bin/python benchmarks/fuzz.py --decoder all --inputs 100000

Method: coverage-free mutational fuzzing in the manner of AFL's deterministic and havoc stages
(M. Zalewski, "american fuzzy lop", technical whitepaper, 2016), with structure-aware repair of
checksums (the MAVLink CRC-16/MCRF4XX with its CRC_EXTRA, mavlink.io/en/guide/serialization).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import signal
import struct
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

os.environ["MAVLINK20"] = "1"
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
DATA = REPO.parent / "shared" / "data"

INTERESTING = (b"\x00", b"\xff", b"\x7f", b"\x80", b"\x01", b"\xfe", b"\x00\x00", b"\xff\xff",
               b"\x7f\xff", b"\x00\x80", b"\xff\xff\xff\xff", b"\x00\x00\x00\x80",
               b"\xff\xff\xff\x7f", b"\x00" * 8, b"\xff" * 8, b"\xff\xff\xff\xff\xff\xff\xff\x7f",
               struct.pack("<d", float("nan")), struct.pack("<d", float("inf")),
               struct.pack("<f", float("nan")), struct.pack("<f", 1e30),
               struct.pack(">Q", 2**63), struct.pack("<Q", 10**19))


class Hang(BaseException):
    """An input ran past the timeout (raised by the alarm; BaseException so that a decoder's
    ``except Exception`` does not swallow it)."""


# ---------------------------------------------------------------------- mutation
def _mavlink_crc_extra():
    from imuflow.io.mavlink.dialect import mavlink2

    return {mid: cls.crc_extra for mid, cls in mavlink2.mavlink_map.items()}


_CRC_EXTRA = None


def repair_mavlink_crcs(buf: bytearray, timestamps: bool) -> bytearray:
    """Recompute the CRC of every MAVLink 2 / 1 frame found in ``buf`` (after a tlog's 8-byte
    timestamp if ``timestamps``), so a mutated payload is decoded instead of rejected."""
    global _CRC_EXTRA
    from pymavlink.generator.mavcrc import x25crc

    if _CRC_EXTRA is None:
        _CRC_EXTRA = _mavlink_crc_extra()
    pos, n, skip = 0, len(buf), 8 if timestamps else 0
    while pos + skip + 8 <= n:
        p = pos + skip
        mk = buf[p]
        if mk == 0xFD and p + 10 <= n:
            ln = buf[p + 1]
            mid = buf[p + 7] | buf[p + 8] << 8 | buf[p + 9] << 16
            body_end = p + 10 + ln
            sig = 13 if buf[p + 2] & 1 else 0
        elif mk == 0xFE:
            ln = buf[p + 1]
            mid = buf[p + 5]
            body_end = p + 6 + ln
            sig = 0
        else:
            pos += 1
            continue
        if body_end + 2 > n or mid not in _CRC_EXTRA:
            pos += 1
            continue
        crc = x25crc(bytes(buf[p + 1:body_end]))
        crc.accumulate(bytes([_CRC_EXTRA[mid]]))
        buf[body_end:body_end + 2] = struct.pack("<H", crc.crc)
        pos = body_end + 2 + sig
    return buf


def mutate(rng: np.random.Generator, seeds: list[bytes], tokens: tuple = (),
           repair=None) -> bytes:
    """One mutant of a random seed: 1 to 4 stacked mutations (AFL's havoc), then ``repair``."""
    data = bytearray(seeds[rng.integers(len(seeds))])
    for _ in range(int(rng.integers(1, 5))):
        op = int(rng.integers(9 if tokens else 8))
        n = len(data)
        if op == 0 and n:                                  # flip 1..8 bits
            for _ in range(int(rng.integers(1, 9))):
                i = int(rng.integers(n * 8))
                data[i // 8] ^= 1 << (i % 8)
        elif op == 1 and n:                                # an interesting value
            v = INTERESTING[rng.integers(len(INTERESTING))]
            i = int(rng.integers(n))
            data[i:i + len(v)] = v
        elif op == 2 and n:                                # random bytes over
            i = int(rng.integers(n))
            k = int(rng.integers(1, 9))
            data[i:i + k] = rng.integers(0, 256, k, dtype=np.uint8).tobytes()
        elif op == 3 and n:                                # truncate
            del data[int(rng.integers(n)):]
        elif op == 4:                                      # insert random bytes
            i = int(rng.integers(n + 1))
            data[i:i] = rng.integers(0, 256, int(rng.integers(1, 33)), dtype=np.uint8).tobytes()
        elif op == 5 and n:                                # delete a range
            i = int(rng.integers(n))
            del data[i:i + int(rng.integers(1, 65))]
        elif op == 6 and n:                                # duplicate a range
            i = int(rng.integers(n))
            k = int(rng.integers(1, 257))
            j = int(rng.integers(n + 1))
            data[j:j] = data[i:i + k]
        elif op == 7:                                      # splice with another seed
            other = seeds[rng.integers(len(seeds))]
            i = int(rng.integers(n + 1))
            j = int(rng.integers(len(other) + 1))
            data = data[:i] + other[j:]
        elif op == 8:                                      # a token of the format
            t = tokens[rng.integers(len(tokens))]
            i = int(rng.integers(n + 1))
            if rng.random() < 0.5:
                data[i:i] = t
            else:
                data[i:i + len(t)] = t
    if repair is not None and rng.random() < 0.5:
        data = repair(data)
    return bytes(data)


# ---------------------------------------------------------------------- targets
@dataclass
class Target:
    """A decoder under fuzzing: ``run(data)`` feeds it one input; ``clear`` are the errors it
    documents (a message for the user), anything else is a crash."""

    name: str
    seeds: list
    run: object
    clear: tuple
    tokens: tuple = ()
    repair: object = None
    what: str = ""


class _Scratch:
    """One file in a RAM folder that each input is written to (the readers take paths)."""

    def __init__(self, suffix: str):
        base = "/dev/shm" if os.path.isdir("/dev/shm") else None
        self.dir = tempfile.mkdtemp(prefix="imuflow-fuzz-", dir=base)
        self.path = Path(self.dir) / f"input{suffix}"

    def write(self, data: bytes) -> Path:
        self.path.write_bytes(data)
        return self.path


def _read_all(path, csv=None):
    """What every offline verb does with a file: open it, list its streams, read them all."""
    from imuflow.io.readers import open_log

    reader = open_log(path, csv)
    reader.streams()
    for _ in reader.values():
        pass
    return reader


def _tlog_records(path: Path, first: int, count: int) -> bytes:
    """``count`` whole records (timestamp + frame) of a tlog from record ``first`` on."""
    from imuflow.io.mavlink import iter_tlog_frames

    out = []
    for i, (ts, frame) in enumerate(iter_tlog_frames(path)):
        if i >= first + count:
            break
        if i >= first:
            out.append(struct.pack(">Q", ts) + frame)
    return b"".join(out)


def _imu_from_ulog(n: int):
    from imuflow.io.readers import open_log

    reader = open_log(DATA / "px4" / "sample_log_small.ulg")
    imu = next(reader.imu())
    return imu.take(slice(0, n)), reader


def _csv_seeds(imu) -> list[bytes]:
    t = (imu.t_ns - imu.t_ns[0]) / 1e9
    rows = np.column_stack([t, imu.gyro, imu.accel])
    a = "time_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n" + "\n".join(
        ",".join(f"{v:.9g}" for v in r) for r in rows) + "\n"
    deg = np.column_stack([t * 1e6, np.degrees(imu.gyro), imu.accel / 9.80665])
    b = "# bench IMU\ntimestamp [us]\twx [deg/s]\twy [deg/s]\twz [deg/s]\tax [g]\tay [g]\taz [g]\n" \
        + "\n".join("\t".join(f"{v:.9g}" for v in r) for r in deg) + "\n"
    return [a.encode(), b.encode()]


def _mcap_seeds(imu, reader, scratch: Path) -> list[bytes]:
    """An imuflow recording (ImuBatch, GnssFix; small chunks, so several) and a ROS 2 MCAP
    bag (sensor_msgs/msg/Imu as CDR) of the same real samples."""
    from imuflow.io.export import export_ros2
    from imuflow.io.mcap_io import McapRecorder, ValueWriter
    from imuflow.io.readers import open_log

    own = scratch / "own.mcap"
    rec = McapRecorder(own, chunk_bytes=2048)
    vw = ValueWriter(rec, node="ulog")
    for i in range(0, len(imu), 25):
        vw.write("/ulog/imu", "imu", imu.take(slice(i, i + 25)))
    gnss = next(v for name, kind, v in reader.values(["gnss"]))
    vw.write("/ulog/gnss", "gnss", {k: (v[:5] if isinstance(v, np.ndarray) else v)
                                    for k, v in gnss.items()})
    rec.close()
    csv = scratch / "imu.csv"
    csv.write_bytes(_csv_seeds(imu.take(slice(0, 40)))[0])
    ros = scratch / "ros.mcap"
    export_ros2(open_log(csv), ros)
    return [own.read_bytes(), ros.read_bytes()]


def _codec_seeds(imu, reader) -> list[bytes]:
    from imuflow.msg import gnss as gnss_msg
    from imuflow.msg import imu as imu_msg
    from imuflow.msg.codec import SCHEMA_VERSION, Header, codec

    h = Header(schema_version=SCHEMA_VERSION, seq=7, node="fuzz")
    f, a = imu_msg.message_parts(imu.take(slice(0, 20)))
    out = [codec("ImuBatch").encode(h, f, a),
           codec("ImuBatch").encode_eos(h, "end of file", 3, 60)]
    gnss = next(v for name, kind, v in reader.values(["gnss"]))
    f, a = gnss_msg.message_parts({k: (v[:3] if isinstance(v, np.ndarray) else v)
                                   for k, v in gnss.items()})
    out.append(codec("GnssFix").encode(h, f, a))
    return out


def _absolute_pipeline(text: str) -> str:
    """A shipped pipeline with its relative paths made absolute (it is checked elsewhere)."""
    return (text.replace("../../shared/data", str(DATA))
            .replace("../recordings/", f"{REPO}/recordings/")
            .replace(" recordings/", f" {REPO}/recordings/")
            .replace('"recordings/', f'"{REPO}/recordings/'))


def _check_cli(argv):
    """``imuflow check ...`` as a user runs it: output swallowed, the exit status returned."""
    from imuflow.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            return main(argv)
        except SystemExit as e:       # argparse: a bad option is a usage message
            return e.code


YAML_TOKENS = (b"&a ", b"*a", b"<<: *a\n", b": ", b"- ", b"\n  ", b"[", b"]", b"{", b"}",
               b"!!python/object:os.system ", b"!!binary ", b".nan", b".inf", b"-.inf", b"1e400",
               b"~", b"null", b"true", b"'", b'"', b"\t", b"#", b"---\n", b"...\n", b"%YAML 1.1\n",
               b"? ", b"|\n", b">\n", b"\\x00", b"0x7fffffffffffffff", b"-1", b"1e30",
               b"service: ./x\n", b"service: os:system\n", b"params: {}\n", b"inputs: {}\n",
               b": [1]", b": {a: 1}", b": abc", b": .nan", b": 1e400", b": -1", b": []",
               b"\n    max_restarts: x", b"\n    backoff_s: [1]", b"\ndefaults: [1]",
               b"\n    params: [1]", b"\n    inputs: [x]")


def build_targets(names, work: Path) -> dict[str, Target]:
    """The targets named (all if None), their seeds built from the real files."""
    from imuflow.cli import UserError
    from imuflow.errors import UserInputError
    from imuflow.msg.codec import CodecError

    names = set(names or TARGETS)
    t: dict[str, Target] = {}
    tlog = DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
    if names & {"mavlink", "tlog"}:
        recs = [_tlog_records(tlog, 0, 25), _tlog_records(tlog, 5000, 25),
                _tlog_records(tlog, 14000, 30)]
    if "mavlink" in names:
        from imuflow.io.mavlink import MavlinkDecoder

        frames = [b"".join(_split_tlog(r)) for r in recs]

        def run_live(data):
            d = MavlinkDecoder()
            cut = len(data) // 3
            d.feed_bytes(data[:cut], 1_700_000_000_000_000_000)
            d.feed_bytes(data[cut:], 1_700_000_001_000_000_000)
            d.drain(final=True)

        t["mavlink"] = Target("mavlink", frames, run_live, (), (b"\xfd", b"\xfe", b"\xfd\x09\x00"),
                              lambda b: repair_mavlink_crcs(b, False),
                              "MavlinkDecoder.feed_bytes (live link bytes)")
    if "tlog" in names:
        s = _Scratch(".tlog")
        t["tlog"] = Target("tlog", recs, lambda d: _read_all(s.write(d)), (UserInputError,),
                           (b"\xfd", b"\xfe", b"\x00\x05\xf0"),
                           lambda b: repair_mavlink_crcs(b, True), "open_log(.tlog): read_tlog")
    if "dataflash" in names:
        s = _Scratch(".bin")
        raw = (DATA / "ardupilot" / "test.BIN").read_bytes()
        t["dataflash"] = Target("dataflash", [raw[:12000], raw[:4000] + raw[30000:36000]],
                                lambda d: _read_all(s.write(d)), (UserInputError,),
                                (b"\xa3\x95\x80", b"\xa3\x95", b"IMU\x00", b"QffffffIIfBB"),
                                None, "open_log(.bin): read_dataflash")
    need_imu = names & {"ulog", "mcap", "csv", "codec"}
    if need_imu:
        imu, ureader = _imu_from_ulog(200)
    if "ulog" in names:
        s = _Scratch(".ulg")
        raw = (DATA / "px4" / "sample_log_small.ulg").read_bytes()
        head = _ulog_definitions_end(raw)
        t["ulog"] = Target("ulog", [raw[:head + 6000], raw[:head + 20000]],
                           lambda d: _read_all(s.write(d)), (UserInputError,),
                           (b"ULog\x01\x12\x35", b"A", b"D", b"F", b"I", b"sensor_combined"),
                           None, "open_log(.ulg): read_ulog through pyulog")
    if "mcap" in names:
        s = _Scratch(".mcap")
        t["mcap"] = Target("mcap", _mcap_seeds(imu, ureader, Path(s.dir)),
                           lambda d: _read_all(s.write(d)), (UserInputError,),
                           (b"\x89MCAP0\r\n", b"\x06", b"\x05", b"\x0f", b"zstd", b"protobuf", b"cdr"),
                           None, "open_log(.mcap): iter_messages, codec, CDR")
    if "csv" in names:
        s = _Scratch(".csv")
        t["csv"] = Target("csv", _csv_seeds(imu.take(slice(0, 60))),
                          lambda d: _read_all(s.write(d)), (UserInputError,),
                          (b",", b"\t", b";", b"\n", b"#", b"nan", b"inf", b"1e308", b"-0", b" ",
                           b"[deg/s]", b"_ms", b"time", b"gyro_x"), None, "open_log(.csv): iter_csv")
    if "codec" in names:
        from imuflow.io.readers import IMUFLOW_KINDS, _imuflow_value
        from imuflow.msg.codec import MESSAGE_TYPES, codec

        schemas = sorted(MESSAGE_TYPES)

        def run_codec(data):
            # as a node decodes every message it receives, and the readers convert the kinds
            # they read (the msg/ adapters)
            for schema in schemas:
                try:
                    if schema in IMUFLOW_KINDS:
                        _imuflow_value(schema, data)
                    else:
                        codec(schema).decode(data)
                except CodecError:
                    pass

        t["codec"] = Target("codec", _codec_seeds(imu, ureader), run_codec, (CodecError,),
                            (b"\x0a", b"\x12", b"\x08", b"\xff\xff\xff\xff\x0f"), None,
                            "every schema's decode and its msg/ adapter")
    if names & {"yaml", "set"}:
        texts = [_absolute_pipeline(p.read_text()).encode()
                 for p in [REPO / "pipeline.yaml", *sorted((REPO / "pipelines").glob("*.yaml"))]]
    if "yaml" in names:
        s = _Scratch(".yaml")
        t["yaml"] = Target("yaml", texts, lambda d: _expect_status(_check_cli(["check", str(s.write(d))])),
                           (), YAML_TOKENS, None, "imuflow check FILE (graph.load, the checks)")
    if "set" in names:
        s = _Scratch(".yaml")
        s.write(texts[0])
        sets = [b"lpf.passband_hz=8.0", b"sim.seed=3", b"wden.level=5", b"wden.wavelet=db4",
                b"allan.prior=" + str(REPO / "recordings/paper-static/allan_model.json").encode(),
                b"lpf.attenuation_db=80", b"ins.gnss_gate=5", b"sim.scenario=paper"]

        def run_set(data):
            _expect_status(_check_cli(["check", str(s.path), "--set",
                                       data.decode("utf-8", "surrogateescape")]))

        t["set"] = Target("set", sets, run_set, (),
                          (b"=", b".", b"nan", b".inf", b"-.inf", b"[1, 2]", b"{a: 1}", b"&a",
                           b"*a", b"!!binary", b"1e400", b"\x00", b":"), None,
                          "imuflow check --set NODE.PARAM=VALUE")
    return t


class _BadStatus(Exception):
    pass


def _expect_status(code):
    """``imuflow`` returned: 0 (ok) or 2 (the user's mistake, printed) are clear outcomes."""
    if code not in (0, 2):
        raise _BadStatus(f"exit status {code!r}")


def _split_tlog(records: bytes) -> list[bytes]:
    out, pos = [], 0
    while pos + 10 <= len(records):
        mk = records[pos + 8]
        ln = records[pos + 9] + (12 + (13 if records[pos + 10] & 1 else 0) if mk == 0xFD else 8)
        out.append(records[pos + 8:pos + 8 + ln])
        pos += 8 + ln
    return out


def _ulog_definitions_end(raw: bytes) -> int:
    """Offset of the first data message ('A'/'D') of a ULog: the header and definitions end."""
    pos = 16
    while pos + 3 <= len(raw):
        size, kind = struct.unpack_from("<HB", raw, pos)
        if kind in (ord("A"), ord("D")):
            return pos
        pos += 3 + size
    return len(raw)


TARGETS = ("mavlink", "tlog", "dataflash", "ulog", "mcap", "csv", "codec", "yaml", "set")


# ---------------------------------------------------------------------- campaign
@dataclass
class Result:
    decoder: str
    inputs: int = 0
    crashes: int = 0
    hangs: int = 0
    seconds: float = 0.0
    slowest_s: float = 0.0          # CPU time of the slowest input
    slowest_wall_s: float = 0.0     # its wall-clock time (includes waiting for a core)
    peak_mb: float = 0.0
    distinct: dict = field(default_factory=dict)    # signature -> (count, message, saved file)

    def line(self) -> str:
        return (f"| {self.decoder} | {self.inputs} | {self.crashes} | {self.hangs} | "
                f"{self.seconds:.0f} s | {self.slowest_s:.2f} s | {self.peak_mb:.0f} MB |")



def _signature(e: BaseException) -> str:
    """Where an exception came from: its type and the deepest imuflow frame (else the last)."""
    tb = traceback.extract_tb(e.__traceback__)
    ours = [f for f in tb if "/imuflow/" in f.filename or "/services/" in f.filename]
    f = (ours or tb or [None])[-1]
    where = f"{Path(f.filename).name}:{f.lineno}" if f else "?"
    return f"{type(e).__name__} at {where}"


def _alarm(signum, frame):
    raise Hang()


def campaign(target: Target, inputs: int, seed: int = 1, hang_s: float = 1.0,
             timeout_s: float = 10.0, out: Path | None = None, progress: bool = False,
             max_seconds: float | None = None) -> Result:
    """Run ``inputs`` inputs (the seeds first, then mutants) through ``target``, or as many
    as fit in ``max_seconds``."""
    rng = np.random.default_rng(seed)
    res = Result(target.name)
    old = signal.signal(signal.SIGALRM, _alarm)
    with contextlib.redirect_stdout(io.StringIO()):   # warm up: imports, caches
        try:
            target.run(target.seeds[0])
        except Exception:  # noqa: BLE001 -- counted below, when the seed runs as an input
            pass
    t_start = time.perf_counter()
    try:
        for i in range(inputs):
            if max_seconds is not None and time.perf_counter() - t_start > max_seconds:
                break
            data = target.seeds[i] if i < len(target.seeds) else \
                mutate(rng, target.seeds, target.tokens, target.repair)
            t0, c0 = time.perf_counter(), time.process_time()
            signal.setitimer(signal.ITIMER_REAL, timeout_s)
            problem = None
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    target.run(data)
            except target.clear:
                pass
            except Hang:
                problem = "hang"
            except Exception as e:  # noqa: BLE001 -- anything else is what we look for
                problem = e
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            # the hang criterion is CPU time: on a shared machine the wall clock of an input
            # includes the time other processes held the cores (the alarm still bounds it)
            dt = time.process_time() - c0
            res.slowest_wall_s = max(res.slowest_wall_s, time.perf_counter() - t0)
            if problem == "hang" or (problem is None and dt > hang_s):
                # once more: a first use imports lazily (scipy can take seconds on a busy
                # machine); an input that is slow or stopped again is a hang
                problem = None if problem == "hang" else problem
                c0 = time.process_time()
                signal.setitimer(signal.ITIMER_REAL, timeout_s)
                try:
                    with contextlib.redirect_stdout(io.StringIO()):
                        target.run(data)
                except Hang:
                    problem = "hang"
                except BaseException:  # noqa: BLE001 -- the first run's outcome stands
                    pass
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                dt = min(dt, time.process_time() - c0)
            res.slowest_s = max(res.slowest_s, dt)
            if problem == "hang" or dt > hang_s:
                res.hangs += 1
                _keep(res, f"hang (past {timeout_s:g} s, twice)" if problem == "hang"
                      else f"slow (> {hang_s} s CPU, twice)",
                      f"{dt:.2f} s", data, out)
            elif problem is not None:
                res.crashes += 1
                _keep(res, _signature(problem), f"{type(problem).__name__}: {problem}"[:300],
                      data, out)
            res.inputs += 1
            if progress and res.inputs % 5000 == 0:
                print(f"  {target.name}: {res.inputs} inputs, {res.crashes} crashes, "
                      f"{res.hangs} hangs, {time.perf_counter() - t_start:.0f} s", flush=True)
    finally:
        signal.signal(signal.SIGALRM, old)
    res.seconds = time.perf_counter() - t_start
    res.peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return res


def _keep(res: Result, sig: str, message: str, data: bytes, out: Path | None) -> None:
    n, msg, saved = res.distinct.get(sig, (0, message, None))
    if saved is None and out is not None:
        out.mkdir(parents=True, exist_ok=True)
        saved = str(out / f"{res.decoder}-{len(res.distinct):03d}.bin")
        Path(saved).write_bytes(data)
    res.distinct[sig] = (n + 1, msg, saved)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--decoder", default="all", help=f"one of {', '.join(TARGETS)}, or all")
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--hang-s", type=float, default=1.0)
    ap.add_argument("--timeout-s", type=float, default=10.0)
    ap.add_argument("--max-mb", type=float, default=3000.0)
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "imuflow-fuzz")
    ap.add_argument("--json", type=Path, help="append each result as a JSON line here")
    ap.add_argument("--max-seconds", type=float, help="stop each decoder's run after this long")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        sys.exit(f"fuzz: the seed logs are not there ({DATA})")
    names = TARGETS if args.decoder == "all" else tuple(args.decoder.split(","))
    bad = [n for n in names if n not in TARGETS]
    if bad:
        sys.exit(f"fuzz: unknown decoder {', '.join(bad)}; accepted: {', '.join(TARGETS)}, all")
    if len(names) > 1:   # one process per decoder: its own peak memory, its own imports
        import subprocess

        rc = 0
        for n in names:
            rc |= subprocess.call([sys.executable, __file__, "--decoder", n, "--inputs",
                                   str(args.inputs), "--seed", str(args.seed), "--hang-s",
                                   str(args.hang_s), "--timeout-s", str(args.timeout_s),
                                   "--max-mb", str(args.max_mb), "--out", str(args.out)]
                                  + (["--json", str(args.json)] if args.json else [])
                                  + (["--max-seconds", str(args.max_seconds)]
                                     if args.max_seconds else []))
        return rc
    limit = int(args.max_mb * 2**20)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    work = Path(tempfile.mkdtemp(prefix="imuflow-fuzz-"))
    target = build_targets(names, work)[names[0]]
    print(f"{target.name}: {target.what}; {len(target.seeds)} seeds "
          f"({', '.join(str(len(s)) for s in target.seeds)} bytes)", flush=True)
    res = campaign(target, args.inputs, args.seed, args.hang_s, args.timeout_s, args.out,
                   progress=True, max_seconds=args.max_seconds)
    print("| decoder | inputs | crashes | hangs | time | slowest (CPU) | peak RSS |")
    print("|---|---|---|---|---|---|---|")
    print(res.line())
    for sig, (n, msg, saved) in sorted(res.distinct.items(), key=lambda kv: -kv[1][0]):
        print(f"  {n:6d} x {sig}: {msg} [{saved}]")
    if args.json:
        with open(args.json, "a") as f:
            f.write(json.dumps({"decoder": res.decoder, "inputs": res.inputs,
                                "crashes": res.crashes, "hangs": res.hangs,
                                "seconds": round(res.seconds, 1), "slowest_s": round(res.slowest_s, 3),
                                "slowest_wall_s": round(res.slowest_wall_s, 3),
                                "peak_mb": round(res.peak_mb), "distinct": res.distinct}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
