"""What a decoded stream is: its description, its per-sample flags, and its accumulator.

A stream is one sensor or one reference source (``imu0``, ``gnss1``, ``ref_simstate``); the
batch keys of each kind are listed in the package docstring (:mod:`imuflow.io.mavlink`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from imuflow.msg.flags import SampleFlag

# --- per-sample flags (uint32): the low bits are the schema's SampleFlag (imu.proto), the
# decoder's own start at bit 8
FLAG_CLIPPED = int(SampleFlag.CLIPPED)      #: a value at the sensor's range limit
FLAG_AFTER_GAP = int(SampleFlag.AFTER_GAP)  #: first sample after a gap or a reboot
FLAG_CLIPPED_GYRO = 1 << 8  #: a gyro axis at its range limit
FLAG_CLIPPED_ACCEL = 1 << 9  #: an accelerometer axis at its range limit
FLAG_TIME_INFERRED = 1 << 10  #: message without a time field: time inferred (AHRS2, SIMSTATE)
FLAG_REBOOT = 1 << 11       #: first sample of the stream after a detected vehicle reboot
FLAG_STALE = 1 << 12        #: HIGHRES_IMU fields_updated says gyro/accel were not all updated
FLAG_NO_FIX = 1 << 13       #: GNSS without a position fix (fix_type < 2); position NaN
FLAG_FALLBACK = 1 << 14     #: GNSS from GLOBAL_POSITION_INT: a fused estimate, not a fix
FLAG_ALT_MSL = 1 << 15      #: alt_m is MSL (the message gave no ellipsoid height)

COUNTER_NAMES = (
    "decoded", "bad_crc", "bad_data", "garbage_bytes", "signature_rejected", "unknown_types",
    "ignored", "other_source", "lost_packets", "backwards_time", "duplicates", "clipped", "nan",
    "reboots", "clock_wraps", "superseded", "unconvertible", "no_clock", "no_fix",
    "fallback_suppressed", "gaps", "samples_imu", "samples_gnss", "samples_reference", "samples_mag",
    "mag_absent", "bad_time",
)


@dataclass
class StreamInfo:
    """What a stream is: enough for a service to name and describe its output.

    Attributes
    ----------
    name : stream name (``imu0``, ``gnss1``, ``ref_simstate``, ...)
    kind : ``"imu"``, ``"gnss"``, ``"reference"`` or ``"mag"`` (DataFlash MAG; MAVLink carries
        the magnetometer in the IMU messages, the ``mag`` column of an ``imu`` batch)
    source : message type feeding it now (``RAW_IMU``, ``GPS_RAW_INT``, DataFlash ``IMU``, ...)
    instance : sensor instance number
    sensor_id : e.g. ``"mavlink:1:RAW_IMU"``, ``"dataflash:IMU[1]"``
    system_id, component_id : MAVLink source (None for DataFlash)
    clock : ``"boot"`` (vehicle time since boot, continued across reboots), ``"unix"``
        (``time_usec`` in Unix time) or ``"dataflash"`` (TimeUS since boot)
    label : a human sentence, e.g. why a fallback is one
    fallback : True for GNSS derived from a fused solution rather than a receiver
    truth : True for a simulator's truth (SIMSTATE)
    rate_hz : median sample rate of the samples emitted so far, Hz (0 before two samples)
    samples : samples emitted so far
    """

    name: str
    kind: str
    source: str
    instance: int = 0
    sensor_id: str = ""
    system_id: int | None = None
    component_id: int | None = None
    clock: str = "boot"
    label: str = ""
    fallback: bool = False
    truth: bool = False
    rate_hz: float = 0.0
    samples: int = 0


class Stream:
    """Accumulates one stream: raw rows from messages, converted chunks, held samples.

    A message handler appends the message's numbers as a row (cheap, per message); at a drain
    the rows become one numpy array, which the family's converter turns into SI ``chunks``
    (once per drain); ``held`` keeps what the reorder window still holds back.
    """

    __slots__ = ("info", "kind", "t", "arr", "fl", "rows", "has_raw", "chunks", "held",
                 "last_t", "max_t", "epoch", "priority", "dts")

    def __init__(self, info: StreamInfo):
        self.info = info
        self.kind = info.kind
        self.t: list[int] = []
        self.arr: list[int] = []
        self.fl: list[int] = []
        self.rows: list[tuple] = []
        self.has_raw = False             # holds RAW_IMU rows, whose units need the autopilot
        self.chunks: list[dict] = []
        self.held: dict | None = None
        self.last_t: int | None = None   # last emitted time
        self.max_t: int | None = None    # max time seen
        self.epoch = 0                   # the clock's boot epoch of the last row
        self.priority = 0                # of the IMU message feeding it (imu.MESSAGES)
        self.dts: deque = deque(maxlen=64)
