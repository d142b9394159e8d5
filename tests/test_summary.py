"""What a file holds (imuflow/io/summary.py): counts, rate and spread, span and gaps against
numbers computed here from the samples written."""

import numpy as np
import pytest

from conftest import SHARED_DATA
from imuflow.io.readers import open_log
from imuflow.io.summary import summarise

from bag_helpers import write_bag

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"


def test_counts_rate_span_and_a_gap_of_a_csv(tmp_path):
    t = np.concatenate([np.arange(1000), 1500 + np.arange(1000)]) * 5_000_000     # 200 Hz, one gap
    t[700] += 1_000_000                                                            # jitter
    rows = np.column_stack([t, np.zeros((2000, 6))])
    path = tmp_path / "x.csv"
    np.savetxt(path, rows, delimiter=",", header="t_ns,gx,gy,gz,ax,ay,az", comments="", fmt="%d")
    s = summarise(open_log(path))
    (imu,) = s.streams
    assert imu.samples == imu.messages == 2000
    assert imu.rate_hz == pytest.approx(200.0)
    rates = 1e9 / np.diff(t)
    assert imu.rate_p5_hz == pytest.approx(np.percentile(rates, 5))
    assert imu.rate_p95_hz == pytest.approx(np.percentile(rates, 95))
    assert imu.gaps == 1 and imu.longest_gap_s == pytest.approx(501 * 0.005)
    assert imu.duration_s == pytest.approx((t[-1] - t[0]) / 1e9)
    assert "gyro rad/s" in imu.units and "gx" in s.text()


def test_a_bag_folder_lists_messages_and_samples_per_topic(tmp_path):
    path, t, _, _, fixes = write_bag(tmp_path / "bag")
    s = summarise(open_log(path))
    by = {x.stream.name: x for x in s.streams}
    assert by["/imu/data"].messages == by["/imu/data"].samples == len(t)
    assert by["/fix"].samples == len(fixes) and by["/fix"].rate_hz == pytest.approx(1.0)
    assert s.format == "rosbag2" and s.to_dict()["streams"][0]["name"] in by


@pytest.mark.skipif(not TLOG.is_file(), reason=f"shared SITL log absent: {TLOG}")
def test_the_sitl_tlog_imu_at_telemetry_rate_with_its_gaps():
    s = summarise(open_log(TLOG))
    imu0 = next(x for x in s.streams if x.stream.name == "imu0")
    assert imu0.samples == 795 and 3.5 < imu0.rate_hz < 4.5        # data README: ~3.8 Hz
    assert imu0.gaps > 0 and imu0.longest_gap_s > 1.0               # a radio's bursts
    assert "mG, mrad/s" in imu0.units
