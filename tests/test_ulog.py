"""The PX4 ULog reader (imuflow/io/ulog.py) on the two shared PX4 logs, against pyulog read
directly here, physics (gravity by Somigliana's formula, the Earth's field by the World
Magnetic Model of pygeomag) and PX4's own local projection; logs cut at several byte
offsets, an appended log, logs written back by pyulog with clipping set, and files that are
not ULogs."""

import math
from datetime import datetime, timezone

import numpy as np
import pytest
from pyulog import ULog

from conftest import SHARED_DATA
from imuflow.errors import UserInputError
from imuflow.io.ulog import UlogError, px4_reproject, read_ulog
from imuflow.msg.flags import SampleFlag

PX4 = SHARED_DATA / "px4"
SITL = PX4 / "sample_logging_tagged_and_default_params.ulg"
SMALL = PX4 / "sample_log_small.ulg"
LOGS = [pytest.param(SITL, id="sitl"), pytest.param(SMALL, id="cubeorange")]
needs_logs = pytest.mark.skipif(not SITL.exists() or not SMALL.exists(),
                                reason=f"the shared PX4 logs are not in {PX4} (they live in "
                                       "../shared/data beside the checkout)")
pytestmark = needs_logs


def dataset(path, name, instance=0):
    return ULog(str(path), [name]).get_dataset(name, instance).data


def vec(d, base):
    return np.column_stack([d[f"{base}[{i}]"] for i in range(3)]).astype(float)


def message_starts(raw: bytes) -> list[int]:
    """Offsets of every message of a clean ULog (3-byte header: uint16 size, uint8 type)."""
    out, i = [], 16
    while i + 3 <= len(raw):
        out.append(i)
        i += 3 + int.from_bytes(raw[i:i + 2], "little")
    return out


@pytest.mark.parametrize("path", LOGS)
def test_every_output_has_as_many_samples_as_pyulog_reads(path):
    r = read_ulog(str(path))
    imu, gps = dataset(path, "sensor_combined"), dataset(path, "vehicle_gps_position")
    mag, lpos = dataset(path, "vehicle_magnetometer"), dataset(path, "vehicle_local_position")
    assert len(r.imu["imu"]) == len(imu["timestamp"])
    assert len(r.gnss["t_ns"]) == len(gps["timestamp"])
    assert len(r.mag) == len(mag["timestamp"])
    assert len(r.reference) == len(lpos["timestamp"])
    np.testing.assert_array_equal(r.imu["imu"].t_ns, imu["timestamp"].astype(np.int64) * 1000)
    np.testing.assert_array_equal(r.imu["imu"].gyro, vec(imu, "gyro_rad"))
    np.testing.assert_array_equal(r.imu["imu"].accel, vec(imu, "accelerometer_m_s2"))
    np.testing.assert_allclose(r.mag.field, vec(mag, "magnetometer_ga") * 1e-4, rtol=1e-15)
    assert r.imu["imu"].sensor_id == "ulog:sensor_combined:0"
    assert r.gnss["sensor_id"] == "ulog:vehicle_gps_position:0"
    assert set(r.imu) == {"imu"}                # sensor_combined is the one selected IMU
    if path == SITL:
        truth = dataset(path, "vehicle_global_position_groundtruth")
        assert len(r.truth) == len(truth["timestamp"])
        np.testing.assert_allclose(np.degrees(r.truth.lat_rad), truth["lat"], rtol=0, atol=1e-12)
    else:
        assert r.truth is None                      # a real vehicle has no ground truth


@pytest.mark.parametrize("path", LOGS)
def test_vehicle_imu_instances_become_imu_imu1_imu2_as_mean_rates(path):
    r = read_ulog(str(path), "vehicle_imu")
    assert set(r.imu) == {"imu", "imu1", "imu2"}
    for k, out in enumerate(("imu", "imu1", "imu2")):
        d = dataset(path, "vehicle_imu", k)
        s = r.imu[out]
        assert s.sensor_id == f"ulog:vehicle_imu:{k}"
        np.testing.assert_array_equal(s.t_ns, d["timestamp_sample"].astype(np.int64) * 1000)
        dt = d["delta_angle_dt"].astype(float)[:, None] * 1e-6
        np.testing.assert_allclose(s.gyro, vec(d, "delta_angle") / dt, rtol=1e-12)
        dt = d["delta_velocity_dt"].astype(float)[:, None] * 1e-6
        np.testing.assert_allclose(s.accel, vec(d, "delta_velocity") / dt, rtol=1e-12)
        # the default logger keeps two of these a second: the reader says how little they cover
        assert s.rate_hz == pytest.approx(2.0, rel=0.01)
    assert any("vehicle_imu[0]" in w and "integration time" in w for w in r.warnings)


def test_sensor_accel_and_gyro_pair_by_instance_at_the_gyro_times():
    r = read_ulog(str(SMALL), "sensor_accel+sensor_gyro")
    assert set(r.imu) == {"imu", "imu1", "imu2"}
    for k, out in enumerate(("imu", "imu1", "imu2")):
        g, a = dataset(SMALL, "sensor_gyro", k), dataset(SMALL, "sensor_accel", k)
        s = r.imu[out]
        np.testing.assert_array_equal(s.t_ns, g["timestamp_sample"].astype(np.int64) * 1000)
        np.testing.assert_array_equal(s.gyro, np.column_stack([g[c] for c in "xyz"]))
        ta = a["timestamp_sample"].astype(float)
        inside = (s.t_ns / 1000 >= ta[0]) & (s.t_ns / 1000 <= ta[-1])
        want = np.column_stack([np.interp(s.t_ns / 1000, ta, a[c].astype(float)) for c in "xyz"])
        np.testing.assert_allclose(s.accel[inside], want[inside], rtol=1e-12)
        assert np.isnan(s.accel[~inside]).all()


@pytest.mark.parametrize("path", LOGS)
def test_a_stationary_vehicle_measures_gravity(path):
    r = read_ulog(str(path))
    lat = math.radians(np.nanmedian(r.gnss["lat_deg"]))
    # WGS-84 normal gravity on the ellipsoid, Somigliana's closed form
    s2 = math.sin(lat) ** 2
    g = 9.7803253359 * (1 + 0.00193185265241 * s2) / math.sqrt(1 - 0.00669437999013 * s2)
    f = np.linalg.norm(np.nanmean(r.imu["imu"].accel, axis=0))
    # within the offset of a consumer accelerometer at rest: this CubeOrange reads 9.62 m/s^2
    # throughout its 6.5 s on the ground (2 % low), SITL 9.88 m/s^2
    assert f == pytest.approx(g, rel=0.03), (f, g)
    assert np.nanmean(r.imu["imu"].accel[:, 2]) < -9.5      # z down: specific force up


@pytest.mark.parametrize("path", LOGS)
def test_the_magnetic_field_is_the_earths_of_the_world_magnetic_model(path):
    from pygeomag import GeoMag

    r = read_ulog(str(path))
    utc = dataset(path, "vehicle_gps_position")["time_utc_usec"][-1] / 1e6
    when = datetime.fromtimestamp(utc, tz=timezone.utc)
    year = when.year + (when.timetuple().tm_yday - 1) / 365.25
    wmm = GeoMag(coefficients_file="wmm/WMM_2020.COF").calculate(
        glat=float(np.nanmedian(r.gnss["lat_deg"])), glon=float(np.nanmedian(r.gnss["lon_deg"])),
        alt=float(np.nanmedian(r.gnss["alt_m"])) / 1000, time=year)
    b = np.linalg.norm(r.mag.field, axis=1).mean()
    assert 25e-6 < b < 65e-6                               # the Earth's range, tesla
    # an uncalibrated vehicle compass (hard iron of a few uT): within 20 % of the model's
    # total intensity (52.1 uT at 63.4 N 10.4 E in 2021, 48.2 uT at 47.4 N 8.5 E in 2022)
    assert b == pytest.approx(wmm.f * 1e-9, rel=0.2), (b, wmm.f)


@pytest.mark.parametrize("path", LOGS)
def test_sensor_time_increases_in_every_output(path):
    for name, value in read_ulog(str(path)).outputs().items():
        t = value["t_ns"] if isinstance(value, dict) else value.t_ns
        assert np.all(np.diff(t) > 0), name


def test_gnss_fixes_in_si_with_the_ellipsoidal_height_and_no_position_without_a_fix():
    r = read_ulog(str(SMALL))
    d = dataset(SMALL, "vehicle_gps_position")
    g = r.gnss
    # this PX4 logs 1e-7 degree and mm integers
    np.testing.assert_allclose(g["lat_deg"], d["lat"] * 1e-7, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g["alt_m"], d["alt_ellipsoid"] / 1000.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g["alt_msl_m"], d["alt"] / 1000.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g["vel_ned"][:, 2], d["vel_d_m_s"], rtol=1e-7)
    np.testing.assert_allclose(g["h_acc_m"], d["eph"], rtol=1e-7)
    np.testing.assert_allclose(g["s_acc_mps"], d["s_variance_m_s"], rtol=1e-7)
    np.testing.assert_array_equal(g["num_sats"], d["satellites_used"])
    assert g["alt_m"][0] - g["alt_msl_m"][0] == pytest.approx(39.952)   # the geoid at Trondheim

    r = read_ulog(str(SITL))
    fix = dataset(SITL, "vehicle_gps_position")["fix_type"]
    nofix = fix < 2
    assert nofix.sum() == 146 == r.counters["gnss_no_fix"]
    assert np.isnan(r.gnss["lat_deg"][nofix]).all() and np.isfinite(r.gnss["lat_deg"][~nofix]).all()
    np.testing.assert_array_equal(r.gnss["fix_type"], fix)


def px4_project(lat_deg, lon_deg, ref_lat_deg, ref_lon_deg, radius=6371000.0):
    """PX4's forward azimuthal equidistant projection (lib/geo MapProjection::project)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    lat0, lon0 = np.radians(ref_lat_deg), np.radians(ref_lon_deg)
    cos_d = np.cos(lon - lon0)
    arg = np.clip(np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * cos_d, -1, 1)
    c = np.arccos(arg)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(np.abs(c) > 0, c / np.sin(c), 1.0)
    x = k * (np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * cos_d) * radius
    y = k * np.cos(lat) * np.sin(lon - lon0) * radius
    return x, y


def test_local_positions_reproject_as_px4_projects_them():
    lat0, lon0 = 47.3977419, 8.5455937
    lat = lat0 + np.array([0.0, 1e-5, -0.01, 0.2])
    lon = lon0 + np.array([0.0, -2e-5, 0.03, -0.1])
    x, y = px4_project(lat, lon, lat0, lon0)
    back_lat, back_lon = px4_reproject(x, y, lat0, lon0)
    np.testing.assert_allclose(back_lat, lat, rtol=0, atol=1e-10)
    np.testing.assert_allclose(back_lon, lon, rtol=0, atol=1e-10)


def test_the_reference_is_ekf2s_local_position_about_its_origin_with_its_attitude():
    r = read_ulog(str(SITL))
    lp = dataset(SITL, "vehicle_local_position")
    att = dataset(SITL, "vehicle_attitude")
    ref = r.reference
    origin = lp["xy_global"] == 1
    assert origin.sum() == 130 and np.isnan(ref.lat_rad[~origin]).all()
    x, y = px4_project(np.degrees(ref.lat_rad[origin]), np.degrees(ref.lon_rad[origin]),
                       lp["ref_lat"][origin], lp["ref_lon"][origin])
    np.testing.assert_allclose(x, lp["x"][origin], atol=1e-6)
    np.testing.assert_allclose(y, lp["y"][origin], atol=1e-6)
    # altitude: EKF2's AMSL (ref_alt - z) plus the undulation the receiver states (0 in SITL)
    np.testing.assert_allclose(ref.alt_m[origin], (lp["ref_alt"] - lp["z"])[origin], atol=1e-4)
    np.testing.assert_allclose(ref.vel_ned, np.column_stack([lp["vx"], lp["vy"], lp["vz"]]),
                               rtol=1e-7)
    # the attitude interpolated onto the position times: where a sample shares the time, its q
    t_att = att["timestamp_sample"].astype(np.int64) * 1000
    common, i_ref, i_att = np.intersect1d(ref.t_ns, t_att, return_indices=True)
    assert common.size > 1000
    q = np.column_stack([att[f"q[{i}]"] for i in range(4)]).astype(float)[i_att]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    dots = np.abs(np.sum(ref.quat[i_ref] * q, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    assert any("xy_valid false" in w for w in r.warnings)


def test_the_sitl_truth_without_altitude_is_horizontal_only():
    r = read_ulog(str(SITL))
    assert np.isnan(r.truth.alt_m).all()
    assert any(w.startswith("truth") and "altitude 0 in every row" in w for w in r.warnings)
    assert np.isfinite(r.truth.quat).all() and np.isfinite(r.truth.vel_ned).all()


def test_tagged_log_messages_are_read_with_the_plain_ones():
    r = read_ulog(str(SITL))
    u = ULog(str(SITL), [])
    tagged = [m.message for msgs in u.logged_messages_tagged.values() for m in msgs]
    plain = [m.message for m in u.logged_messages]
    texts = [text for _, text in r.messages]
    assert len(texts) == len(tagged) + len(plain) and tagged
    assert sum("tagged message test" in t for t in texts) == len(tagged)
    assert r.tagged and "tagged log messages" in r.describe()[0]


@pytest.mark.parametrize("path", LOGS)
@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.95, -1])
def test_a_cut_log_gives_what_it_holds_and_says_where_it_stopped(tmp_path, path, fraction):
    raw = path.read_bytes()
    cut = len(raw) - 1 if fraction == -1 else int(len(raw) * fraction)
    short = tmp_path / "cut.ulg"
    short.write_bytes(raw[:cut])
    full, r = read_ulog(str(path)), read_ulog(str(short))
    starts = message_starts(raw)
    last = max(s for s in starts if s < cut)
    assert not r.complete and r.stopped_at_byte == last
    assert any(f"at byte {last} of {cut}" in w for w in r.warnings)
    # a prefix of the whole file's samples, the cut message lost at most
    n = len(r.imu["imu"])
    assert 0 < n <= len(full.imu["imu"])
    np.testing.assert_array_equal(r.imu["imu"].t_ns, full.imu["imu"].t_ns[:n])
    m = len(r.gnss["t_ns"])
    np.testing.assert_array_equal(r.gnss["t_ns"], full.gnss["t_ns"][:m])
    assert "cut short" in r.describe()[0]


@pytest.mark.parametrize("cut", [16, 17, 400, 3000])
def test_a_log_cut_in_its_definitions_has_no_data_and_no_traceback(tmp_path, cut):
    short = tmp_path / "cut.ulg"
    short.write_bytes(SITL.read_bytes()[:cut])
    r = read_ulog(str(short))
    assert not r.outputs() and r.span_ns is None
    assert r.complete == (cut == 16)      # 16 bytes: a header and nothing after it
    if cut > 16:
        assert any("no data before it" in w for w in r.warnings)


def appended(raw: bytes, b: int, tail: bytes) -> bytes:
    """``raw`` cut 5 bytes into the message at ``b``, then ``tail`` appended at that offset
    with the FLAG_BITS message (at byte 16) saying so."""
    head = bytearray(raw[:b] + raw[b:b + 5])
    assert raw[18:19] == b"B"
    head[27] |= 1                                        # incompat flag DATA_APPENDED
    head[35:43] = len(head).to_bytes(8, "little")        # appended_offsets[0]
    return bytes(head) + tail


def info_multiple(key: str, text: str) -> bytes:
    value = text.encode()
    k = f"char[{len(value)}] {key}".encode()
    payload = bytes([0, len(k)]) + k + value
    return len(payload).to_bytes(2, "little") + b"M" + payload


def test_an_appended_crash_dump_leaves_the_data_before_it(tmp_path):
    """PX4 appends a hardfault dump to the log of the flight that crashed: the data section
    ends in a partial message at the offset, the dump (info messages) follows."""
    raw = SITL.read_bytes()
    starts = message_starts(raw)
    b = starts[len(starts) // 2]
    (tmp_path / "log.ulg").write_bytes(appended(raw, b, info_multiple("hardfault_plain", "fault")))
    (tmp_path / "before.ulg").write_bytes(raw[:b])
    r, before = read_ulog(str(tmp_path / "log.ulg")), read_ulog(str(tmp_path / "before.ulg"))
    assert r.appended and r.complete and "appended data" in r.describe()[0]
    assert len(r.imu["imu"]) == len(before.imu["imu"]) > 0
    assert before.complete                                # cut at a message boundary


def test_appended_data_in_parts_is_joined_in_file_order(tmp_path):
    """A writer that starts over subscribes its topics anew: pyulog gives each part apart."""
    raw = SITL.read_bytes()
    starts = message_starts(raw)
    b = starts[len(starts) // 2]
    subscriptions = b"".join(raw[s:s + 3 + int.from_bytes(raw[s:s + 2], "little")]
                             for s in starts if raw[s + 2:s + 3] == b"A")
    (tmp_path / "log.ulg").write_bytes(appended(raw, b, subscriptions + raw[b:]))
    full, r = read_ulog(str(SITL)), read_ulog(str(tmp_path / "log.ulg"))
    assert r.appended and r.counters["topic_parts_joined"] > 0
    for name, e in full.outputs().items():
        a = r.outputs()[name]
        ta = a["t_ns"] if isinstance(a, dict) else a.t_ns
        te = e["t_ns"] if isinstance(e, dict) else e.t_ns
        np.testing.assert_array_equal(ta, te)


def test_clipping_and_invalid_accelerometer_samples_are_flagged(tmp_path):
    u = ULog(str(SMALL), ["sensor_combined"])
    d = u.get_dataset("sensor_combined").data
    d["accelerometer_clipping"][10:20] = 0b100                     # z at its range
    d["accelerometer_timestamp_relative"][30] = 0x7FFFFFFF         # PX4's "invalid"
    path = tmp_path / "clipped.ulg"
    u.write_ulog(str(path))
    r = read_ulog(str(path))
    flags = r.imu["imu"].flags
    clipped = np.flatnonzero(flags & SampleFlag.CLIPPED)
    np.testing.assert_array_equal(clipped, np.arange(10, 20))
    assert r.counters["imu_clipped"] == 10 and r.counters["imu_accel_invalid"] == 1
    assert np.isnan(r.imu["imu"].accel[30]).all() and np.isfinite(r.imu["imu"].gyro[30]).all()
    assert any("10 samples clipped" in w for w in r.warnings)


def test_a_dropped_sample_flags_the_next_one_after_gap():
    r = read_ulog(str(SITL))
    t = r.imu["imu"].t_ns
    after = np.flatnonzero(r.imu["imu"].flags & SampleFlag.AFTER_GAP)
    # SITL's logger keeps every 4 ms sample but drops some: an 8 ms step before each flagged
    np.testing.assert_array_equal(after, np.flatnonzero(np.diff(t) > 6_000_000) + 1)
    assert r.imu["imu"].rate_hz == pytest.approx(250.0)
    assert r.counters["imu_breaks"] == after.size == 665


def test_describe_says_which_topic_feeds_each_output():
    lines = read_ulog(str(SITL)).describe()
    assert "PX4 v1.13.0" in lines[0] and "PX4_SITL" in lines[0] and "complete" in lines[0]
    text = "\n".join(lines)
    for want in ("imu       <- sensor_combined[0] (2028 samples, 250.0 Hz)",
                 "gnss      <- vehicle_gps_position[0] (190 fixes",
                 "reference <- vehicle_local_position[0] + vehicle_attitude[0] (1268 rows)",
                 "not published: vehicle_imu[0] (22), vehicle_imu[1] (22)"):
        assert want in text, text


@pytest.mark.parametrize("content, expect", [
    (b"", "fewer than the 16"),
    (b"ULog\x01\x12", "fewer than the 16"),
    (b"timestamp,gyro_x\n1,2\n" * 3, "not the ULog magic"),
])
def test_a_file_that_is_not_a_ulog_is_refused_by_name(tmp_path, content, expect):
    path = tmp_path / "flight.ulg"
    path.write_bytes(content)
    with pytest.raises(UlogError) as e:
        read_ulog(str(path))
    assert isinstance(e.value, UserInputError)
    assert str(path) in str(e.value) and expect in str(e.value) and "ULog" in str(e.value)


def test_a_missing_file_or_a_folder_is_refused_by_name(tmp_path):
    with pytest.raises(UlogError, match="no such file"):
        read_ulog(str(tmp_path / "nothing.ulg"))
    with pytest.raises(UlogError, match="not a file"):
        read_ulog(str(tmp_path))
