"""IMU and magnetometer samples as the library's stages pass them: one batch of a stream, SI.

:class:`ImuSamples` is the value a source produces and the prefilter, the de-noiser, the
spectrum, the Allan monitor and the fusion consume. It is the library's side of the
``ImuBatch`` message (``schemas/imuflow/v1/imu.proto``); :mod:`imuflow.msg.imu` converts
between the two. :class:`MagSamples` is the same for a magnetometer (``MagBatch``,
:mod:`imuflow.msg.mag`), in tesla. Conventions: sensor time int64 ns, body frame FRD, gyro in rad/s, specific
force in m/s^2 (CONTRIBUTING.md, style).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ImuSamples", "MagSamples", "RotorSpeed"]


@dataclass
class ImuSamples:
    """A batch of IMU samples of one stream.

    Attributes
    ----------
    t_ns : ndarray (n,) int64
        Sensor time of each sample, ns.
    gyro : ndarray (n, 3)
        Angular rate about the body axes, rad/s.
    accel : ndarray (n, 3)
        Specific force along the body axes, m/s^2.
    rate_hz : float
        Nominal sample rate the sensor states, Hz; 0 when unknown.
    sensor_id : str
        Which sensor (``"sim"``, ``"mavlink:1:RAW_IMU"``, ...).
    frame : str
        Body frame name (``"FRD"``).
    arrival_ns : ndarray (n,) int64 or None
        Wall clock (Unix ns) when each sample reached the pipeline, for latency.
    flags : ndarray (n,) uint32 or None
        Per-sample :class:`imuflow.msg.flags.SampleFlag` bits.
    temperature_c : ndarray (n,) or None
        Sensor temperature, degrees Celsius.
    """

    t_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    rate_hz: float = 0.0
    sensor_id: str = ""
    frame: str = "FRD"
    arrival_ns: np.ndarray | None = None
    flags: np.ndarray | None = None
    temperature_c: np.ndarray | None = None

    def __post_init__(self):
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64)
        n = self.t_ns.shape[0]
        self.gyro = np.asarray(self.gyro, dtype=np.float64).reshape(n, 3)
        self.accel = np.asarray(self.accel, dtype=np.float64).reshape(n, 3)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def x(self) -> np.ndarray:
        """Gyro then accel as one (n, 6) array: the six channels a DSP stage filters."""
        return np.column_stack([self.gyro, self.accel])

    def with_samples(self, t_ns, x, arrival_ns=None) -> "ImuSamples":
        """The same stream (rate, sensor, frame) with other samples: ``x`` (m, 6) gyro|accel.

        Per-sample flags and temperatures do not carry over (a filter's output sample is not
        the input sample they described).
        """
        x = np.asarray(x, dtype=np.float64).reshape(-1, 6)
        return ImuSamples(t_ns, x[:, :3], x[:, 3:], self.rate_hz, self.sensor_id, self.frame,
                          arrival_ns)

    def take(self, rows) -> "ImuSamples":
        """The samples at ``rows`` (a slice, indices or a mask), every per-sample array cut."""
        return ImuSamples(self.t_ns[rows], self.gyro[rows], self.accel[rows], self.rate_hz,
                          self.sensor_id, self.frame, *(None if a is None else a[rows] for a in
                                                        (self.arrival_ns, self.flags,
                                                         self.temperature_c)))


@dataclass
class MagSamples:
    """A batch of magnetometer samples of one sensor.

    Attributes
    ----------
    t_ns : ndarray (n,) int64
        Sensor time of each sample, ns.
    field : ndarray (n, 3)
        Magnetic flux density along the body axes, T (the Earth's is 25-65 uT).
    rate_hz : float
        Nominal sample rate, Hz; 0 when unknown.
    sensor_id, frame : str
    flags : ndarray (n,) uint32 or None
    """

    t_ns: np.ndarray
    field: np.ndarray
    rate_hz: float = 0.0
    sensor_id: str = ""
    frame: str = "FRD"
    flags: np.ndarray | None = None

    def __post_init__(self):
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64)
        self.field = np.asarray(self.field, dtype=np.float64).reshape(self.t_ns.shape[0], 3)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def take(self, rows) -> "MagSamples":
        """The samples at ``rows`` (a slice, indices or a mask)."""
        return MagSamples(self.t_ns[rows], self.field[rows], self.rate_hz, self.sensor_id,
                          self.frame, None if self.flags is None else self.flags[rows])


@dataclass
class RotorSpeed:
    """Rotation frequency of a vehicle's rotors (motors): the fundamental of their vibration.

    Attributes
    ----------
    t_ns : ndarray (n,) int64
        Sensor time of each sample, ns.
    f_hz : ndarray (n,)
        Rotation frequency, Hz (rev/s).
    source : str
        Where it comes from (``"sim"``, ``"esc:1"``).
    """

    t_ns: np.ndarray
    f_hz: np.ndarray
    source: str = ""

    def __post_init__(self):
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64)
        self.f_hz = np.asarray(self.f_hz, dtype=np.float64).reshape(self.t_ns.shape[0])

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])
