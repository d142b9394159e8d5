"""A short, seeded slice of the decoder fuzzing of ``benchmarks/fuzz.py`` (issue 17): every
decoder a byte from outside reaches, fed mutants of the real logs and of the shipped
pipelines, raises only its documented clear error and answers within the hang limit; and the
inputs the long runs found, each a regression test here.

The reference for "clear" is each decoder's documented error (``UserInputError`` with the
file and where, ``CodecError``, ``imuflow`` exit status 2 with a message); anything else is a
crash. The full runs (100,000 inputs per decoder) and their table: benchmarks/RESULTS.md.
"""

from __future__ import annotations

import importlib.util
import struct
import sys

import numpy as np
import pytest

from conftest import REPO, SHARED_DATA

_spec = importlib.util.spec_from_file_location("imuflow_fuzz", REPO / "benchmarks" / "fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
sys.modules["imuflow_fuzz"] = fuzz
_spec.loader.exec_module(fuzz)

needs_data = pytest.mark.skipif(not SHARED_DATA.is_dir(), reason=f"shared logs absent: "
                                f"{SHARED_DATA} (a fresh clone has no ../shared/data)")
SLICE = {"mavlink": 60, "tlog": 40, "dataflash": 40, "ulog": 15, "mcap": 60, "csv": 60,
         "codec": 200, "yaml": 15, "set": 15}


@pytest.fixture(scope="module")
def targets(tmp_path_factory):
    names = [n for n in fuzz.TARGETS if SHARED_DATA.is_dir() or n in ("yaml", "set")]
    return fuzz.build_targets(names, tmp_path_factory.mktemp("fuzz"))


@pytest.mark.parametrize("decoder", [pytest.param(n, marks=needs_data) if n not in ("yaml", "set")
                                     else n for n in fuzz.TARGETS])
def test_mutants_of_real_inputs_raise_only_the_documented_error(targets, decoder):
    res = fuzz.campaign(targets[decoder], SLICE[decoder], seed=17, hang_s=5.0, timeout_s=10.0)
    assert res.inputs == SLICE[decoder]
    assert res.crashes == 0 and res.hangs == 0, res.distinct


def test_the_mutator_is_seeded_and_repairs_mavlink_checksums():
    from imuflow.io.mavlink import MavlinkDecoder
    from imuflow.io.mavlink.dialect import mavlink2

    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytearray(mavlink2.MAVLink_scaled_imu2_message(1000, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0)
                      .pack(mav))
    frame[14] ^= 0xFF                                   # a payload byte: the CRC is now wrong
    dec = MavlinkDecoder()
    dec.feed_bytes(bytes(frame), 1)
    assert dec.counters["bad_crc"] == 1
    fixed = fuzz.repair_mavlink_crcs(bytearray(frame), timestamps=False)
    dec = MavlinkDecoder()
    assert dec.feed_bytes(bytes(fixed), 1) == 1 and dec.counters["bad_crc"] == 0
    a = fuzz.mutate(np.random.default_rng(3), [b"abcdefgh" * 8])
    assert a == fuzz.mutate(np.random.default_rng(3), [b"abcdefgh" * 8])


# ---------------------------------------------------------------------- regressions
ULOG = SHARED_DATA / "px4" / "sample_log_small.ulg"
BIN = SHARED_DATA / "ardupilot" / "test.BIN"


def _rename_field(raw: bytes, old: bytes, new: bytes) -> bytes:
    """The ULog with a field of its format definitions renamed (same length): what a damaged
    definition looks like to the reader."""
    assert len(old) == len(new) and old in raw
    return raw.replace(old, new)


@needs_data
@pytest.mark.parametrize("old, new, what, rest", [
    (b"ref_alt;", b"ref_xlt;", "reference: field 'ref_alt' is not in its topic's format", True),
    # pyulog itself reads no data after a topic without a timestamp: said, not a crash
    (b"sensor_combined:uint64_t timestamp;", b"sensor_combined:uint64_t timestxmp;",
     "sensor_combined[0]: no timestamp field", False),
])
def test_a_ulog_with_a_damaged_definition_loses_that_output_only(tmp_path, old, new, what, rest):
    # found by the ULog fuzzing: KeyError 'ref_alt' (ulog.py _navigation), KeyError
    # 'timestamp' (read_ulog's topic list)
    from imuflow.io.readers import open_log

    raw = ULOG.read_bytes()
    path = tmp_path / "damaged.ulg"
    path.write_bytes(_rename_field(raw, old, new))
    reader = open_log(path)
    names = {s.name for s in reader.streams()}
    assert any(what in w for w in reader.warnings), reader.warnings
    assert ("gnss" in names) == rest                     # the rest is read
    sum(1 for _ in reader.values())


@needs_data
def test_a_ulog_whose_definitions_pyulog_cannot_resynchronise_on_is_a_clear_error(tmp_path):
    # found by the ULog fuzzing: pyulog re-read the file for minutes (a hang); also an
    # OSError from seeking before the start
    from imuflow.errors import UserInputError
    from imuflow.io.ulog import read_ulog

    raw = bytearray(ULOG.read_bytes()[:70_000])
    raw[16:19] = struct.pack("<HB", 9000, 0x02)          # the first message: an unknown type
    path = tmp_path / "damaged.ulg"
    path.write_bytes(bytes(raw))
    import time

    t0 = time.perf_counter()
    try:
        read_ulog(str(path))
    except UserInputError as e:
        assert str(path) in str(e)
    assert time.perf_counter() - t0 < 30


@needs_data
def test_a_dataflash_format_without_its_fields_is_counted_not_a_crash(tmp_path):
    # found by the DataFlash fuzzing: KeyError 'Pitch' (dataflash.py _att) from an ATT
    # format whose column names were damaged
    from imuflow.io.readers import open_log

    raw = BIN.read_bytes()
    att = b"TimeUS,DesRoll,Roll,DesPitch,Pitch,"
    assert att in raw
    path = tmp_path / "damaged.bin"
    path.write_bytes(raw.replace(att, att.replace(b",Pitch,", b",Pxtch,"), 1))
    reader = open_log(path)
    kinds = {s.name: s.kind for s in reader.streams()}
    assert "ref_attitude" not in kinds and kinds.get("imu0") == "imu"
    assert reader.counters["bad_data"] > 0


@needs_data
def test_a_dataflash_type_defined_twice_keeps_its_first_definition(tmp_path):
    # a FMT message repeated with another length would misread every later message of
    # that type (and index past the buffer)
    from imuflow.io import mavlink as mv

    raw = BIN.read_bytes()
    i = raw.index(b"\xa3\x95\x80")
    fmt = bytearray(raw[i:i + 89])
    fmt[4] = 20                                           # the FMT-of-FMT says 20 bytes
    stats = {}
    whole = list(mv.iter_dataflash(BIN))
    path = tmp_path / "twice.bin"
    path.write_bytes(raw[:i] + bytes(fmt) + raw[i:])
    again = list(mv.iter_dataflash(path, stats=stats))
    assert stats["bad_formats"] == 1
    assert [n for n, _ in again] == [n for n, _ in whole]


def test_an_imubatch_lacking_a_column_is_a_codec_error():
    # found by the codec fuzzing: ValueError from reshape in ImuSamples (msg/imu.py)
    from imuflow.io.readers import _imuflow_value
    from imuflow.msg.codec import SCHEMA_VERSION, CodecError, Header, codec

    n = 20
    arrays = {"sensor_time_ns": np.arange(n, dtype=np.int64), "gyro_x": np.zeros(n),
              "gyro_z": np.zeros(n), "accel_x": np.zeros(n), "accel_y": np.zeros(n),
              "accel_z": np.zeros(n)}                     # gyro_y empty
    data = codec("ImuBatch").encode(Header(schema_version=SCHEMA_VERSION, seq=0, node="x"),
                                    {"sensor_id": "x"}, arrays)
    with pytest.raises(CodecError, match=r"lacks values in gyro_y \(0\)"):
        _imuflow_value("ImuBatch", data)


def test_csv_rows_whose_time_is_not_a_number_are_skipped_and_said(tmp_path):
    # found by the CSV fuzzing: NaN / 1e300 times were cast to int64 garbage times
    from imuflow.io.readers import open_log

    rows = [f"{k * 0.01:.2f},0.1,0.2,0.3,0,0,-9.81" for k in range(100)]
    rows[10] = "nan,0.1,0.2,0.3,0,0,-9.81"
    rows[20] = "1e300,0.1,0.2,0.3,0,0,-9.81"
    path = tmp_path / "imu.csv"
    path.write_text("t,gx,gy,gz,ax,ay,az\n" + "\n".join(rows) + "\n")
    reader = open_log(path)
    s = next(reader.imu())
    assert len(s) == 98 and np.all(np.diff(s.t_ns) > 0)
    assert any("2 row(s) in lines 2-101 skipped" in n for n in reader.notes)


@needs_data
def test_a_damaged_first_timestamp_costs_one_tlog_record_not_the_file(tmp_path):
    # issue 17 finding 11: one bad byte in the first timestamp lost all 23,894 messages
    from imuflow.io import mavlink as mv

    tlog = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
    raw = bytearray(tlog.read_bytes())
    raw[0] ^= 0x40                                        # the timestamp's top byte
    path = tmp_path / "bad.tlog"
    path.write_bytes(bytes(raw))
    stats = {}
    assert sum(1 for _ in mv.iter_tlog_frames(path, stats)) == 23_894 - 1
    assert 0 < stats["garbage_bytes"] < 100


@pytest.mark.parametrize("data, what", [
    (b"", "an empty file"),
    (b"not a log at all\n" * 40, "680 bytes with no MAVLink packet"),
])
def test_an_empty_or_garbage_tlog_is_a_clear_error(tmp_path, data, what):
    # issue 17 finding 11: such files ran "ok" with 0 samples
    from imuflow.errors import UserInputError
    from imuflow.io import mavlink as mv

    path = tmp_path / "x.tlog"
    path.write_bytes(data)
    with pytest.raises(UserInputError, match=f"{path}: not a MAVLink telemetry log: {what}"):
        list(mv.read_tlog(path))
    with pytest.raises(UserInputError, match="not an ArduPilot DataFlash log"):
        list(mv.read_dataflash(path))


@needs_data
def test_a_dataflash_column_typed_as_text_is_as_good_as_missing(tmp_path):
    # found by the DataFlash fuzzing: ValueError "could not convert string to float" from a
    # FMT whose AccX became 'n' (4 characters) instead of 'f'
    from imuflow.io.readers import open_log

    raw = BIN.read_bytes()
    fmt = b"IMU\x00QffffffIIfBBHH"
    assert fmt in raw
    path = tmp_path / "text.bin"
    path.write_bytes(raw.replace(fmt, b"IMU\x00QffffnfIIfBBHH", 1))
    reader = open_log(path)
    kinds = {s.name: s.kind for s in reader.streams()}
    assert "imu0" not in kinds and kinds.get("imu1") == "imu"   # IMU2 has its own format
    assert reader.counters["bad_data"] > 0


def test_a_dataflash_block_whose_rows_are_all_nan_yields_nothing():
    # found by the DataFlash fuzzing: ValueError from max() of no rows (dataflash.py _chunk)
    from imuflow.io import mavlink as mv

    dec = mv.MavlinkDecoder(autopilot="ardupilot")
    nan = np.full(3, np.nan)
    dec.feed_dataflash("IMU", {"TimeUS": np.array([1, 2, 3], np.uint64), "GyrX": nan,
                               "GyrY": nan, "GyrZ": nan, "AccX": nan, "AccY": nan, "AccZ": nan})
    assert dec.drain(final=True) == {} and dec.counters["nan"] == 3


def _retype_info(raw: bytes, key: bytes, new_key: bytes, new_value: bytes) -> bytes:
    """The ULog with its info message ``key`` (e.g. ``b"char[3] sys_name"``) rewritten as
    ``new_key`` with ``new_value``: an info field of another type, as damage makes it."""
    i = raw.index(bytes([len(key)]) + key) - 3            # u16 size, 'I', u8 key length
    assert raw[i + 2:i + 3] == b"I"
    (size,) = struct.unpack_from("<H", raw, i)
    body = bytes([len(new_key)]) + new_key + new_value
    return raw[:i] + struct.pack("<H", len(body)) + b"I" + body + raw[i + 3 + size:]


@needs_data
@pytest.mark.parametrize("key, new_key, new_value", [
    (b"uint32_t ver_sw_release", b"char[4] ver_sw_release", b"v1.x"),  # TypeError in pyulog
    (b"char[3] sys_name", b"int32_t sys_name", struct.pack("<i", 7)),    # TypeError str + int
])
def test_a_ulog_info_field_of_another_type_does_not_end_the_read(tmp_path, key, new_key, new_value):
    # found by the ULog fuzzing: TypeError in _system (the system's name and version)
    from imuflow.io.readers import open_log

    path = tmp_path / "info.ulg"
    path.write_bytes(_retype_info(ULOG.read_bytes(), key, new_key, new_value))
    reader = open_log(path)
    assert reader.log.system.startswith("PX4") and len(next(reader.imu())) > 0
