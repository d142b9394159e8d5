"""Prefilter: the library's optimal FIR (and optional notches) on IMU batches, delay compensated."""

import time

import numpy as np

from imuflow.runtime.codec import IMU_ACCEL, IMU_GYRO
from imuflow.runtime.imu_stage import ImuStageOutput


def design(params, fs_hz):
    from imuflow.dsp.lowpass import design_lowpass

    return design_lowpass(fs_hz, params["passband_hz"], params["stopband_hz"], params["ripple_db"],
                          params["attenuation_db"], method=params["method"], phase=params["phase"],
                          max_taps=params["max_taps"], on_cap="raise")


def check_params(params):
    """`imuflow check`: the design must be feasible at ``fs_hz``."""
    try:
        design(params, params["fs_hz"])
    except ValueError as e:
        msg = str(e)
        field = next((f for f in ("max_taps", "ripple_db", "attenuation_db", "method", "phase")
                      if f in msg), "passband_hz")
        if field == "max_taps":
            from imuflow.dsp.lowpass import herrmann_numtaps

            msg += (f" (Herrmann's estimate for this specification: "
                    f"{herrmann_numtaps(params['fs_hz'], params['passband_hz'], params['stopband_hz'], params['ripple_db'], params['attenuation_db'])}"
                    " taps)")
        yield field, msg
    for f in params["notch_hz"]:
        if not isinstance(f, (int, float)) or not 0 < f < params["fs_hz"] / 2:
            yield "notch_hz", f"{f!r} is not a frequency between 0 and Nyquist ({params['fs_hz'] / 2:g} Hz)"


def describe(params):
    d = design(params, params["fs_hz"])
    return [f"design at {params['fs_hz']:g} Hz: {d.describe()}"]


class Chain:
    """FIR then notches, as one stage for TimedStream (delays add)."""

    def __init__(self, stages):
        self.stages = stages
        self.output_shift_ns = sum(s.delay_ns for s in stages)

    def process(self, x):
        for s in self.stages:
            x = s.process(x)
        return x

    def reset(self):
        for s in self.stages:
            s.reset()

    @property
    def n_replaced(self):
        return self.stages[0].n_replaced


class Prefilter:
    def __init__(self, node):
        self.node = node
        self.rate = None
        self.stream = None
        self.out = ImuStageOutput(node)

    def build(self, fs_hz):
        from imuflow.dsp.lowpass import StreamingFir, StreamingNotch, design_notch
        from imuflow.dsp.timing import TimedStream

        p = self.node.params
        d = design(p, fs_hz)
        stages = [StreamingFir(d, n_channels=6, initial="steady")]
        if p["notch_hz"]:
            stages.append(StreamingNotch(design_notch(fs_hz, p["notch_hz"], p["notch_q"]), fs_hz,
                                         n_channels=6, initial="steady"))
        self.stream = TimedStream(Chain(stages), fs_hz)
        self.rate = fs_hz
        self.design = d
        self.node.info["design"] = d.describe()
        self.node.info["delay_ms"] = f"{d.delay_s * 1e3:.2f}"
        self.node.log.info("design at %g Hz: %s", fs_hz, d.describe())
        rr = self.node.rr
        if rr is not None:
            f, db = d.frequency_response(512)
            rr.log(self.node.entity("response"),
                   rr.LineStrips2D([np.column_stack([f, np.maximum(db, -120.0)])]), static=True)

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        node = self.node
        rate = msg.fields.nominal_rate_hz or node.params["fs_hz"]
        if rate != self.rate:
            if self.rate is not None:
                node.warn(f"sample rate changed {self.rate:g} -> {rate:g} Hz: filter redesigned, state reset")
                self.flush()
            self.build(rate)
        x = np.column_stack([msg.stack(*IMU_GYRO), msg.stack(*IMU_ACCEL)])
        self.out.take(msg, len(x))
        breaks = self.stream.n_breaks
        t, y = self.stream.process(msg["sensor_time_ns"], x)
        if self.stream.n_breaks != breaks:
            node.count("filter_resets", self.stream.n_breaks - breaks)
            node.warn(f"filter state reset at a {self.stream.last_break['reason']} in sensor time "
                      f"(t={self.stream.last_break['t_ns'] / 1e9:.3f} s)")
        self.out.emit(msg, t, y)
        node.processing_time(time.perf_counter() - t0)

    def flush(self):
        if self.stream is not None:
            self.stream.flush()          # a FIR emits nothing more: its tail stays in the state
            self.out.drop_pending()
            self.node.counters["repaired_samples"] = int(self.stream.stage.n_replaced)

    def on_end(self):
        self.flush()
        if self.stream is not None:
            d = self.design
            self.node.info["summary"] = (f"{d.numtaps} taps ({self.node.params['method']}, "
                                         f"{self.node.params['phase']} phase), delay "
                                         f"{d.delay_s * 1e3:.1f} ms compensated")
