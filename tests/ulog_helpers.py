"""A PX4 ULog with the high-rate topics no shared log has (sensor_gyro_fifo, sensor_accel_fifo,
esc_status), written by pyulog from arrays given here: the shared CubeOrange log's
sensor_combined with a sensor FIFO and ESC telemetry added over the same time span."""

from __future__ import annotations

import numpy as np
from pyulog import ULog

FIFO_WIDTH = 32


def add_topic(u: ULog, name: str, fields: list[tuple[str, int, str]], data: dict,
              multi_id: int = 0, nested: dict | None = None) -> None:
    """Add the format ``name`` (``(type, array_size, field)``; a type may be another format
    in ``nested``: ``{type: fields}``) and its samples ``data`` (flattened field name ->
    array, as pyulog reads them) to ``u``, ready for ``write_ulog``."""
    for n, f in (nested or {}).items():
        _add_format(u, n, f)
    _add_format(u, name, fields)
    flat = []
    for type_, size, field in fields:
        inner = (nested or {}).get(type_)
        for k in range(max(size, 1)):
            base = f"{field}[{k}]" if size else field
            if inner is None:
                flat.append((base, type_))
            else:
                flat += [(f"{base}.{f2}", t2) for t2, s2, f2 in inner if not s2]
    d = object.__new__(ULog.Data)
    d.multi_id = multi_id
    d.msg_id = max((x.msg_id for x in u.data_list), default=0) + 1
    d.name = name
    d.field_data = [ULog._FieldData(f, t) for f, t in flat]
    d.timestamp_idx = 0
    d.data = {f: np.asarray(data[f], dtype=ULog._UNPACK_TYPES[t][2]) for f, t in flat}
    u.data_list.append(d)


def _add_format(u: ULog, name: str, fields) -> None:
    mf = object.__new__(ULog.MessageFormat)
    mf.name = name
    mf.fields = list(fields)
    u.message_formats[name] = mf


def fifo_fields() -> list:
    return [("uint64_t", 0, "timestamp"), ("uint64_t", 0, "timestamp_sample"),
            ("uint32_t", 0, "device_id"), ("float", 0, "dt"), ("float", 0, "scale"),
            ("uint8_t", 0, "samples"), ("int16_t", FIFO_WIDTH, "x"),
            ("int16_t", FIFO_WIDTH, "y"), ("int16_t", FIFO_WIDTH, "z")]


def fifo_data(t_last_us: np.ndarray, dt_us: float, scale: float, raw: np.ndarray,
              samples: int) -> dict:
    """A FIFO topic's fields: message k holds ``raw[k, :samples]`` (m, samples, 3) int16,
    the last at ``t_last_us[k]``."""
    m = len(t_last_us)
    out = {"timestamp": t_last_us + 50, "timestamp_sample": t_last_us,
           "device_id": np.full(m, 2490378), "dt": np.full(m, dt_us),
           "scale": np.full(m, scale), "samples": np.full(m, samples)}
    for a, axis in enumerate("xyz"):
        for k in range(FIFO_WIDTH):
            out[f"{axis}[{k}]"] = raw[:, k, a] if k < samples else np.zeros(m)
    return out


def esc_fields():
    nested = {"esc_report": [("uint64_t", 0, "timestamp"), ("int32_t", 0, "esc_rpm"),
                             ("float", 0, "esc_voltage")]}
    fields = [("uint64_t", 0, "timestamp"), ("uint8_t", 0, "esc_count"),
              ("uint8_t", 0, "esc_online_flags"), ("esc_report", 8, "esc")]
    return fields, nested


def highrate_log(base_path, out_path, gyro_hz=2000.0, accel_hz=1000.0, per_msg=8,
                 rotor_hz=(120.0, 160.0), esc_hz=50.0, clip_at=None):
    """Write ``out_path``: ``base_path``'s sensor_combined plus

    - sensor_gyro_fifo at ``gyro_hz`` (``per_msg`` samples a message): x a rotor line whose
      frequency ramps linearly over ``rotor_hz`` across the span, amplitude 0.05 rad/s;
    - sensor_accel_fifo at ``accel_hz`` (``per_msg // 2`` a message): z -9.81 m/s^2 plus the
      same line at 2 m/s^2 (``clip_at``: one sample index forced to the int16 limit);
    - esc_status at ``esc_hz``: four ESCs online at that rotor speed (rpm).

    Returns a dict of the truth: sample times (ns) and SI values of both FIFOs, the scales,
    and the ESC times (ns) and rotor speed (rev/s)."""
    u = ULog(str(base_path), ["sensor_combined"])
    sc = u.get_dataset("sensor_combined").data["timestamp"]
    t0_us, t1_us = int(sc[0]), int(sc[-1])
    span = (t1_us - t0_us) * 1e-6

    def rotor(t_us):
        x = (t_us - t0_us) * 1e-6 / span
        return rotor_hz[0] + (rotor_hz[1] - rotor_hz[0]) * np.clip(x, 0, 1)

    def phase(t_us):          # integral of the ramp, rev
        x = (t_us - t0_us) * 1e-6
        return rotor_hz[0] * x + 0.5 * (rotor_hz[1] - rotor_hz[0]) / span * x * x

    truth = {}
    for name, hz, n, scale, amp, bias, axis in (
            ("sensor_gyro_fifo", gyro_hz, per_msg, 2e-5, 0.05, 0.0, 0),
            ("sensor_accel_fifo", accel_hz, max(per_msg // 2, 1), 1e-3, 2.0, -9.81, 2)):
        dt_us = 1e6 / hz
        k = np.arange(int(span * hz) // n)
        t_last = (t0_us + (k * n + n - 1) * dt_us).astype(np.int64)
        t_all = t_last[:, None] - ((n - 1 - np.arange(n))[None, :] * dt_us)
        v = np.zeros((len(k), n, 3))
        v[:, :, axis] = bias + amp * np.sin(2 * np.pi * phase(t_all))
        raw = np.rint(v / scale).astype(np.int64)
        if clip_at is not None and name == "sensor_accel_fifo":
            raw.reshape(-1, 3)[clip_at, 0] = 32767
        raw = np.clip(raw, -32768, 32767)
        add_topic(u, name, fifo_fields(), fifo_data(t_last, dt_us, scale, raw, n))
        key = "gyro" if "gyro" in name else "accel"
        truth[key + "_t_ns"] = (np.rint(t_all.reshape(-1)).astype(np.int64)) * 1000
        truth[key] = raw.reshape(-1, 3) * scale
        truth[key + "_dt_us"] = dt_us
    t_esc = (t0_us + np.arange(int(span * esc_hz)) * 1e6 / esc_hz).astype(np.int64)
    rpm = rotor(t_esc) * 60.0
    fields, nested = esc_fields()
    data = {"timestamp": t_esc, "esc_count": np.full(len(t_esc), 4),
            "esc_online_flags": np.full(len(t_esc), 0b1111)}
    for i in range(8):
        on = i < 4
        data[f"esc[{i}].timestamp"] = t_esc
        data[f"esc[{i}].esc_rpm"] = np.rint(rpm * (1 + 0.01 * (i - 1.5))) if on else np.zeros(len(t_esc))
        data[f"esc[{i}].esc_voltage"] = np.full(len(t_esc), 16.0)
    add_topic(u, "esc_status", fields, data, nested=nested)
    u.write_ulog(str(out_path))
    truth["esc_t_ns"] = t_esc * 1000
    truth["rotor_hz"] = np.mean([data[f"esc[{i}].esc_rpm"] for i in range(4)], axis=0) / 60.0
    return truth
