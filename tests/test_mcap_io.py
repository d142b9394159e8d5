"""imuflow.io.mcap_io reading damaged files: each chunk's CRC is checked, a damaged chunk is
skipped and counted, the intact chunks after it are read, a cut file is reported (issue 17,
finding 11).

References: the MCAP specification (a chunk's ``uncompressed_crc`` is the CRC-32 of its
records), the samples as written, and the mcap library's own reader with CRC validation,
which refuses the same damaged file.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from imuflow.imu import ImuSamples
from imuflow.io.mcap_io import McapRecorder, ReadReport, ValueWriter, iter_messages
from imuflow.io.readers import open_log
from imuflow.msg import imu as imu_msg
from imuflow.msg.codec import codec

RATE = 100.0
BATCH = 20


def _samples(n: int = 2000) -> ImuSamples:
    k = np.arange(n)
    gyro = np.column_stack([np.sin(k / 7.0), np.cos(k / 11.0), k * 1e-4]) * 0.01
    accel = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, -9.80665)]) + gyro
    return ImuSamples((k * 10_000_000).astype(np.int64), gyro, accel, RATE, "test", "FRD")


def _record(path, samples) -> None:
    rec = McapRecorder(path, chunk_bytes=2048)          # small chunks: many of them
    vw = ValueWriter(rec, node="t")
    for i in range(0, len(samples), BATCH):
        vw.write("t/imu", "imu", samples.take(slice(i, i + BATCH)))
    rec.close()


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of each top-level Chunk record (opcode 0x06), by the spec's layout."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op = data[pos]
        (ln,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x06:
            out.append((pos, ln))
        if op == 0x0F:
            break
        pos += 9 + ln
    return out


def _gyro_by_time(path, report=None) -> dict[int, np.ndarray]:
    out = {}
    for _, schema, _, data, _, _ in iter_messages(path, report=report):
        m = codec(schema).decode(data)
        if len(m):
            s = imu_msg.samples_from_message(m)
            out.update(zip(s.t_ns.tolist(), s.gyro))
    return out


@pytest.fixture
def recording(tmp_path):
    samples = _samples()
    path = tmp_path / "rec.mcap"
    _record(path, samples)
    data = path.read_bytes()
    chunks = _chunks(data)
    assert len(chunks) >= 5
    return samples, path, data, chunks


def test_one_flipped_bit_costs_its_chunk_and_no_sample_changes(recording, tmp_path):
    samples, _, data, chunks = recording
    pos, ln = chunks[1]
    bad = bytearray(data)
    bad[pos + 9 + ln - 10] ^= 0x10                     # inside the chunk's compressed records
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(bad))
    from mcap.reader import make_reader                  # the library's CRC check agrees
    with open(path, "rb") as f, pytest.raises(Exception):
        for _ in make_reader(f, validate_crcs=True).iter_messages():
            pass
    report = ReadReport()
    got = _gyro_by_time(path, report)
    truth = dict(zip(samples.t_ns.tolist(), samples.gyro))
    assert report.damaged_chunks == 1 and not report.complete
    assert f"byte {pos}: damaged chunk" in report.error and "1 damaged chunk(s) skipped" in report.error
    assert 0 < len(truth) - len(got) < len(truth) / 4     # only that chunk's samples are gone
    for t, g in got.items():                              # and none read is changed
        np.testing.assert_array_equal(g, truth[t])
    assert max(got) == max(truth)                         # the chunks after it are read


def test_a_damaged_chunk_length_does_not_hide_the_intact_chunks_after_it(recording, tmp_path):
    samples, _, data, chunks = recording
    pos, _ = chunks[2]
    bad = bytearray(data)
    bad[pos + 1:pos + 9] = struct.pack("<Q", 7)          # its length now cuts it in the middle
    path = tmp_path / "length.mcap"
    path.write_bytes(bytes(bad))
    report = ReadReport()
    got = _gyro_by_time(path, report)
    later = [p for p, _ in chunks[3:]]
    assert not report.complete and report.skipped_bytes >= later[0] - pos
    assert f"to the next intact chunk at byte {later[0]}" in report.error
    assert max(got) == samples.t_ns[-1]


def test_a_crc_mismatch_with_intact_compression_is_caught(recording, tmp_path):
    # the stored CRC itself damaged: decompression works, the records are fine, the CRC is not
    _, _, data, chunks = recording
    pos, _ = chunks[0]
    bad = bytearray(data)
    crc_at = pos + 9 + 24
    (crc,) = struct.unpack_from("<I", data, crc_at)
    bad[crc_at:crc_at + 4] = struct.pack("<I", crc ^ 1)
    path = tmp_path / "crc.mcap"
    path.write_bytes(bytes(bad))
    report = ReadReport()
    list(iter_messages(path, report=report))
    assert report.damaged_chunks == 1 and f"stored {crc ^ 1:08x}" in report.error
    assert zlib.crc32(b"") == 0                           # (a CRC of 0 means "not computed")


def test_a_file_cut_at_a_chunk_boundary_is_reported_truncated(recording, tmp_path):
    _, _, data, chunks = recording
    pos, _ = chunks[3]
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:pos])                          # whole chunks, no data end, no footer
    report = ReadReport()
    list(iter_messages(path, report=report))
    assert report.truncated and not report.complete and "writer did not finish" in report.error


def test_allan_warns_on_a_truncated_recording(recording, tmp_path, capsys):
    from imuflow.cli import main

    _, _, data, chunks = recording
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:chunks[-1][0] + 100])          # inside the last chunk
    assert main(["allan", str(path), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "stopped after" in err and str(path) in err


def test_the_reader_and_the_replay_source_count_a_damaged_chunk(recording, tmp_path):
    from imuflow.stages import McapReplay, harness

    _, _, data, chunks = recording
    pos, ln = chunks[1]
    bad = bytearray(data)
    bad[pos + 9 + ln - 10] ^= 0x01
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(bad))
    reader = open_log(path)
    n = sum(len(v) for _, _, v in reader.values())
    assert n < 2000 and any("damaged chunk" in w for w in reader.warnings)
    run = harness.run_source(McapReplay, {"path": str(path), "speed": 0.0})
    assert run.report.counters["damaged_chunks"] == 1
    assert any("damaged chunk" in w.message for w in run.report.warnings)
