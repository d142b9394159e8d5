"""MAVLink and ArduPilot DataFlash decoding into SI numpy batches, file readers and a live link.

What it provides
----------------
- :class:`MavlinkDecoder` (:mod:`~imuflow.io.mavlink.decoder`): explicit-state decoder. Feed
  it pymavlink message objects (:meth:`~MavlinkDecoder.feed`), raw bytes
  (:meth:`~MavlinkDecoder.feed_bytes`) or tlog frames; :meth:`~MavlinkDecoder.drain` returns
  the accumulated samples per stream as dicts of numpy arrays, converted with numpy in one go
  (the per-message work is a few list appends). The messages of each family are read in
  their own module: :mod:`~imuflow.io.mavlink.imu`, :mod:`~imuflow.io.mavlink.gnss`,
  :mod:`~imuflow.io.mavlink.reference` and, for DataFlash columns,
  :mod:`~imuflow.io.mavlink.dataflash`.
- :func:`read_tlog` and :func:`read_dataflash` (:mod:`~imuflow.io.mavlink.files`): generators
  of such batches from a MAVLink ``.tlog`` or an ArduPilot DataFlash ``.bin``, in bounded
  memory (the files are read in chunks, never indexed whole).
- :class:`MavlinkLink` (:mod:`~imuflow.io.mavlink.link`): a live link (``udpin:``,
  ``udpout:``, ``tcp:``, ``tcpin:``, serial device with baud; link strings are parsed by
  :mod:`~imuflow.io.mavlink.endpoint`) that sends a ground-station HEARTBEAT at 1 Hz,
  requests the streams (MAV_CMD_SET_MESSAGE_INTERVAL, falling back to REQUEST_DATA_STREAM),
  reports link loss and recovery, counts bad CRCs and garbage bytes, and optionally verifies
  MAVLink 2 signing (:mod:`~imuflow.io.mavlink.signing`: the signature before the timestamp,
  so that a forged packet cannot lock the link out).

References: the MAVLink common and ardupilotmega message sets (mavlink.io/en/messages),
MAVLink 2 packet signing (mavlink.io/en/guide/message_signing.html), ArduPilot's
``LogStructure.h`` / ``AP_InertialSensor_Logging.cpp`` / ``AP_GPS`` log formats, and
ArduPilot's GCS_MAVLink stream groups for REQUEST_DATA_STREAM.

Streams and batch keys
----------------------
One stream per IMU instance (``imu0``, ``imu1``, ``imu2``), per GNSS receiver (``gnss0``,
``gnss1``), one labelled fallback (``gnss_fallback``) and one per reference source
(``ref_attitude``, ``ref_attitude_quaternion``, ``ref_ahrs2``, ``ref_simstate``,
``ref_global_position_int``: the autopilot's position estimate).
:attr:`MavlinkDecoder.streams` holds a :class:`StreamInfo` per stream (kind, source message,
instance, sensor id, clock, label).

- ``imu``: ``t_ns`` int64 (n,) sensor time; ``arrival_ns`` int64 (n,) Unix ns when the message
  reached us (tlog timestamp or wall clock); ``gyro`` (n, 3) rad/s; ``accel`` (n, 3) m/s^2
  (specific force); ``temperature_c`` (n,) degC, NaN if not reported; ``flags`` uint32 (n,);
  from MAVLink also ``mag`` (n, 3) T, the magnetometer the message carries (NaN where it has
  none: ``xmag .. zmag`` all 0, ArduPilot's "no compass", counted ``mag_absent``).
- ``mag`` (DataFlash MAG, MAG2, MAG3: streams ``mag0`` ..): ``t_ns``, ``arrival_ns``,
  ``field`` (n, 3) T in the body frame, ``flags``.
- ``gnss``: ``t_ns``, ``arrival_ns``; ``lat_deg``, ``lon_deg`` (n,) degrees; ``alt_m`` (n,)
  height above the WGS-84 ellipsoid when the message carries it, otherwise MSL altitude with
  :data:`FLAG_ALT_MSL` set; ``alt_msl_m`` (n,) MSL altitude, m; ``alt_ellipsoid_m`` (n,)
  the ellipsoidal height where the message gives one (GPS_RAW_INT ``alt_ellipsoid``), else NaN
  (DataFlash GPS has MSL only): :mod:`imuflow.msg.gnss` states the datum from these;
  ``vel_ned`` (n, 3) m/s (down is NaN when the source gives only ground speed and course); ``h_acc_m``, ``v_acc_m`` m and
  ``s_acc_mps`` m/s 1-sigma accuracies (NaN if unknown); ``hdop``, ``vdop`` (NaN if unknown);
  ``fix_type`` int8 (GPS_FIX_TYPE: 0/1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK fixed;
  -1 for the fallback, which is not a receiver fix); ``num_sats`` int16 (-1 unknown);
  ``flags``. Without a fix (fix_type < 2) the position is NaN and :data:`FLAG_NO_FIX` is set.
- ``reference``: ``t_ns``, ``arrival_ns``; ``quat`` (n, 4) [w, x, y, z] rotating body to NED
  (made from Euler angles it has the sign of the half-angle product, so ``w`` may be negative);
  ``euler`` (n, 3) roll, pitch, yaw in rad (ZYX); ``gyro`` (n, 3) body rate rad/s; ``accel``
  (n, 3) specific force m/s^2 (SIMSTATE only); ``lat_deg``, ``lon_deg`` (SIMSTATE, AHRS2,
  GLOBAL_POSITION_INT); ``alt_m`` height above the ellipsoid (no MAVLink reference gives it);
  ``alt_msl_m`` (AHRS2, GLOBAL_POSITION_INT); ``vel_ned`` (n, 3) m/s (GLOBAL_POSITION_INT);
  ``flags``. A quantity a source does not give is NaN.

Units (converted here and only here, through :mod:`imuflow.units`)
-------------------------------------------------------------------
========================  ==============================================================
HIGHRES_IMU               m/s^2, rad/s, degC already (floats)
SCALED_IMU/2/3            mG, mrad/s, cdegC (0 = no temperature)
RAW_IMU, ArduPilot        mG, mrad/s, cdegC: ArduPilot fills RAW_IMU with the same scaled
                          values as SCALED_IMU (GCS_MAVLink ``send_raw_imu``); xmag.. milligauss
HIGHRES_IMU, SCALED_IMU*  xmag.. gauss (HIGHRES_IMU), milligauss (SCALED_IMU*)
RAW_IMU, PX4 / generic    raw ADC counts of unknown scale: *not convertible*. Samples are
                          dropped and counted (``unconvertible``) unless ``raw_imu_scale``
                          gives (rad/s per count, m/s^2 per count)
GPS_RAW_INT / GPS2_RAW    lat/lon 1e-7 deg, alt and alt_ellipsoid mm, vel cm/s, cog cdeg,
                          eph/epv DOP*100, h_acc/v_acc mm, vel_acc mm/s (0 = unknown)
GLOBAL_POSITION_INT       lat/lon 1e-7 deg, alt mm MSL, vx/vy/vz cm/s NED, hdg cdeg (the
                          autopilot's estimate: a reference, and the GNSS fallback)
ATTITUDE / AHRS2          rad, rad/s; AHRS2 lat/lng 1e-7 deg (0, 0 = none), altitude m
SIMSTATE                  rad, m/s^2, rad/s, lat/lng 1e-7 deg (a simulator's truth)
DataFlash IMU             GyrX.. rad/s, AccX.. m/s^2, T degC, TimeUS us
DataFlash GPS / GPA       Lat/Lng deg (format 'L'), Alt m ('e'), Spd m/s, GCrs deg, VZ m/s
                          (down), HAcc/VAcc m, SAcc m/s ('C'); ATT Roll/Pitch/Yaw deg
DataFlash MAG             MagX/Y/Z milligauss
========================  ==============================================================

The autopilot is taken from the HEARTBEAT of the followed source (``autopilot`` field:
3 ArduPilot, 12 PX4, anything else generic) unless configured. RAW_IMU that arrives before
any HEARTBEAT (the first message of ArduPilot tlogs is often RAW_IMU) is held, unconverted,
until the HEARTBEAT says which autopilot it is (at most ``max_pending_raw`` samples).

Body frame
----------
MAVLink's IMU messages and ArduPilot's DataFlash IMU are in the vehicle body frame of the
autopilot, which is FRD (x forward, y right, z down) for both ArduPilot and PX4, the frame
imuflow uses: no rotation is applied. The accelerometer gives specific force, so a level
vehicle at rest reads about (0, 0, -9.8) m/s^2 (checked on the real SITL log in the tests).

Time
----
Sensor time comes from the vehicle clock: ``time_usec`` (us since boot, or since the Unix epoch
when larger than 1e15 us, as the MAVLink spec allows) or ``time_boot_ms`` (uint32 ms since
boot). One clock per followed source: ``time_boot_ms`` is unwrapped at 2^32 ms (49.7 days) by
taking the step modulo 2^32 nearest to the last time (``clock_wraps``); a step back by more
than ``reboot_backstep_s`` is a reboot (``reboots``): the time axis continues from the last
time plus the arrival-time gap, and the stream's next sample carries :data:`FLAG_REBOOT` and
:data:`FLAG_AFTER_GAP`. AHRS2 and SIMSTATE carry no time: they get the time of the latest timed
non-GNSS message (any message with ``time_boot_ms`` counts) plus the arrival-time difference
(:data:`FLAG_TIME_INFERRED`); when packets arrive together (one TCP read) and the timed message
before one was lost, two can get the same time and the later is dropped as a duplicate. Limits
of the clock rules: a reboot less than ``reboot_backstep_s`` after the previous boot's last
time is not seen (its samples are dropped as going backwards until the time passes the old
one), and a vehicle that sends only ``time_boot_ms`` and reboots after more than 24.8 days of
uptime looks like a forward jump. Within each
stream, samples are put in time order inside a reorder window (``reorder_window_s``: telemetry
radios and networks deliver bursts late, as in the shared SITL log where a 1.4 s old burst
arrives late); a sample older than what was already emitted is dropped and counted
(``backwards_time``), a repeated time is dropped and counted (``duplicates``).

Faults (all counted in :attr:`MavlinkDecoder.counters`, none fatal)
--------------------------------------------------------------------
``bad_crc``, ``garbage_bytes`` (bytes skipped while looking for a packet start; a stray 0xFD
or 0xFE inside garbage starts a bogus frame that is then counted as ``bad_crc`` or
``bad_data``), ``signature_rejected``, ``unknown_types`` (message ids not in the dialect),
``ignored`` (known types imuflow does not use), ``other_source``, ``lost_packets`` (from
sequence-number gaps), ``backwards_time``, ``duplicates``, ``clipped`` (samples with a value
at the range limit: ``|x| >= clip_fraction * range``, ArduPilot's 15.5 g of 16 g rule, or an
int16 at its extreme; flagged, kept), ``nan`` (NaN/Inf samples, dropped), ``reboots``,
``clock_wraps``, ``superseded`` (a lower-priority message for an IMU instance that a better
one already feeds: HIGHRES_IMU > SCALED_IMU* > RAW_IMU), ``unconvertible``, ``no_clock``,
``no_fix``, ``fallback_suppressed``.
"""

from imuflow.io.mavlink.decoder import MavlinkDecoder
from imuflow.io.mavlink.dialect import DIALECT
from imuflow.io.mavlink.endpoint import LinkError
from imuflow.io.mavlink.files import (DATAFLASH_TYPES, MissingFileError, concat_batches,
                                      iter_dataflash, iter_tlog_frames, read_dataflash, read_tlog)
from imuflow.io.mavlink.link import (DEFAULT_MESSAGES, GNSS_MESSAGES, IMU_MESSAGES,
                                     REFERENCE_MESSAGES, MavlinkLink)
from imuflow.io.mavlink.signing import SignatureCheck, setup_signing, signing_key
from imuflow.io.mavlink.streams import (COUNTER_NAMES, FLAG_AFTER_GAP, FLAG_ALT_MSL, FLAG_CLIPPED,
                                        FLAG_CLIPPED_ACCEL, FLAG_CLIPPED_GYRO, FLAG_FALLBACK,
                                        FLAG_NO_FIX, FLAG_REBOOT, FLAG_STALE, FLAG_TIME_INFERRED,
                                        StreamInfo)

__all__ = [
    "MavlinkDecoder", "StreamInfo", "COUNTER_NAMES",
    "FLAG_CLIPPED", "FLAG_AFTER_GAP", "FLAG_CLIPPED_GYRO", "FLAG_CLIPPED_ACCEL",
    "FLAG_TIME_INFERRED", "FLAG_REBOOT", "FLAG_STALE", "FLAG_NO_FIX", "FLAG_FALLBACK",
    "FLAG_ALT_MSL",
    "read_tlog", "read_dataflash", "iter_tlog_frames", "iter_dataflash", "concat_batches",
    "DATAFLASH_TYPES", "MissingFileError",
    "MavlinkLink", "LinkError", "signing_key", "setup_signing", "SignatureCheck", "DEFAULT_MESSAGES", "IMU_MESSAGES",
    "GNSS_MESSAGES", "REFERENCE_MESSAGES", "DIALECT",
]
