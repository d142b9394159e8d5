"""imuflow.io.mavlink.dataflash: ArduPilot DataFlash columns into IMU, GNSS and attitude streams.

References: pymavlink's own DataFlash reader (DFReader) on logs written here from the format
specification (FMT messages, then messages laid out by them) and on the real ArduPlane log of
../shared/data; scipy's rotations for the attitude quaternions.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from imuflow.io import mavlink as mv  # noqa: E402

_ST = {"Q": "Q", "B": "B", "b": "b", "f": "f", "I": "I", "H": "H", "h": "h", "i": "i",
       "c": "h", "C": "H", "L": "i", "e": "i", "n": "4s", "N": "16s", "Z": "64s"}


class DataflashWriter:
    """A minimal ArduPilot DataFlash writer (FMT then messages), written from the format spec."""

    def __init__(self):
        self.buf = bytearray()
        self.fmts = {}
        self._fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def _fmt(self, tid, name, fmt, cols):
        st = "<" + "".join(_ST[c] for c in fmt)
        self.fmts[name] = (tid, st)
        self.buf += b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", tid, 3 + struct.calcsize(st),
                                                  name.encode(), fmt.encode(), cols.encode())

    def define(self, tid, name, fmt, cols):
        self._fmt(tid, name, fmt, cols)

    def write(self, name, *values):
        tid, st = self.fmts[name]
        self.buf += b"\xa3\x95" + bytes([tid]) + struct.pack(st, *values)

    def garbage(self, n):
        self.buf += bytes((7 * k + 1) % 0xA0 for k in range(n))


def _write_new_style_log(path: Path, n=200):
    w = DataflashWriter()
    w.define(130, "IMU", "QBffffffIIfBBHH",
             "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz")
    w.define(131, "GPS", "QBBIHBcLLeffffB",
             "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U")
    w.define(132, "GPA", "QBCCCCfBIHfB", "TimeUS,I,VDop,HAcc,VAcc,SAcc,YAcc,VV,SMS,Delta,Und,cn0")
    w.define(133, "ATT", "QccccCCCCB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw,AEKF")
    w.define(134, "PARM", "QNff", "TimeUS,Name,Value,Default")
    rng = np.random.default_rng(3)
    w.write("PARM", 1000, b"INS_ACCEL_FILTER", 20.0, 20.0)
    for k in range(n):
        t = 5_000_000 + 2500 * k
        for inst in (0, 1):
            g = rng.normal(0, 0.01, 3)
            a = rng.normal([0, 0, -9.8], 0.05)
            if k == 50 and inst == 0:
                a[0] = 16 * 9.80665            # at full scale: clipped
            w.write("IMU", t, inst, *g, *a, 0, 0, 40.0 + inst, 1, 1, 400, 400)
        if k % 40 == 0:
            status = 1 if k == 0 else 3
            w.write("GPS", t, 0, status, 123456, 2300, 14, 121, -353632620 + k, 1491652370,
                    58409, 12.5, 90.0, -0.5, 0.0, 1)
            w.write("GPA", t, 0, 180, 150, 300, 40, 0.0, 1, 200, 0, 0.0, 0)
        if k % 20 == 0:
            w.write("ATT", t, 0, 1000 + k, 0, -500, 0, 9000, 0, 0, 0)
        if k == 100:
            w.garbage(37)
    path.write_bytes(bytes(w.buf))


def _dfreader(path: Path):
    m = mavutil.mavlink_connection(str(path))
    out = {}
    try:
        while True:
            msg = m.recv_match(type=["IMU", "IMU2", "IMU3", "GPS", "GPA", "ATT"])
            if msg is None:
                break
            out.setdefault(msg.get_type(), []).append(msg.to_dict())
    finally:
        m.close()
    return out


def test_dataflash_matches_pymavlink_dfreader(tmp_path):
    path = tmp_path / "new.bin"
    _write_new_style_log(path)
    ref = _dfreader(path)
    dec = mv.MavlinkDecoder(reorder_window_s=0.0, autopilot="ardupilot")
    parts = list(mv.read_dataflash(path, decoder=dec, chunk_bytes=4096))
    assert len(parts) > 5                    # read and emitted chunk by chunk
    b = mv.concat_batches(parts)
    for inst in (0, 1):
        rows = [r for r in ref["IMU"] if r["I"] == inst]
        imu = b[f"imu{inst}"]
        assert len(imu["t_ns"]) == len(rows) == 200
        np.testing.assert_array_equal(imu["t_ns"], [r["TimeUS"] * 1000 for r in rows])
        np.testing.assert_array_equal(imu["gyro"], [[r["GyrX"], r["GyrY"], r["GyrZ"]] for r in rows])
        np.testing.assert_array_equal(imu["accel"], [[r["AccX"], r["AccY"], r["AccZ"]] for r in rows])
        np.testing.assert_array_equal(imu["temperature_c"], [r["T"] for r in rows])
    assert b["imu0"]["flags"][50] & mv.FLAG_CLIPPED_ACCEL and dec.counters["clipped"] == 1
    gps, gpa = ref["GPS"], ref["GPA"]
    g = b["gnss0"]
    assert len(g["t_ns"]) == len(gps) == 5
    assert np.isnan(g["lat_deg"][0]) and g["flags"][0] & mv.FLAG_NO_FIX    # status 1: no fix
    np.testing.assert_array_equal(g["lat_deg"][1:], [r["Lat"] for r in gps[1:]])
    np.testing.assert_array_equal(g["alt_m"][1:], [r["Alt"] for r in gps[1:]])
    np.testing.assert_array_equal(g["h_acc_m"], [r["HAcc"] for r in gpa])
    np.testing.assert_array_equal(g["s_acc_mps"], [r["SAcc"] for r in gpa])
    np.testing.assert_allclose(g["vel_ned"], [[0.0, 12.5, -0.5]] * 5, atol=1e-12)
    att = b["ref_attitude"]
    np.testing.assert_allclose(att["euler"], [[np.radians(r["Roll"]), np.radians(r["Pitch"]),
                                               np.radians(r["Yaw"])] for r in ref["ATT"]], rtol=1e-12)
    assert dec.counters["garbage_bytes"] == 37
    assert dec.streams["imu1"].sensor_id == "dataflash:IMU[1]"


def test_dataflash_old_style_instance_names(tmp_path):
    w = DataflashWriter()
    for tid, name in ((140, "IMU"), (141, "IMU2"), (142, "IMU3")):
        w.define(tid, name, "QffffffIIf", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,ErrG,ErrA,Temp")
    for k in range(30):
        for j, name in enumerate(("IMU", "IMU2", "IMU3")):
            w.write(name, 1_000_000 + 20_000 * k, 0.01 * j, 0, 0, 0, 0, -9.8, 0, 0, 30.0)
    path = tmp_path / "old.bin"
    path.write_bytes(bytes(w.buf))
    ref = _dfreader(path)
    b = mv.concat_batches(mv.read_dataflash(path))
    for j, name in enumerate(("IMU", "IMU2", "IMU3")):
        assert len(b[f"imu{j}"]["t_ns"]) == len(ref[name]) == 30
        np.testing.assert_allclose(b[f"imu{j}"]["gyro"][:, 0], [r["GyrX"] for r in ref[name]])
        np.testing.assert_array_equal(b[f"imu{j}"]["temperature_c"], [r["Temp"] for r in ref[name]])


BIN = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ardupilot" / "test.BIN"


@pytest.mark.skipif(not BIN.is_file(), reason=f"shared DataFlash log absent: {BIN} "
                    "(a fresh clone has no ../shared/data)")
def test_real_log_imu_and_attitude_equal_dfreader_with_scipy_quaternions():
    m = mavutil.mavlink_connection(str(BIN))
    ref = {}
    try:
        while (msg := m.recv_match(type=["IMU", "ATT"])) is not None:
            ref.setdefault(msg.get_type(), []).append(msg.to_dict())
    finally:
        m.close()
    b = mv.concat_batches(mv.read_dataflash(BIN))
    imu = [r for r in ref["IMU"] if r.get("I", 0) == 0]
    np.testing.assert_array_equal(b["imu0"]["t_ns"], [r["TimeUS"] * 1000 for r in imu])
    np.testing.assert_array_equal(b["imu0"]["accel"], [[r["AccX"], r["AccY"], r["AccZ"]] for r in imu])
    att = b["ref_attitude"]
    e = np.radians([[r["Roll"], r["Pitch"], r["Yaw"]] for r in ref["ATT"]])
    np.testing.assert_allclose(att["euler"], e, rtol=1e-12)
    q = Rotation.from_euler("ZYX", e[:, ::-1]).as_quat(canonical=False, scalar_first=True)
    np.testing.assert_allclose(att["quat"], q, atol=1e-15)


@pytest.mark.skipif(not BIN.is_file(), reason=f"shared DataFlash log absent: {BIN} "
                    "(a fresh clone has no ../shared/data)")
def test_real_log_magnetometer_equals_dfreader_in_tesla():
    m = mavutil.mavlink_connection(str(BIN))
    try:
        ref = []
        while (msg := m.recv_match(type="MAG")) is not None:
            ref.append(msg.to_dict())
    finally:
        m.close()
    b = mv.concat_batches(mv.read_dataflash(BIN))
    np.testing.assert_array_equal(b["mag0"]["t_ns"], [r["TimeUS"] * 1000 for r in ref])
    # MagX.. in milligauss (no FMTU in this log): 1 mG = 1e-7 T
    np.testing.assert_allclose(b["mag0"]["field"],
                               [[r["MagX"] * 1e-7, r["MagY"] * 1e-7, r["MagZ"] * 1e-7] for r in ref])
    strength = np.linalg.norm(b["mag0"]["field"], axis=1)
    assert np.all((strength > 50e-6) & (strength < 65e-6))     # Canberra: 58 uT (WMM)


@pytest.mark.skipif(not BIN.is_file(), reason=f"shared DataFlash log absent: {BIN} "
                    "(a fresh clone has no ../shared/data)")
def test_real_log_through_the_fusion_says_it_is_too_short_to_align(pipeline_run):
    """1 s of log: 0.85 s of IMU before the last fix, the levelling window needs 0.9 s."""
    run = pipeline_run({"name": "df", "rerun": {"enabled": False}, "nodes": [
        {"id": "mav", "service": "source_mavlink", "params": {"url": str(BIN)}},
        {"id": "ins", "service": "gnss_fusion",
         "inputs": {"imu": "mav/imu", "gnss": "mav/gnss", "mag": "mav/mag"}}]})
    with run:
        code, out = run.wait(timeout=300)
    assert code == 0, out
    ins = run.summary()["nodes"]["ins"]
    summary = ins["info"]["summary"]
    assert summary.startswith("not aligned: too short to align: needs 0.90 s of IMU"), summary
    assert "no navigation output" in summary and "IMU samples fused" not in summary
    assert ins["counters"]["aligned"] == 0 and ins["counters"]["ekf_fixes_received"] == 5
    assert "mean sea level" in ins["info"]["alt_datum"]   # DataFlash GPS Alt is MSL
