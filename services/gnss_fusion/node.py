"""GNSS/INS fusion: the library's error-state Kalman filter fed with IMU batches and fixes."""

import math
import time

import numpy as np

from imuflow.runtime.codec import IMU_ACCEL, IMU_GYRO

NAV_GNSS_OUTAGE = 1   # NavFlag bit (schemas/imuflow/v1/nav.proto)
MODEL_WAIT_NS = 10_000_000_000   # sensor time to wait for a first noise model before the preset


class GnssFusion:
    def __init__(self, node):
        from imuflow.ins import ekf, measurements, noise
        from imuflow.ins.imu_noise import ImuNoise

        self.node = node
        p = node.params
        base = noise.datasheet() if p["noise_preset"] == "datasheet" else ImuNoise()
        try:
            self.noise = ImuNoise(**{**{f: getattr(base, f) for f in base.__dataclass_fields__},
                                         **p["noise"]})
        except TypeError as e:
            from imuflow.errors import UserInputError

            raise UserInputError(f"params.noise: {e}; accepted: {', '.join(base.__dataclass_fields__)}")
        cfg = ekf.EkfConfig(lever_arm_m=tuple(p["lever_arm_m"]), gate_probability=p["gate_probability"],
                            cov_interval_s=p["cov_interval_s"], max_delay_s=p["max_delay_s"],
                            align=p["align"], heading_rad=math.radians(p["heading_deg"]))
        sigma = ekf.InitialSigma(att_rad=tuple(np.radians(p["init_att_sigma_deg"])))
        self.ekf = ekf.Ekf(self.noise, sigma=sigma, config=cfg)
        self.measurements = measurements
        self.period_ns = int(1e9 / p["output_rate_hz"])
        self.next_out = None
        self.last_fix_ns = None        # validity time of the newest accepted fix
        self.fix_times: list[int] = []
        self.track: list[tuple] = []
        self.fix_pts: list = []          # (m, 2) lat/lon deg of the fixes received, for the map
        self.last_row_ns = 0
        self.last_imu_ns = 0
        self.next_track = None
        self.innov_seen = 0
        self.held: list = []            # IMU batches waiting for GNSS (see release)
        self.newest_fix_ns = None
        self.fixes: dict = {}
        self.models = 0

    # -- inputs ---------------------------------------------------------------------------
    def on_message(self, name, msg):
        t0 = time.perf_counter()
        if name == "imu":
            self.on_imu(msg)
        elif name == "gnss":
            self.on_gnss(msg)
        elif name == "noise":
            self.on_model(msg)
        self.node.processing_time(time.perf_counter() - t0)

    def on_gnss(self, msg):
        a = msg.arrays
        n = len(msg)
        if not n:            # an empty batch only advances the watermark
            self.release()
            return
        ms = self.measurements
        has_vel = a["vel_n"].size == n
        default_h = self.node.params["default_h_acc_m"]
        for i in range(n):
            # a receiver that does not state its accuracy (absent or NaN, e.g. GPS_RAW_INT
            # with h_acc 0) gets the stated default: 1-sigma default_h_acc_m horizontal and
            # twice that vertical; counted, so a user sees it was assumed
            h = float(a["h_acc_m"][i]) if a["h_acc_m"].size else math.nan
            v = float(a["v_acc_m"][i]) if a["v_acc_m"].size else math.nan
            if not math.isfinite(h):
                h = default_h
                self.node.count("fix_default_h_acc")
            if not math.isfinite(v):
                v = 2 * h
                self.node.count("fix_default_v_acc")
            vel = np.array([a["vel_n"][i], a["vel_e"][i], a["vel_d"][i]]) if has_vel else None
            if vel is not None and not np.all(np.isfinite(vel)):
                vel = None
            s = a["s_acc_mps"][i] if a["s_acc_mps"].size and vel is not None else None
            fix = ms.GnssMeasurement(int(a["sensor_time_ns"][i]), math.radians(a["lat_deg"][i]),
                                     math.radians(a["lon_deg"][i]), float(a["alt_m"][i]),
                                     pos_std_m=(h, h, v), vel_ned=vel, vel_std_mps=s,
                                     fix_type=int(a["fix_type"][i]) if a["fix_type"].size else 3)
            outcome = self.ekf.add_gnss(fix)
            self.newest_fix_ns = max(self.newest_fix_ns or fix.t_ns, fix.t_ns)
            self.node.count(f"fix_{outcome}")
            if outcome.startswith("skipped"):
                self.warn_at(fix.t_ns, f"GNSS fix at t={fix.t_ns / 1e9:.3f} s {outcome.replace('_', ' ')}")
        self.release()
        if self.node.rr is not None:    # drawn with the track (a map shows the latest log only)
            ll = np.column_stack([a["lat_deg"], a["lon_deg"]])
            self.fix_pts.append(ll[np.all(np.isfinite(ll), axis=1)])

    def warn_at(self, t_ns, message):
        """A warning whose status-log entry sits at sensor time ``t_ns`` (not only log_time)."""
        rr = self.node.rr
        if rr is not None:
            rr.set_time("sensor_time", duration=np.timedelta64(int(t_ns), "ns"))
        self.node.warn(message)
        if rr is not None:
            rr.reset_time()

    def on_model(self, msg):
        from imuflow.allan.messages import model_dict
        from imuflow.ins.noise import noise_from_allan_model

        self.noise = noise_from_allan_model(model_dict(msg.fields), self.noise,
                                            self.node.params["bias_tau_s"])
        self.ekf.set_noise(self.noise)
        self.models += 1
        self.node.info["noise_model"] = (f"Allan model #{self.models} ({msg.fields.samples} samples): "
                                         f"gyro ARW {np.mean(self.noise.gyro_arw):.3g} rad/sqrt(s), "
                                         f"accel VRW {np.mean(self.noise.accel_vrw):.3g} m/s/sqrt(s)")
        self.node.log.info(self.node.info["noise_model"])
        rr = self.node.rr
        if rr is not None:   # in the status log, at the IMU time the model reached this node
            # (not the model's own sensor_time_ns: a prior's is on its static test's clock)
            rr.set_time("sensor_time", duration=np.timedelta64(self.last_imu_ns, "ns"))
            rr.log(self.node.entity("log"), rr.TextLog(f"noise model taken: {self.node.info['noise_model']}",
                                                       level="INFO"))
            rr.reset_time()
        self.release()

    def on_imu(self, msg):
        t = msg["sensor_time_ns"]
        if not len(t):
            return
        self.last_imu_ns = int(t[-1])
        self.held.append((t, msg.stack(*IMU_GYRO), msg.stack(*IMU_ACCEL),
                          np.full(len(t), time.monotonic())))
        self.release()

    def release(self, everything=False):
        """Feed the filter the held IMU samples that no GNSS fix can still precede.

        Inputs arrive on separate keys, so a fix may reach this node after IMU samples later
        than it. When the GNSS sender states a watermark (a simulator, a file) IMU is held
        exactly until the GNSS stream is complete up to its time. Otherwise (a live receiver,
        a log file) IMU is held until a fix at most ``gnss_wait_s`` older has arrived, or until
        it has waited ``gnss_wait_s`` of wall time since its arrival (no fix coming: an
        outage); a fix later still is applied at its own time by the filter's roll-back
        (``max_delay_s``). The second wait is in wall time, not sensor time, because a file
        source sends IMU and GNSS in bursts that each span many seconds of sensor time: a
        sensor-time rule would release a whole IMU burst before the GNSS burst of the same
        span arrives. Live, the two are the same.
        """
        if not self.held:
            return
        node = self.node
        if (not everything and node.params["wait_for_model"] and "noise" in node.config.inputs
                and not self.models and not node.input_ended("noise")
                and self.held[-1][0][-1] - self.held[0][0][0] < MODEL_WAIT_NS):
            return          # the first noise model is on its way: start with it, not the preset
        t_all = np.concatenate([h[0] for h in self.held])
        watermark = self.node.watermark("gnss") if "gnss" in self.node.config.inputs else 2 ** 63 - 1
        if everything:
            cut = len(t_all)
        elif watermark:
            cut = int(np.searchsorted(t_all, watermark, side="right"))
        else:
            wait_s = self.node.params["gnss_wait_s"]
            newest_fix = self.newest_fix_ns if self.newest_fix_ns is not None else -(1 << 62)
            limit = newest_fix + int(wait_s * 1e9)
            arrived = np.concatenate([h[3] for h in self.held])
            cut = max(int(np.searchsorted(t_all, limit, side="right")),
                      int(np.searchsorted(arrived, time.monotonic() - wait_s, side="right")))
        if cut == 0:
            return
        g = np.concatenate([h[1] for h in self.held])
        a = np.concatenate([h[2] for h in self.held])
        arr = np.concatenate([h[3] for h in self.held])
        self.held = [(t_all[cut:], g[cut:], a[cut:], arr[cut:])] if cut < len(t_all) else []
        self.publish(self.ekf.process(t_all[:cut], g[:cut], a[:cut]))

    # -- output ---------------------------------------------------------------------------
    def publish(self, sol):
        if not len(sol):
            return
        t = sol.t_ns
        if self.next_out is None:
            self.next_out = int(t[0])
        # one output row at each multiple of the output period (the first sample at or after it)
        marks = np.arange(self.next_out, int(t[-1]) + 1, self.period_ns, dtype=np.int64)
        if not marks.size:
            return
        idx = np.unique(np.searchsorted(t, marks))
        idx = idx[idx < len(t)]
        self.next_out = int(marks[-1]) + self.period_ns
        self.update_fix_times()
        rows = t[idx]
        outage = self.outage_flags(rows)
        q = sol.quat[idx]
        v = sol.vel_ned[idx]
        std = np.sqrt(np.maximum(sol.p_diag[idx, :15], 0.0))
        gb, ab = sol.gyro_bias[idx], sol.accel_bias[idx]
        arrays = {"sensor_time_ns": rows, "lat_deg": np.degrees(sol.lat_rad[idx]),
                  "lon_deg": np.degrees(sol.lon_rad[idx]), "alt_m": sol.alt_m[idx],
                  "vel_n": v[:, 0], "vel_e": v[:, 1], "vel_d": v[:, 2],
                  "quat_w": q[:, 0], "quat_x": q[:, 1], "quat_y": q[:, 2], "quat_z": q[:, 3],
                  "gyro_bias_x": gb[:, 0], "gyro_bias_y": gb[:, 1], "gyro_bias_z": gb[:, 2],
                  "accel_bias_x": ab[:, 0], "accel_bias_y": ab[:, 1], "accel_bias_z": ab[:, 2],
                  "std": std.reshape(-1), "flags": outage * NAV_GNSS_OUTAGE}
        self.node.send("nav", arrays, {"kind": "estimate"})
        self.log(rows, arrays, std, gb, ab)

    def update_fix_times(self):
        """Accepted fix times from the filter's innovation records (new ones since last call;
        a late fix makes the filter replay, which re-issues records with the same index)."""
        new = []
        for rec in reversed(self.ekf.innovations):
            if rec["index"] < self.innov_seen:
                break
            new.append(rec)
        for rec in reversed(new):
            self.fixes[rec["index"]] = (int(rec["t_ns"]), rec["accepted"] is not False, float(rec["nis"]))
        if new:
            self.innov_seen = max(r["index"] for r in new) + 1
            t = np.array([int(r["t_ns"]) for r in reversed(new)], dtype=np.int64)
            nis = np.array([float(r["nis"]) for r in reversed(new)])
            self.node.plot("innovation", t, nis, names=["NIS"])
        self.fix_times = sorted(t for t, ok, _ in self.fixes.values() if ok)

    def outage_flags(self, rows):
        if not self.fix_times:
            return np.ones(len(rows), dtype=np.uint32)
        ft = np.asarray(self.fix_times, dtype=np.int64)
        j = np.searchsorted(ft, rows, side="right") - 1
        last = np.where(j >= 0, ft[np.maximum(j, 0)], -(1 << 62))
        return ((rows - last) > self.node.params["outage_s"] * 1e9).astype(np.uint32)

    def log(self, rows, arrays, std, gb, ab):
        node = self.node
        node.plot("std", rows, std[:, 0:3] * 3, names=["3σ north (m)", "3σ east (m)", "3σ down (m)"])
        node.plot("bias/gyro", rows, gb, names=["gyro bias x", "gyro bias y", "gyro bias z"])
        node.plot("bias/accel", rows, ab, names=["accel bias x", "accel bias y", "accel bias z"])
        node.plot("gnss_outage", rows, arrays["flags"].astype(float), names=["GNSS outage"])
        rr = node.rr
        if rr is None:
            return
        self.last_row_ns = int(rows[-1])
        self.track.append(np.column_stack([arrays["lat_deg"], arrays["lon_deg"]]))
        if self.next_track is None or rows[-1] >= self.next_track:
            self.next_track = int(rows[-1] + node.params["track_period_s"] * 1e9)
            self.log_track(int(rows[-1]))

    def log_track(self, t_ns):
        rr = self.node.rr
        track = np.concatenate(self.track)
        if len(track) > 5000:   # keep the map light: at most 5000 vertices
            track = track[:: len(track) // 5000 + 1]
        rr.set_time("sensor_time", duration=np.timedelta64(t_ns, "ns"))
        rr.log(self.node.entity("map/track"), rr.GeoLineStrings(
            lat_lon=[track], colors=[40, 140, 255], radii=rr.Radius.ui_points(1.5)))
        if self.fix_pts:
            fixes = np.concatenate(self.fix_pts)
            self.fix_pts = [fixes]
            if len(fixes) > 5000:
                fixes = fixes[:: len(fixes) // 5000 + 1]
            rr.log(self.node.entity("map/gnss"), rr.GeoPoints(
                lat_lon=fixes, radii=rr.Radius.ui_points(2.5), colors=[255, 150, 0]))
        rr.reset_time()

    def on_end(self):
        node = self.node
        self.release(everything=True)
        for k, v in self.ekf.stats.items():
            node.counters[f"ekf_{k}"] = int(v)
        if self.track and node.rr is not None:
            self.log_track(self.last_row_ns)
        s = self.ekf.stats
        node.info["summary"] = (f"{s['imu_samples']} IMU samples fused; fixes used {s['fixes_used']}, "
                                f"rejected by the gate {s['fixes_rejected_gate']}, skipped "
                                f"{s['fixes_skipped_fix_type'] + s['fixes_skipped_accuracy'] + s['fixes_skipped_nan'] + s['fixes_skipped_too_late']}")
