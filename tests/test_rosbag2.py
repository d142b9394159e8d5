"""ROS 2 bags (imuflow/io/rosbag2.py): bag folders and .db3 written by rosbags read back, and
what imuflow writes read by rosbags (metadata.yaml, QoS) and by mcap-ros2-support."""

import numpy as np
import pytest
import yaml

from imuflow.errors import UserInputError
from imuflow.io import ros2, ros2_out
from imuflow.io.rosbag2 import OFFERED_QOS, BagReader, BagWriter, is_bag

from bag_helpers import write_bag


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_folder_written_by_rosbags_is_read(tmp_path, storage):
    path, t, gyro, accel, fixes = write_bag(tmp_path / "bag", storage)
    assert is_bag(path)
    with BagReader(path) as bag:
        assert bag.topics == {"/imu/data": ("sensor_msgs/msg/Imu", len(t)),
                              "/fix": ("sensor_msgs/msg/NavSatFix", len(fixes))}
        got = [(topic, stamp) for topic, typ, data, stamp in bag.messages(["/imu/data"])]
        assert [s for _, s in got] == t.tolist()
        topic, typ, data, _ = next(bag.messages(["/imu/data"]))
        ts, g, a = ros2.imu_sample(bag.decode(data, typ))
        assert ts == t[0] and np.allclose(g, gyro[0] * [1, -1, -1])


def test_a_lone_db3_is_a_bag(tmp_path):
    path, t, _, _, _ = write_bag(tmp_path / "bag", "sqlite3")
    db3 = next(path.glob("*.db3"))
    lone = tmp_path / "lone.db3"
    lone.write_bytes(db3.read_bytes())
    assert is_bag(lone)
    with BagReader(lone) as bag:
        assert bag.topics["/imu/data"][1] == len(t)


def test_a_folder_without_a_readable_bag_is_refused(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "metadata.yaml").write_text("not: a bag\n")
    with pytest.raises(UserInputError, match="not a readable ROS 2 bag"):
        BagReader(tmp_path / "b")


def _write_some(out):
    w = BagWriter(out)
    t = np.array([1_000_000_000, 1_005_000_000])
    w.write("/imu", ros2.IMU_TYPE, ros2_out.imu_cdr(t, np.zeros((2, 3)), np.ones((2, 3))), t)
    w.write("/fix", ros2.NAVSATFIX_TYPE, ros2_out.navsat_cdr(t[:1], [40.0], [120.0], [5.0]), t[:1])
    return w, t


def test_written_folder_is_what_rosbags_and_mcap_ros2_read(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2.metadata import parse_qos

    w, t = _write_some(tmp_path / "out")
    assert w.close() == tmp_path / "out" and not (tmp_path / "out.part").exists()
    meta = yaml.safe_load((tmp_path / "out" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 5 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 3 and meta["starting_time"]["nanoseconds_since_epoch"] == t[0]
    assert meta["duration"]["nanoseconds"] == t[1] - t[0]
    with AnyReader([tmp_path / "out"]) as r:
        assert {c.topic: c.msgcount for c in r.connections} == {"/imu": 2, "/fix": 1}
        for c in r.connections:
            assert c.ext.offered_qos_profiles == parse_qos(OFFERED_QOS)
        msgs = [r.deserialize(d, c.msgtype) for c, _, d in r.messages()]
        assert msgs[0].linear_acceleration.z == -1.0           # FRD 1 -> FLU -1
    with open(tmp_path / "out" / "out_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        chans = reader.get_summary().channels.values()
        assert all(c.metadata["offered_qos_profiles"] == OFFERED_QOS for c in chans)
        assert all(s.encoding == "ros2msg" for s in reader.get_summary().schemas.values())
        fix = [m for s, _, _, m in reader.iter_decoded_messages() if s.name == ros2.NAVSATFIX_TYPE]
        assert [f.latitude for f in fix] == [40.0]


def test_an_aborted_bag_leaves_nothing_and_a_folder_is_not_overwritten(tmp_path):
    w, _ = _write_some(tmp_path / "out")
    w.abort()
    assert list(tmp_path.iterdir()) == []
    w, _ = _write_some(tmp_path / "one.mcap")
    w.abort()
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "taken").mkdir()
    with pytest.raises(UserInputError, match="exists; a ROS 2 bag folder is written new"):
        BagWriter(tmp_path / "taken")
