"""One reader for every format (imuflow/io/readers.py): the real logs of ../shared/data and
files written here, against the packages that read them independently (pymavlink, pyulog,
rosbags, mcap-ros2-support); an absent stream is refused with the streams the file has."""

import numpy as np
import pytest

from conftest import REPO, SHARED_DATA
from imuflow.errors import UserInputError
from imuflow.io.readers import CsvOptions, detect_format, open_log

from bag_helpers import write_bag

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
BIN = SHARED_DATA / "ardupilot" / "test.BIN"
ULG = SHARED_DATA / "px4" / "sample_log_small.ulg"
FLIGHT = REPO / "recordings" / "paper-flight" / "topics.mcap"
ROS_MCAP = REPO / "recordings" / "paper-flight-ros2" / "imu_gnss_60s.mcap"


def shared(path):
    return pytest.mark.skipif(not path.is_file(), reason=f"shared log absent: {path} (a fresh "
                                                        "clone has no ../shared/data)")


def imu_of(reader, name=None):
    parts = list(reader.imu(name))
    return (np.concatenate([p.t_ns for p in parts]), np.concatenate([p.gyro for p in parts]),
            np.concatenate([p.accel for p in parts]))


@shared(TLOG)
def test_tlog_streams_match_pymavlink_counts():
    from pymavlink import mavutil

    counts = {}
    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    while (msg := m.recv_match()) is not None:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    m.close()
    r = open_log(TLOG)
    assert r.format == "tlog"
    t, g, a = imu_of(r, "imu0")
    assert len(t) == counts["RAW_IMU"] == 795
    s = {x.name: x for x in r.streams()}
    assert s["imu1"].source == "SCALED_IMU2" and s["imu1"].messages == counts["SCALED_IMU2"]
    assert abs(np.median(a[:, 2]) + 9.8) < 0.5            # FRD at rest: -g on z


@shared(TLOG)
def test_an_absent_stream_lists_the_streams_present():
    with pytest.raises(UserInputError) as e:
        imu_of(open_log(TLOG), "imu2")
    msg = str(e.value)
    assert msg.count(str(TLOG)) == 1 and "no stream 'imu2'" in msg
    assert "imu0 (imu: RAW_IMU, 795 messages)" in msg and "gnss0 (gnss: GPS_RAW_INT" in msg
    with pytest.raises(UserInputError, match="stream 'gnss0' is gnss, not imu"):
        imu_of(open_log(TLOG), "gnss0")


def test_a_tlog_without_imu_says_so(tmp_path):
    from mavlink_helpers import gps_only_tlog

    path = gps_only_tlog(tmp_path / "gps.tlog")
    with pytest.raises(UserInputError) as e:
        imu_of(open_log(path))
    assert "no IMU stream" in str(e.value) and "gnss0 (gnss: GPS_RAW_INT, 20 messages)" in str(e.value)


@shared(BIN)
def test_dataflash_imu_matches_pymavlink():
    from pymavlink import mavutil

    r = open_log(BIN)
    assert r.format == "dataflash"
    for stream, mtype in (("imu0", "IMU"), ("imu1", "IMU2")):
        m = mavutil.mavlink_connection(str(BIN))
        ref = []
        while (msg := m.recv_match(type=mtype)) is not None:
            ref.append((msg.TimeUS, msg.GyrX, msg.AccZ))
        ref = np.array(ref)
        t, g, a = imu_of(r, stream)
        np.testing.assert_array_equal(t, ref[:, 0].astype(np.int64) * 1000)
        np.testing.assert_allclose(g[:, 0], ref[:, 1], rtol=1e-6)
        np.testing.assert_allclose(a[:, 2], ref[:, 2], rtol=1e-6)


@shared(ULG)
def test_ulog_imu_matches_pyulog():
    from pyulog import ULog

    d = ULog(str(ULG), ["sensor_combined"]).get_dataset("sensor_combined").data
    r = open_log(ULG)
    assert r.format == "ulog" and r.resolve("sensor_combined") == "imu"
    _, g, _ = imu_of(r)
    assert len(g) == len(d["timestamp"])
    np.testing.assert_allclose(g[:, 0], d["gyro_rad[0]"], rtol=1e-6)
    with pytest.raises(UserInputError, match="no stream 'imu2'.*imu \\(imu: sensor_combined"):
        imu_of(r, "imu2")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_ros2_bag_folder_is_read_in_frd(tmp_path, storage):
    path, t, gyro_flu, accel_flu, fixes = write_bag(tmp_path / "bag", storage)
    r = open_log(path)
    assert r.format == "rosbag2" and r.default_stream("imu") == "/imu/data"
    tt, g, a = imu_of(r)
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_allclose(g, gyro_flu * [1, -1, -1])
    np.testing.assert_allclose(a, accel_flu * [1, -1, -1])
    gnss = [v for _, k, v in r.values(["/fix"])]
    assert gnss[0]["t_ns"].tolist() == fixes and np.allclose(gnss[0]["h_acc_m"], 2.0)


def test_mcap_recordings_imuflow_and_ros2():
    r = open_log(FLIGHT)
    assert r.format == "mcap" and r.default_stream("imu") == "imuflow/sim/sim/imu"
    assert {s.kind for s in r.streams()} == {"imu", "gnss", "nav"}
    assert len(imu_of(r)[0]) == 30001
    r = open_log(ROS_MCAP)
    t, _, a = imu_of(r)
    assert len(t) == 6001 and r.streams()[0].source == "sensor_msgs/msg/Imu"
    assert next(r.imu()).rate_hz == pytest.approx(100.0)


def test_csv_reads_through_the_same_interface(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("# a logger's export\ntime_ms,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n10,1,2,3,4,5,6\n")
    r = open_log(path, CsvOptions(gyro_unit="deg/s"))
    t, g, _ = imu_of(r)
    assert t.tolist() == [0, 10_000_000] and np.allclose(g[0], np.radians([1, 2, 3]))
    assert r.streams()[0].name == "imu" and r.estimate_samples() == 2


@pytest.mark.parametrize("name, content, expected", [
    ("x.mcap", b"hello", "not an MCAP file (bad magic bytes)"),
    ("x.ulg", b"hello", "not a PX4 ULog"),
    ("x.bin", b"hello", "not an ArduPilot DataFlash log"),
    ("x.doc", b"hello", "unknown format; accepted: MCAP"),
    ("x.tlog", b"", "empty file"),
])
def test_a_file_that_is_not_its_format_is_named(tmp_path, name, content, expected):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(UserInputError) as e:
        open_log(tmp_path / name)
    assert expected in str(e.value) and str(e.value).count(name) == 1


def test_formats_are_told_by_content_before_name(tmp_path):
    (tmp_path / "really_mcap.bin").write_bytes(FLIGHT.read_bytes()[:64])
    assert detect_format(tmp_path / "really_mcap.bin") == "mcap"
    (tmp_path / "folder").mkdir()
    with pytest.raises(UserInputError, match="a folder without metadata.yaml"):
        detect_format(tmp_path / "folder")
    with pytest.raises(UserInputError, match="no such file or folder"):
        detect_format(tmp_path / "nothing.mcap")
