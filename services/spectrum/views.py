"""What the spectrum draws in Rerun, under ``/<node>/``: ``spectrogram/gyro`` and
``spectrogram/accel`` (figures: time in s against frequency in Hz, the PSD summed over the
sensor's three axes colour-mapped in dB with its colour bar, over the last ``SPECTROGRAM_S``
of segments, redrawn every ``spectrogram_rows`` segments), ``psd/gyro`` and ``psd/accel``
(figures: the Welch PSD per axis on a log axis against Hz, the vibration lines labelled),
``band_edge`` (Hz per axis), a text line per report, ``vibration`` (ArduPilot's level per
accelerometer axis, m/s^2, at each batch's end) and ``dominant_hz`` (each report's strongest
line of the gyro and of the accelerometer, Hz)."""

import numpy as np

from imuflow.msg.imu import ACCEL, AXES, GYRO
from imuflow.runtime.figure import AXIS_COLORS, TEXT, Figure, decade_range, nice_range

UNITS = {"gyro": "(rad/s)²/Hz", "accel": "(m/s²)²/Hz"}
SPECTROGRAM_S = 30.0
"""Sensor time a spectrogram figure spans (its newest segments)."""
MAX_COLUMNS = 400
DB_RANGE = 60.0
"""Colour scale: the strongest PSD down to this many dB below it."""
class SpectrumViews:
    def __init__(self, node):
        self.node = node
        self.enabled = node.rr is not None
        self.rows_per_tile = node.params["spectrogram_rows"]
        self.spectrogram = self.enabled and node.params["log_spectrogram"]
        self.cols_t: list = []      # segment mid times, ns
        self.cols: list = []        # (nf, 6) PSD rows
        self.fresh = 0
        self.f_hz = None

    def draw(self, update):
        if not self.enabled:
            return
        if self.spectrogram:
            for tm, r in zip(update.t_mid_ns, update.rows):
                self.add_row(int(tm), r)
        if update.vibration_t_ns is not None:
            self.node.plot("vibration", np.array([update.vibration_t_ns]),
                           update.vibration[None, :], names=["x", "y", "z"])
        for report in update.reports:
            self.f_hz = report.f_hz
            self.report(report)

    def add_row(self, t_ns, row):
        """A spectrogram column; every ``spectrogram_rows`` columns (and the very first) the
        figures are redrawn."""
        if self.cols and self.cols[-1].shape != row.shape:
            self.cols_t, self.cols = [], []
        self.cols_t.append(t_ns)
        self.cols.append(np.asarray(row, dtype=np.float32))
        while len(self.cols_t) > 2 and (t_ns - self.cols_t[0]) > SPECTROGRAM_S * 1e9:
            del self.cols_t[0], self.cols[0]
        self.fresh += 1
        if self.fresh >= self.rows_per_tile or len(self.cols) == 1:
            self.flush()

    def flush(self):
        rr = self.node.rr
        if rr is None or not self.cols or not self.fresh:
            return
        self.fresh = 0
        t = np.asarray(self.cols_t)
        cube = np.stack(self.cols, axis=1)                    # (nf, n, 6)
        step = max(1, cube.shape[1] // MAX_COLUMNS)
        cube, t = cube[:, ::step], t[::step]
        nf = cube.shape[0]
        fs2 = float(self.f_hz[-1]) if self.f_hz is not None and len(self.f_hz) == nf else float(nf - 1)
        rr.set_time("sensor_time", duration=np.timedelta64(int(t[-1]), "ns"))
        for sensor, first in (("gyro", 0), ("accel", 3)):
            self.spectrogram_figure(sensor, cube[:, :, first:first + 3].sum(axis=2), t, fs2)
        rr.reset_time()

    def spectrogram_figure(self, sensor, psd, t_ns, fs2):
        rr = self.node.rr
        db = 10 * np.log10(np.maximum(psd, 1e-30))
        top = float(np.nanmax(db)) if np.isfinite(db).any() else 0.0
        top = np.ceil(top / 10) * 10
        lo = top - DB_RANGE
        ts = (t_ns - t_ns[0]) / 1e9
        span = max(float(ts[-1]), 1e-3)
        fig = Figure(rr, self.node.entity(f"spectrogram/{sensor}"), (0.0, span), (0.0, fs2),
                     f"time (s) since {t_ns[0] / 1e9:.1f} s", "frequency (Hz)")
        fig.axes()
        fig.image("image", db[::-1], lo, top, "dB")   # fs/2 on top; the unit in the view's name

    def report(self, r):
        node, rr = self.node, self.node.rr
        node.plot("band_edge", np.array([r.t_ns]), r.band_edge_hz[None, :],
                  names=[a.replace("_", " ") for a in AXES],
                  colors=AXIS_COLORS + [tuple(int(v * 0.6) for v in c) for c in AXIS_COLORS])
        dom = r.dominant()
        node.plot("dominant_hz", np.array([r.t_ns]),
                  np.array([[np.nan if dom[s] is None else dom[s][1] for s in ("gyro", "accel")]]),
                  names=["gyro line (Hz)", "accel line (Hz)"])
        rr.set_time("sensor_time", duration=np.timedelta64(r.t_ns, "ns"))
        for sensor, cols, first in (("gyro", GYRO, 0), ("accel", ACCEL, 3)):
            self.psd(r, sensor, cols, first)
        rr.log(node.entity("log"), rr.TextLog(r.text(), level="INFO"))
        rr.reset_time()

    def psd(self, r, sensor, cols, first):
        f = r.f_hz[1:]                                   # the DC bin is detrended away
        p = np.maximum(r.psd[1:, first:first + 3], 1e-30)
        fig = Figure(self.node.rr, self.node.entity(f"psd/{sensor}"), nice_range(0.0, float(f[-1])),
                     decade_range(p[p > 1e-29]), "frequency (Hz)", f"Welch PSD ({UNITS[sensor]})",
                     y_log=True)
        fig.axes(legend=[(c.split("_")[-1], col) for c, col in zip(cols, AXIS_COLORS)])
        fig.lines("psd", [(f, p[:, i]) for i in range(3)], AXIS_COLORS, width=1.2, draw_order=2)
        pts, lab = [], []
        for i in range(3):
            for fr in r.peaks[first + i].f_hz:
                pts.append((fr, np.interp(fr, f, p[:, i])))
                lab.append(f"{cols[i][-1]} {fr:.1f} Hz")
        if pts:
            x, y = np.array(pts).T
            fig.points("peaks", x, y, TEXT, radius=3.0, labels=lab, draw_order=3)
