"""imuflow.io.mavlink.files: tlog framing, bounded-memory reading, missing files, batch joining.

References: pymavlink's encoder for the frames, and the whole-file read of the real SITL log.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mavlink_helpers import TLOG, Sender, needs_tlog, scaled_imu2, tlog_batches  # noqa: F401

from imuflow.io import mavlink as mv


@needs_tlog
def test_tlog_reading_in_small_chunks_equals_one_pass(tlog_batches):
    _, parts, whole = tlog_batches
    small = list(mv.read_tlog(TLOG, chunk_messages=997))
    assert len(small) > 10            # it yields as it goes (bounded memory)
    chunked = mv.concat_batches(small)
    assert chunked.keys() == whole.keys()
    for name in whole:
        for k in whole[name]:
            np.testing.assert_array_equal(chunked[name][k], whole[name][k], err_msg=f"{name}.{k}")


def test_tlog_frames_skip_and_count_garbage_between_records(tmp_path):
    snd = Sender()
    frames = [scaled_imu2(snd, 1000 + 10 * k) for k in range(20)]
    t0 = 1_700_000_000_000_000
    buf = bytearray()
    for k, fr in enumerate(frames):
        buf += struct.pack(">Q", t0 + 10_000 * k) + fr
        if k == 9:
            buf += bytes(range(1, 24))      # 23 bytes without a MAVLink start byte
    path = tmp_path / "x.tlog"
    path.write_bytes(bytes(buf))
    stats = {}
    got = list(mv.iter_tlog_frames(path, stats, chunk_bytes=64))   # records cross the chunks
    assert [fr for _, fr in got] == frames
    assert [t for t, _ in got] == [t0 + 10_000 * k for k in range(20)]
    assert stats["garbage_bytes"] == 23
    dec = mv.MavlinkDecoder()
    b = mv.concat_batches(mv.read_tlog(path, decoder=dec, chunk_messages=7))
    np.testing.assert_array_equal(b["imu1"]["arrival_ns"],
                                  [(t0 + 10_000 * k) * 1000 for k in range(20)])
    assert dec.counters["garbage_bytes"] == 23


def test_missing_files_are_user_errors_naming_the_file():
    with pytest.raises(FileNotFoundError, match="tlog file not found"):
        list(mv.read_tlog("/nonexistent/flight.tlog"))
    with pytest.raises(mv.MissingFileError, match="DataFlash file not found: /nonexistent/x.bin"):
        list(mv.read_dataflash("/nonexistent/x.bin"))


def test_concat_batches_joins_each_stream_in_order():
    a = {"imu0": {"t_ns": np.array([1, 2])}, "gnss0": {"t_ns": np.array([5])}}
    b = {"imu0": {"t_ns": np.array([3])}}
    out = mv.concat_batches([a, b])
    np.testing.assert_array_equal(out["imu0"]["t_ns"], [1, 2, 3])
    np.testing.assert_array_equal(out["gnss0"]["t_ns"], [5])
