"""What the spectrum draws in Rerun, under ``/<node>/``: ``spectrogram`` (a tensor frequency x
segment x axis of log10 PSD, in tiles of ``spectrogram_rows`` segments, each segment logged
once), ``psd/gyro`` and ``psd/accel`` (line strips of (f Hz, log10 PSD) per axis, the
vibration lines as labelled points), ``band_edge`` (Hz per axis), a text line per report,
``vibration`` (ArduPilot's level per accelerometer axis, m/s^2, at each batch's end) and
``dominant_hz`` (each report's strongest line of the gyro and of the accelerometer, Hz)."""

import numpy as np

from imuflow.msg.imu import ACCEL, AXES, GYRO

AXIS_COLORS = [[230, 60, 60], [60, 170, 60], [60, 90, 230]]


class SpectrumViews:
    def __init__(self, node):
        self.node = node
        self.enabled = node.rr is not None
        self.rows_per_tile = node.params["spectrogram_rows"]
        self.spectrogram = self.enabled and node.params["log_spectrogram"]
        self.tile = None           # spectrogram rows not logged yet: (nf, rows, 6)
        self.fill = 0
        self.n_tiles = 0
        self.t_row = None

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
            self.report(report)

    def add_row(self, t_ns, row):
        """A spectrogram row (log10 PSD, fs/2 at the top) into the tile; a full tile is logged
        (a tile of 32 x 513 x 6 float32 costs about 1 ms), and the very first row at once, so
        that Rerun's one-off set-up of tensor logging (about 40 ms) falls at the start."""
        if self.tile is None or self.tile.shape[0] != row.shape[0]:
            self.flush()
            self.tile = np.empty((row.shape[0], self.rows_per_tile, row.shape[1]), dtype=np.float32)
            self.fill = 0
        self.tile[::-1, self.fill] = np.log10(np.maximum(row, 1e-30))
        self.fill += 1
        self.t_row = t_ns
        if self.fill == self.rows_per_tile or self.n_tiles == 0:
            self.flush()

    def flush(self):
        rr = self.node.rr
        if rr is None or self.tile is None or not self.fill:
            return
        rr.set_time("sensor_time", duration=np.timedelta64(self.t_row, "ns"))
        rr.log(self.node.entity("spectrogram"),
               rr.Tensor(self.tile[:, :self.fill], dim_names=["frequency (fs/2 at top)", "segment", "axis"]))
        rr.reset_time()
        self.fill = 0
        self.n_tiles += 1

    def report(self, r):
        node, rr = self.node, self.node.rr
        node.plot("band_edge", np.array([r.t_ns]), r.band_edge_hz[None, :], names=list(AXES))
        dom = r.dominant()
        node.plot("dominant_hz", np.array([r.t_ns]),
                  np.array([[np.nan if dom[s] is None else dom[s][1] for s in ("gyro", "accel")]]),
                  names=["gyro", "accel"])
        rr.set_time("sensor_time", duration=np.timedelta64(r.t_ns, "ns"))
        for sensor, cols, first in (("gyro", GYRO, 0), ("accel", ACCEL, 3)):
            self.psd(r, sensor, cols, first)
        rr.log(node.entity("log"), rr.TextLog(r.text(), level="INFO"))
        rr.reset_time()

    def psd(self, r, sensor, cols, first):
        rr = self.node.rr
        f = r.f_hz[1:]                                   # the DC bin is detrended away
        logp = np.log10(np.maximum(r.psd[1:, first:first + 3], 1e-30))
        rr.log(self.node.entity(f"psd/{sensor}"),
               rr.LineStrips2D([np.column_stack([f, logp[:, i]]) for i in range(3)],
                               colors=AXIS_COLORS, labels=[c[-1] for c in cols]))
        pts, lab, col = [], [], []
        for i in range(3):
            for fr in r.peaks[first + i].f_hz:
                pts.append([fr, np.interp(fr, f, logp[:, i])])
                lab.append(f"{cols[i][-1]} {fr:.2f} Hz")
                col.append(AXIS_COLORS[i])
        rr.log(self.node.entity(f"psd/{sensor}/peaks"),
               rr.Points2D(np.array(pts).reshape(-1, 2), labels=lab or None, colors=col or None,
                           radii=[-4.0]))
