"""Codecs derived from the schemas: round trips against the protobuf library itself."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imuflow.msg.codec import MESSAGE_TYPES, SCHEMA_VERSION, CodecError, Header, codec
from imuflow.msg.imu import imu_arrays
from imuflow.v1 import gnss_pb2, imu_pb2, nav_pb2

floats = st.floats(allow_nan=False, width=64)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 300), seed=st.integers(0, 2**32 - 1), seq=st.integers(0, 2**64 - 1))
def test_imu_round_trip_matches_protobuf_library(n, seed, seq):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(1, 10**7, n)).astype(np.int64)
    gyro, accel = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    temp = rng.normal(20, 5, n).astype(np.float32)
    h = Header(schema_version=SCHEMA_VERSION, seq=seq, node="sim", incarnation=2)
    data = codec("ImuBatch").encode(h, {"sensor_id": "s1", "nominal_rate_hz": 100.0},
                                    imu_arrays(t, gyro, accel, temperature_c=temp))
    # the independent reference: the protobuf library parses our bytes
    ref = imu_pb2.ImuBatch.FromString(data)
    assert ref.header.seq == seq and ref.sensor_id == "s1" and ref.nominal_rate_hz == 100.0
    assert list(ref.sensor_time_ns) == t.tolist()
    assert list(ref.gyro_y) == gyro[:, 1].tolist()
    assert np.array_equal(np.array(ref.temperature_c, dtype=np.float32), temp)
    # and we parse the protobuf library's own serialisation
    msg = codec("ImuBatch").decode(ref.SerializeToString())
    assert np.array_equal(msg["sensor_time_ns"], t)
    assert np.array_equal(msg.stack("accel_x", "accel_y", "accel_z"), accel)
    assert msg.header.incarnation == 2 and len(msg) == n


@settings(max_examples=40, deadline=None)
@given(lat=arrays(np.float64, st.integers(0, 5), elements=floats), fix=st.integers(-3, 7))
def test_gnss_round_trip(lat, fix):
    n = lat.size
    ref = gnss_pb2.GnssFix(sensor_id="gps", lat_deg=lat, lon_deg=lat, alt_m=lat,
                           fix_type=[fix] * n, num_sats=[12] * n, sensor_time_ns=range(n))
    ref.header.seq = 3
    msg = codec("GnssFix").decode(ref.SerializeToString())
    assert np.array_equal(msg["lat_deg"], lat) and msg["fix_type"].tolist() == [fix] * n
    again = codec("GnssFix").encode(msg.header, {"sensor_id": "gps"}, msg.arrays)
    assert gnss_pb2.GnssFix.FromString(again) == ref


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 3000), seed=st.integers(0, 2**32 - 1))
def test_a_message_passed_on_is_the_received_one_with_the_new_header(n, seed):
    # what a pass-through stage sends (the received bytes, header replaced) parsed by the
    # protobuf library equals the received message parsed by it, the header aside
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(1, 10**7, n)).astype(np.int64)
    c = codec("ImuBatch")
    received = c.encode(Header(schema_version=SCHEMA_VERSION, seq=9, node="lpf", incarnation=1),
                        {"sensor_id": "s1", "nominal_rate_hz": 1000.0, "frame": "FRD"},
                        imu_arrays(t, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
                                   arrival_time_ns=t + 5))
    new = Header(schema_version=SCHEMA_VERSION, seq=2**40, node="wden", incarnation=3)
    sent = c.with_header(c.decode(received), new)
    ref_in, ref_out = imu_pb2.ImuBatch.FromString(received), imu_pb2.ImuBatch.FromString(sent)
    assert ref_out.header == new
    ref_in.ClearField("header")
    ref_out.ClearField("header")
    assert ref_out == ref_in


def test_a_message_whose_arrays_were_replaced_is_not_passed_on_by_splicing():
    # the MCAP replay restamps arrival_time_ns (msg.arrays = dict(msg.arrays, ...)): the
    # received bytes are stale, the forward must encode what the message holds now
    c = codec("ImuBatch")
    t = np.arange(5, dtype=np.int64)
    raw = c.encode(Header(seq=1), {}, imu_arrays(t, np.zeros((5, 3)), np.zeros((5, 3)),
                                                 arrival_time_ns=t))
    msg = c.decode(raw)
    assert c.with_header(msg, Header(seq=2)) is not None
    msg.arrays = dict(msg.arrays, arrival_time_ns=t + 100)
    assert c.with_header(msg, Header(seq=2)) is None
    msg = c.decode(raw)
    msg.arrays["gyro_x"] = np.ones(5)
    assert c.with_header(msg, Header(seq=2)) is None


def test_a_message_with_two_headers_is_not_passed_on_by_splicing():
    # protobuf merges repeated message fields: the bytes cannot be spliced, the stage encodes
    c = codec("ImuBatch")
    one = c.encode(Header(seq=1, node="a"))
    two = one + c.encode(Header(incarnation=4))
    msg = c.decode(two)
    assert msg.header.seq == 1 and msg.header.incarnation == 4
    assert c.with_header(msg, Header(seq=2)) is None
    assert c.with_header(c.decode(one), Header(seq=2)) is not None


def test_every_schema_round_trips_an_empty_and_an_eos_message():
    for name, cls in MESSAGE_TYPES.items():
        c = codec(name)
        h = Header(schema_version=SCHEMA_VERSION, seq=7, node="x")
        assert cls.FromString(c.encode(h)).header.seq == 7
        eos = c.decode(c.encode_eos(h, "finished", 7, 700))
        assert eos.is_eos and eos.header.eos.samples == 700


def test_unpacked_array_fields_are_accepted():
    # a foreign producer may write repeated fields unpacked: the wire format allows it
    from google.protobuf.internal import encoder  # noqa: F401  (protobuf present)
    one = (6 << 3 | 1).to_bytes(1, "little") + np.float64(1.5).tobytes()
    two = (6 << 3 | 1).to_bytes(1, "little") + np.float64(-2.0).tobytes()
    msg = codec("ImuBatch").decode(one + two)
    assert msg["gyro_x"].tolist() == [1.5, -2.0]


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.sampled_from(sorted(MESSAGE_TYPES)))
def test_random_bytes_give_a_codec_error_or_a_message_never_a_crash(data, schema):
    try:
        codec(schema).decode(data)
    except CodecError as e:
        assert schema in str(e)


def test_truncated_message_is_a_codec_error():
    n = 100
    data = codec("ImuBatch").encode(Header(seq=1), None, imu_arrays(
        np.arange(n), np.ones((n, 3)), np.ones((n, 3))))
    for cut in (len(data) - 1, len(data) - 400, 30):
        with pytest.raises(CodecError, match="ImuBatch"):
            codec("ImuBatch").decode(data[:cut])


def test_inconsistent_array_lengths_are_rejected():
    ref = imu_pb2.ImuBatch(sensor_time_ns=[1, 2, 3], gyro_x=[1.0, 2.0])
    with pytest.raises(CodecError, match="same length"):
        codec("ImuBatch").decode(ref.SerializeToString())


def test_nav_std_holds_15_values_per_sample():
    ref = nav_pb2.NavState(sensor_time_ns=[1, 2], std=np.arange(30.0))
    assert codec("NavState").decode(ref.SerializeToString())["std"].reshape(2, 15)[1, 0] == 15.0
    bad = nav_pb2.NavState(sensor_time_ns=[1, 2], std=np.arange(15.0))
    with pytest.raises(CodecError):
        codec("NavState").decode(bad.SerializeToString())


def test_generated_modules_match_the_schemas(tmp_path):
    """Regenerating the protobuf modules from schemas/ changes nothing (no stale codecs)."""
    import filecmp
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("grpc_tools")
    repo = Path(__file__).resolve().parents[1]
    protos = sorted(str(p.relative_to(repo / "schemas")) for p in (repo / "schemas").rglob("*.proto"))
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", "-I", "schemas",
                    f"--python_out={tmp_path}", f"--pyi_out={tmp_path}", *protos],
                   cwd=repo, check=True)
    for generated in (tmp_path / "imuflow" / "v1").iterdir():
        committed = repo / "imuflow" / "v1" / generated.name
        assert committed.exists(), f"{committed} missing: run make schemas"
        assert filecmp.cmp(generated, committed, shallow=False), f"{committed} is stale: run make schemas"
