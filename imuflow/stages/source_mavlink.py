"""MAVLink telemetry or a flight log as a source stage, through the decoder of
:mod:`imuflow.io.mavlink`: ``imu``/``imu1``/``imu2``, ``mag`` (the magnetometer of IMU
instance 0: RAW_IMU / SCALED_IMU / HIGHRES_IMU ``xmag..``, DataFlash MAG), ``gnss``, ``truth``
(a simulator's SIMSTATE), ``reference`` (the autopilot's position estimate,
GLOBAL_POSITION_INT, its altitude above mean sea level) and ``attitude`` (the autopilot's
attitude estimate, ATTITUDE / DataFlash ATT)."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from imuflow.imu import ImuSamples, MagSamples
from imuflow.stages.base import Checked, ParamError, Report, stage_params
from imuflow.stages.source import Pacer, Source, SourceBatch

__all__ = ["MavlinkSource", "MavlinkParams", "IMU_OUTPUTS"]


@dataclass(frozen=True)
class MavlinkParams:
    """The ``source_mavlink`` service's params (services/source_mavlink/service.yaml)."""

    url: str
    baud: int
    rate_hz: float
    request_streams: bool
    link_timeout_s: float
    duration_s: float
    speed: float
    signing_key: str
    signing_key_file: str
    reorder_window_s: float
    autopilot: str
    system_id: int


IMU_OUTPUTS = {"imu0": "imu", "imu1": "imu1", "imu2": "imu2"}
"""Decoder stream -> output of the IMU instances."""

FORGED_WARNING_PERIOD_S = 10.0
"""Packets with a forged signature are warned about at most this often (wall clock), s."""

_ALL_INTERFACES = ("0.0.0.0", "::", "")


def read_signing_key(params: MavlinkParams) -> str:
    """The signing key: ``signing_key``, or the first line of ``signing_key_file``, which only
    its owner may read (mode 0600 or stricter, as ssh requires of a private key); "" for none."""
    path = params.signing_key_file
    if not path:
        return params.signing_key
    if params.signing_key:
        raise ParamError("signing_key_file", "give signing_key or signing_key_file, not both")
    try:
        mode = os.stat(path).st_mode & 0o777
        if mode & 0o077:
            raise ParamError("signing_key_file", f"{path} may be read by others than its owner "
                                                 f"(mode {mode:o}): chmod 600 {path}")
        with open(path, encoding="utf-8") as f:
            key = f.readline().strip()
    except OSError as e:
        raise ParamError("signing_key_file", f"cannot read {path}: {e.strerror}") from None
    if not key:
        raise ParamError("signing_key_file", f"{path}: the first line is empty; it holds the key "
                                             "(64 hex digits or a passphrase)")
    return key


def check_url(url: str) -> None:
    """Refuse what this source cannot read but another can (a PX4 ULog), by field."""
    if url.lower().endswith(".ulg"):
        raise ParamError("url", f"{url} is a PX4 ULog flight log, not MAVLink; source_mavlink "
                                "reads links and .tlog / DataFlash .bin files: read it with "
                                "the source_ulog service (service: source_ulog, params: "
                                f"{{path: {url}}})")


class MavlinkSource(Checked, Source):
    """MAVLink telemetry or a flight log as ``imu``/``imu1``/``imu2``, ``mag``, ``gnss``,
    ``truth`` (SIMSTATE), ``reference`` (GLOBAL_POSITION_INT) and ``attitude`` (ATTITUDE)
    outputs; the last three are navigation states of the kind :attr:`NAV_KINDS` names.

    A file is read as fast as ``speed`` allows; a live link is polled until ``duration_s``
    (0: until :meth:`stop`). The faults of a live link (silence, a TCP connection the vehicle
    closed, an autopilot reboot) end nothing: each is counted (``link_lost``, ``reconnects``,
    ``reboots``) and warned about once, and the link recovers by itself (see
    :mod:`imuflow.io.mavlink.link`). GLOBAL_POSITION_INT stands in for GNSS (flagged
    ``fallback``) only while no receiver message has come.

    It follows one vehicle: ``system_id``, or (0) the first system to send, named in
    ``info["vehicle"]``; IMU and GNSS from any other system are counted
    (``mav_other_source_sensor``) and warned about once per system, naming it. With a signing
    key, packets with a forged signature are refused without locking the genuine ones out
    (:mod:`imuflow.io.mavlink.signing`), counted (``mav_bad_signatures``) and warned about.
    A link listening on every interface (``udpin:0.0.0.0:...``) is warned about.
    """

    OUTPUTS = ("imu", "imu1", "imu2", "mag", "gnss", "truth", "reference", "attitude")
    NAV_KINDS = {"truth": "truth", "reference": "reference", "attitude": "reference"}
    """Navigation outputs -> the NavState ``kind`` they carry: a simulator's truth, or an
    estimate of the autopilot's (compared as a "difference", never as an "error")."""
    _NAV_STREAMS = {"ref_simstate": "truth", "ref_global_position_int": "reference",
                    "ref_attitude": "attitude"}

    def __init__(self, params: MavlinkParams, report=None):
        from imuflow.io import mavlink

        check_url(params.url)
        self.params = p = params
        self.report = report if report is not None else Report()
        self.is_file = p.url.endswith((".tlog", ".bin", ".BIN"))
        kw = {"autopilot": p.autopilot, "system_id": p.system_id or None}
        if self.is_file:
            self.decoder = mavlink.MavlinkDecoder(**kw)
            if p.url.lower().endswith(".bin"):
                self._file = mavlink.read_dataflash(p.url, decoder=self.decoder)
            else:
                self._file = mavlink.read_tlog(p.url, decoder=self.decoder, chunk_messages=2000)
            self.link = None
        else:
            self.decoder = mavlink.MavlinkDecoder(reorder_window_s=p.reorder_window_s, **kw)
            self.link = mavlink.MavlinkLink(
                p.url, p.baud, decoder=self.decoder, rate_hz=p.rate_hz,
                request_streams=p.request_streams, link_timeout_s=p.link_timeout_s,
                signing_key=read_signing_key(p) or None)
            self._warn_open_interface()
        self.gnss_seen = False
        self._seen = {"lost": 0, "recovered": 0, "reconnects": 0, "reboots": 0, "followed": None,
                      "others": set(), "forged": 0}
        self._lost_at: float | None = None
        self._forged_warned_at: float | None = None

    @classmethod
    def from_params(cls, params=None, report=None) -> "MavlinkSource":
        return cls(stage_params(MavlinkParams, "source_mavlink", params), report)

    @classmethod
    def validate(cls, params=None) -> None:
        """What ``imuflow check`` verifies without opening the link or the file: the kind
        of file, and that a serial device is there (at run time the link waits for it)."""
        p = stage_params(MavlinkParams, "source_mavlink", params)
        url = p.url
        check_url(url)
        read_signing_key(p)
        device = url.split(",")[0]
        if device.startswith("/dev/") and not os.path.exists(device):
            import glob

            here = sorted(glob.glob("/dev/ttyUSB*") + glob.glob("/dev/ttyACM*") +
                          glob.glob("/dev/serial/by-id/*"))
            raise ParamError("url", f"no such serial device: {device}; serial ports here: "
                                    f"{', '.join(here) if here else 'none'}")

    def _warn_open_interface(self) -> None:
        """A link listening on every interface was named so in the pipeline (the default is
        loopback): say once what that exposes."""
        from imuflow.io.mavlink.endpoint import parse_endpoint

        ep = parse_endpoint(self.params.url)
        if ep.scheme in ("udpin", "tcpin") and ep.host in _ALL_INTERFACES:
            self.report.warn(
                f"{self.params.url} listens on every network interface: any host that reaches "
                f"this machine on port {self.link.address[1] if self.link.address else ep.port} "
                "can send MAVLink to it"
                + ("" if self.link.signing else ", and without a signing key nothing "
                   "authenticates the packets")
                + "; name the interface's address (udpin:192.168.1.10:14550) to listen on one")

    def batches(self):
        if self.link is None:
            pacer = Pacer(self.params.speed)
            for batches in self._file:
                if self.stopping:
                    break
                ends = [int(b["t_ns"][-1]) for b in batches.values() if len(b["t_ns"])]
                if ends:
                    pacer.wait_until(max(ends), start_ns=min(ends))
                yield self._outputs(batches)
            yield self._outputs(self.decoder.drain(final=True))
        else:
            t_end = time.monotonic() + self.params.duration_s if self.params.duration_s else None
            while not self.stopping and (t_end is None or time.monotonic() < t_end):
                self.link.poll(0.02)
                yield self._outputs(self.link.drain())
                self._watch_link()
            yield self._outputs(self.link.drain(final=True))
            self._watch_link(final=True)
            self.link.close()
        self._counters()

    def _outputs(self, batches: dict) -> SourceBatch:
        streams = self.decoder.streams
        out = {}
        for name, b in batches.items():
            if not len(b["t_ns"]):
                continue
            info = streams.get(name)
            sensor_id = info.sensor_id if info else name
            rate = float(info.rate_hz or 0.0) if info else 0.0
            if name in IMU_OUTPUTS:
                # a file's arrival is when the replay sends it, not the log's (tlog) clock
                arrival = b["arrival_ns"] if self.link is not None else \
                    np.full(len(b["t_ns"]), time.time_ns(), dtype=np.int64)
                out[IMU_OUTPUTS[name]] = ImuSamples(
                    b["t_ns"], b["gyro"], b["accel"], rate, sensor_id, "FRD", arrival,
                    b["flags"], b["temperature_c"])
                if name == "imu0" and "mag" in b:
                    has = np.isfinite(b["mag"]).all(axis=1)
                    if has.any():
                        out["mag"] = MagSamples(b["t_ns"][has], b["mag"][has], rate, sensor_id,
                                                "FRD", b["flags"][has])
            elif name == "mag0":
                out["mag"] = MagSamples(b["t_ns"], b["field"], rate, sensor_id, "FRD", b["flags"])
            elif name == "gnss0" or (name == "gnss_fallback" and not self.gnss_seen):
                self.gnss_seen |= name == "gnss0"
                out["gnss"] = dict(b, sensor_id=sensor_id, fallback=name == "gnss_fallback")
            elif name in self._NAV_STREAMS:
                out[self._NAV_STREAMS[name]] = b
            else:
                self.report.count(f"unpublished_{name}", len(b["t_ns"]))
        return SourceBatch(out)

    def _watch_link(self, final: bool = False) -> None:
        """One warning per fault event of the link since the last look (module docstring);
        ``final``: the last look, which warns about every forged packet not yet warned about."""
        link, seen, url = self.link, self._seen, self.params.url
        if link.lost_count > seen["lost"]:
            seen["lost"] = link.lost_count
            self._lost_at = time.monotonic()
            why = next((e[len("link lost: "):] for _, e in reversed(link.events)
                        if e.startswith("link lost: ")), "no packets")
            self.report.warn(f"link to {url} lost ({why}); waiting for it to come back")
        if link.recovered_count > seen["recovered"]:
            seen["recovered"] = link.recovered_count
            # a reconnection since the last recovery (it may come a look before the packets)
            how = " (TCP connection made again)" if link.reconnect_count > seen["reconnects"] else ""
            seen["reconnects"] = link.reconnect_count
            after = f" after {time.monotonic() - self._lost_at:.1f} s" if self._lost_at else ""
            self.report.warn(f"link to {url} recovered{after}{how}")
        dec = self.decoder
        if dec.reboots > seen["reboots"]:
            seen["reboots"] = dec.reboots
            before, after, t = dec.last_reboot
            self.report.warn(f"the autopilot rebooted: its boot time went back from "
                             f"{before / 1e9:.1f} s to {after / 1e9:.1f} s; sensor time continues "
                             f"at {t / 1e9:.1f} s, the first samples after it flagged REBOOT", t_ns=t)
        self._watch_sources(final)
        self.report.info["link"] = link.status()["state"]
        self._counters()

    def _watch_sources(self, final: bool) -> None:
        """Say which system is followed; warn (once per system) when another sends IMU or
        GNSS, naming it, and when packets with a forged signature are refused (at most once
        each FORGED_WARNING_PERIOD_S, and at the ``final`` look)."""
        link, seen = self.link, self._seen
        followed = link.followed
        why = "system_id" if self.params.system_id else \
            "the first to send; no system_id set: set it to follow only your vehicle"
        if followed is not None and seen["followed"] is None:
            seen["followed"] = followed
            self.report.info["vehicle"] = f"MAVLink system {followed[0]} component {followed[1]} ({why})"
            self.report.note(f"following MAVLink system {followed[0]} component {followed[1]} ({why})")
        for src, counts in link.other_sources.items():
            if src not in seen["others"]:
                seen["others"].add(src)
                what = ", ".join(sorted(counts))
                us = (f"system {followed[0]} component {followed[1]} ({why})" if followed else
                      f"system {self.params.system_id} (system_id), not heard yet")
                self.report.warn(f"MAVLink system {src[0]} component {src[1]} sends {what}, which "
                                 f"is not used: this source follows {us}; its messages are counted "
                                 f"(mav_other_source_sensor)")
        if link.other_sources:
            self.report.info["other_sources"] = "; ".join(
                f"system {s} component {c}: " + ", ".join(f"{n} {k}" for k, n in sorted(v.items()))
                for (s, c), v in sorted(link.other_sources.items()))
        forged = link.counters["bad_signatures"]
        now = time.monotonic()
        if forged > seen["forged"] and (final or self._forged_warned_at is None or
                                        now - self._forged_warned_at >= FORGED_WARNING_PERIOD_S):
            sys_id, comp = link.last_forged_source
            self.report.warn(f"{forged - seen['forged']} MAVLink packet(s) with a forged signature "
                             f"(not made with the signing key) refused, the latest naming system "
                             f"{sys_id} component {comp}; {forged} in all (mav_bad_signatures), "
                             "the genuine packets are still accepted")
            seen["forged"] = forged
            self._forged_warned_at = now

    def _counters(self) -> None:
        counters = self.link.counters if self.link is not None else self.decoder.counters
        c = self.report.counters
        for k, v in counters.items():
            c[f"mav_{k}"] = int(v)
        c["reboots"] = self.decoder.reboots
        if self.link is not None:
            c["link_lost"] = self.link.lost_count
            c["reconnects"] = self.link.reconnect_count
            c["mav_other_source_sensor"] = sum(sum(v.values())
                                               for v in self.link.other_sources.values())
        self.report.info["summary"] = (
            f"{c.get('mav_decoded', 0)} MAVLink messages decoded, bad CRC {c.get('mav_bad_crc', 0)}, "
            f"garbage bytes {c.get('mav_garbage_bytes', 0)}, clipped {c.get('mav_clipped', 0)}, "
            f"NaN {c.get('mav_nan', 0)}, backwards {c.get('mav_backwards_time', 0)}"
            + (f", impossible times {c['mav_bad_time']} (dropped)" if c.get("mav_bad_time") else "")
            + (f", IMU/GNSS from other systems {c['mav_other_source_sensor']} (not used)"
               if c.get("mav_other_source_sensor") else "")
            + (f", forged signatures {c['mav_bad_signatures']} (refused)"
               if c.get("mav_bad_signatures") else ""))

    def finish(self) -> None:
        self._counters()
