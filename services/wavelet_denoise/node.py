"""Wavelet de-noising: the library's StreamingDenoiser on IMU batches, at true sample times."""

import time

import numpy as np

from imuflow.runtime.codec import IMU_ACCEL, IMU_GYRO
from imuflow.runtime.imu_stage import ImuStageOutput


def denoiser(params):
    from imuflow.dsp.wavelet import StreamingDenoiser, edge_samples

    level = params["level"]
    hop = params["hop"]
    if not hop:
        p = 2 ** level
        # edge_samples checks the name (ValueError naming the accepted wavelets)
        hop = max(p, -(-edge_samples(params["wavelet"], level) // p) * p)
    return StreamingDenoiser(params["wavelet"], level, params["threshold"], params["mode"],
                             params["sigma"], params["translation_invariant"], hop=hop, n_channels=6)


def check_params(params):
    """`imuflow check`: the wavelet exists and the level fits a block."""
    try:
        denoiser(params)
    except ValueError as e:
        field = "hop" if "hop" in str(e) else "wavelet" if "wavelet" in str(e) else "level"
        yield field, str(e)


def describe(params, fs_hz=100.0):
    d = denoiser(params)
    return [f"block {d.block} samples, hop {d.hop}, edge {d.edge}: latency {d.steady_latency_samples} "
            f"samples ({d.steady_latency_samples / fs_hz:.2f} s at {fs_hz:g} Hz) in steady state"]


class WaveletDenoise:
    def __init__(self, node):
        from imuflow.dsp.timing import TimedStream

        self.node = node
        self.den = denoiser(node.params)
        self.rate = None
        self.stream = None
        self.TimedStream = TimedStream
        self.pending = np.empty((0, 6))   # inputs not yet emitted, to log what was removed
        self.out = ImuStageOutput(node)

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        node = self.node
        rate = msg.fields.nominal_rate_hz or None
        if self.stream is None or rate != self.rate:
            if self.stream is not None:
                node.warn(f"sample rate changed {self.rate} -> {rate} Hz: de-noiser flushed and reset")
                self.emit(msg, *self.stream.flush())
            self.stream = self.TimedStream(self.den, rate)
            self.rate = rate
            if rate:
                node.info["latency_s"] = f"{self.den.steady_latency_samples / rate:.3f}"
        x = np.column_stack([msg.stack(*IMU_GYRO), msg.stack(*IMU_ACCEL)])
        self.pending = np.concatenate([self.pending, x])
        self.out.take(msg, len(x))
        breaks = self.stream.n_breaks
        t, y = self.stream.process(msg["sensor_time_ns"], x)
        if self.stream.n_breaks != breaks:
            node.count("denoiser_resets", self.stream.n_breaks - breaks)
            node.warn(f"de-noiser restarted at a {self.stream.last_break['reason']} in sensor time")
        self.emit(msg, t, y)
        self.last = msg
        node.processing_time(time.perf_counter() - t0)

    def emit(self, msg, t, y):
        if not len(t):
            return
        removed = self.pending[:len(t)] - y
        self.pending = self.pending[len(t):]
        if self.out.emit(msg, t, y):
            self.node.plot("removed", t, removed, names=[f"{n} removed" for n in IMU_GYRO + IMU_ACCEL])

    def on_end(self):
        node = self.node
        if self.stream is not None:
            self.emit(self.last, *self.stream.flush())
            node.counters["repaired_samples"] = int(self.den.n_replaced)
        d = self.den
        node.info["summary"] = (f"{node.params['wavelet']} level {d.level}, {node.params['threshold']} "
                                f"{node.params['mode']} threshold; block {d.block}, hop {d.hop}")
