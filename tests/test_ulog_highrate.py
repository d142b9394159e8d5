"""The ULog reader's high-rate topics (imuflow/io/ulog.py): the sensor FIFO
(sensor_gyro_fifo + sensor_accel_fifo) sample by sample at its own rate and esc_status as
rotor speed, on a log written here by pyulog with known samples (no shared log has these
topics: their sensor_gyro / sensor_accel are logged at 1 Hz and there is no FIFO or
esc_status), and ``imu_topic: fastest`` on the shared logs, which chooses sensor_combined."""

import numpy as np
import pytest

from conftest import SHARED_DATA
from imuflow.io.ulog import read_ulog
from imuflow.msg.flags import SampleFlag
from imuflow.stages import harness
from imuflow.stages.source_ulog import UlogSource
from ulog_helpers import highrate_log

PX4 = SHARED_DATA / "px4"
SMALL = PX4 / "sample_log_small.ulg"
SITL = PX4 / "sample_logging_tagged_and_default_params.ulg"
pytestmark = pytest.mark.skipif(not SMALL.exists(), reason=f"the shared PX4 logs are not in {PX4}")


@pytest.fixture(scope="module")
def fifo_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("ulog") / "highrate.ulg"
    truth = highrate_log(SMALL, path, clip_at=500)
    return path, truth


def test_the_fifo_is_read_sample_by_sample_at_its_rate_when_fastest_is_asked(fifo_log):
    path, truth = fifo_log
    r = read_ulog(str(path), "fastest")
    imu = r.imu["imu"]
    assert r.source_of["imu"] == "sensor_accel_fifo[0]+sensor_gyro_fifo[0]"
    assert imu.rate_hz == pytest.approx(2000.0)
    # sample i of a message at timestamp_sample - (samples - 1 - i) dt, x[i] * scale
    np.testing.assert_array_equal(imu.t_ns, truth["gyro_t_ns"])
    np.testing.assert_allclose(imu.gyro, truth["gyro"] / 2e-5 * np.float32(2e-5), rtol=1e-12)
    # the accelerometer (1 kHz) interpolated linearly to the gyro's times
    acc = truth["accel"] / 1e-3 * np.float32(1e-3)
    ref = np.column_stack([np.interp(imu.t_ns, truth["accel_t_ns"], acc[:, k]) for k in range(3)])
    inside = (imu.t_ns >= truth["accel_t_ns"][0]) & (imu.t_ns <= truth["accel_t_ns"][-1])
    np.testing.assert_allclose(imu.accel[inside], ref[inside], rtol=1e-12, atol=1e-12)
    assert np.isnan(imu.accel[~inside]).all()
    assert r.rates_hz["sensor_gyro_fifo+sensor_accel_fifo"] == pytest.approx(2000.0)
    assert r.rates_hz["sensor_combined"] == pytest.approx(204.6, abs=0.1)
    # the accel sample at the int16 limit: the gyro samples nearest to it are clipped
    clipped = imu.t_ns[(imu.flags & SampleFlag.CLIPPED) != 0]
    assert clipped.size >= 1
    assert np.all(np.abs(clipped - truth["accel_t_ns"][500]) <= 1_000_000)


def test_esc_status_is_the_mean_rotor_speed_of_the_escs_online(fifo_log):
    path, truth = fifo_log
    r = read_ulog(str(path), "fastest")
    np.testing.assert_array_equal(r.rotor.t_ns, truth["esc_t_ns"])
    np.testing.assert_allclose(r.rotor.f_hz, truth["rotor_hz"], rtol=1e-12)
    assert r.source_of["rotor"] == "esc_status[0]"


def test_auto_still_chooses_by_sample_count_without_the_fifo(fifo_log):
    path, _ = fifo_log
    r = read_ulog(str(path))
    assert r.source_of["imu"] == "sensor_combined[0]"
    assert r.rotor is not None


def test_fastest_on_the_shared_logs_is_sensor_combined_at_its_rate():
    """What the shared logs have: sensor_combined at 200-250 Hz, vehicle_imu at 2 Hz,
    sensor_gyro / sensor_accel at 1 Hz, no FIFO and no esc_status."""
    for path, hz in ((SMALL, 204.6), (SITL, 250.0)):
        r = read_ulog(str(path), "fastest")
        assert r.source_of["imu"] == "sensor_combined[0]"
        assert set(r.rates_hz) == {"sensor_combined", "vehicle_imu", "sensor_accel+sensor_gyro"}
        assert r.rates_hz["sensor_combined"] == pytest.approx(hz, abs=0.1)
        assert r.rates_hz["vehicle_imu"] == pytest.approx(2.0, abs=0.1)
        assert r.rates_hz["sensor_accel+sensor_gyro"] == pytest.approx(1.0, abs=0.1)
        assert r.rotor is None


def test_the_source_sends_the_fifo_and_the_rotor_speed_in_batches(fifo_log):
    path, truth = fifo_log
    run = harness.run_source(UlogSource, {"path": str(path), "imu_topic": "fastest"})
    t = np.concatenate([v.t_ns for v in run.outputs["imu"]])
    np.testing.assert_array_equal(t, truth["gyro_t_ns"])
    np.testing.assert_allclose(np.concatenate([v.f_hz for v in run.outputs["rotor"]]),
                               truth["rotor_hz"], rtol=1e-12)
    assert "sensor_gyro_fifo+sensor_accel_fifo 2000.0" in run.report.info["imu_topic_rates_hz"]
    assert run.report.counters["sent_rotor"] == len(truth["esc_t_ns"])


def test_a_topic_the_log_lacks_names_what_it_has():
    from imuflow.stages import ParamError

    with pytest.raises(ParamError) as e:
        UlogSource.from_params({"path": str(SMALL), "imu_topic": "sensor_gyro_fifo+sensor_accel_fifo"})
    assert e.value.field == "imu_topic" and "sensor_combined" in e.value.message \
        and "fastest" in e.value.message
