"""The flight simulator as a source stage: ``imu``, ``gnss`` and ``truth`` outputs, chunk by
chunk with the watermark of each chunk (:class:`imuflow.sim.scenario.Simulator`)."""

from __future__ import annotations

import time

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from imuflow.errors import UserInputError
from imuflow.imu import ImuSamples, RotorSpeed
from imuflow.ins.strapdown import NavSolution
from imuflow.stages.base import Checked, ParamError, Report, stage_params
from imuflow.stages.source import Pacer, Source, SourceBatch

__all__ = ["SimSource", "SimParams", "scenario_config", "truth_solution"]


@dataclass(frozen=True)
class SimParams:
    """The ``source_sim`` service's params (services/source_sim/service.yaml)."""

    scenario: str
    overrides: dict
    seed: int
    rate_hz: float
    duration_s: float
    batch: int
    speed: float
    truth_decimation: int


def scenario_config(p: SimParams) -> dict:
    """The simulator configuration of ``p``: a built-in scenario or a scenario file, with
    the overrides and the seed, rate, duration and truth decimation."""
    name = p.scenario
    if name.endswith((".yaml", ".yml")):
        path = Path(name)
        if not path.exists():
            raise ParamError("scenario", f"no scenario file {name}")
        cfg = yaml.safe_load(path.read_text()) or {}
    else:
        from imuflow.sim.scenario import BUILTIN_SCENARIOS

        if name not in BUILTIN_SCENARIOS:
            raise ParamError("scenario", f"unknown scenario {name!r}; accepted: "
                                         f"{', '.join(BUILTIN_SCENARIOS)}, or a .yaml scenario file")
        cfg = {"scenario": name}
    cfg.update(p.overrides or {})
    cfg["seed"] = p.seed
    if p.rate_hz:
        cfg["rate_hz"] = p.rate_hz
    if p.duration_s:
        cfg["duration_s"] = p.duration_s
    cfg["truth_decimation"] = p.truth_decimation
    return cfg


def truth_solution(truth: dict) -> NavSolution:
    """The simulator's truth dict as a NavSolution (with the true sensor biases)."""
    n = len(truth["t_ns"])
    bias = {k: np.broadcast_to(truth[k], (n, 3)) for k in ("gyro_bias", "accel_bias") if k in truth}
    return NavSolution(truth["t_ns"], truth["lat_rad"], truth["lon_rad"], truth["alt_m"],
                       truth["vel_ned"], truth["quat"], bias.get("gyro_bias"), bias.get("accel_bias"))


class SimSource(Checked, Source):
    """The flight simulator as a source: ``imu``, ``gnss`` and ``truth`` outputs, and the motor
    speed on ``rotor`` when the scenario has rotor vibration."""

    OUTPUTS = ("imu", "gnss", "truth", "rotor")

    def __init__(self, params: SimParams, report=None):
        from imuflow.sim.scenario import Simulator

        self.params = params
        self.report = report if report is not None else Report()
        try:
            self.sim = Simulator(scenario_config(params))
        except ValueError as e:
            raise UserInputError(f"scenario: {e}") from None
        self.rate = self.sim.config.rate_hz
        self.report.info["scenario"] = params.scenario
        self.report.info["samples"] = str(self.sim.n_samples)
        self.samples = self.fixes = 0

    @classmethod
    def from_params(cls, params=None, report=None) -> "SimSource":
        return cls(stage_params(SimParams, "source_sim", params), report)

    @classmethod
    def validate(cls, params=None) -> None:
        """The scenario (a built-in name, or a file) and its configuration, without simulating."""
        from imuflow.sim.scenario import ScenarioConfig

        p = stage_params(SimParams, "source_sim", params)
        cfg = scenario_config(p)
        if p.duration_s and cfg.get("scenario") not in ("paper", "static"):
            raise ParamError("duration_s", f"applies to the paper and static scenarios; "
                                           f"{p.scenario!r} sets its own length")
        try:
            ScenarioConfig.from_dict(cfg)
        except ValueError as e:
            raise ParamError("overrides" if p.overrides else "scenario", str(e)) from None

    def batches(self):
        pacer = Pacer(self.params.speed)
        for chunk in self.sim.chunks(self.params.batch / self.rate):
            if self.stopping:
                break
            imu = chunk["imu"]
            pacer.wait_until(int(imu["t_ns"][-1]), start_ns=int(imu["t_ns"][0]))
            # paced, a batch exists once its last sample does: that wall time is every sample's
            # arrival, so the stages downstream (and a sink) can state the latency
            arrival = (np.full(len(imu["t_ns"]), time.time_ns(), dtype=np.int64)
                       if self.params.speed > 0 else None)
            out = {"imu": ImuSamples(imu["t_ns"], imu["gyro"], imu["accel"], rate_hz=self.rate,
                                     sensor_id="sim", frame="FRD", flags=imu["flags"],
                                     arrival_ns=arrival),
                   # an empty fix table between fixes and in outages still advances the watermark
                   "gnss": dict(chunk["gnss"], sensor_id="sim")}
            if len(chunk["truth"]["t_ns"]):
                out["truth"] = truth_solution(chunk["truth"])
            if "rotor" in chunk:
                out["rotor"] = RotorSpeed(chunk["rotor"]["t_ns"], chunk["rotor"]["f_hz"], "sim")
            self.samples += len(imu["t_ns"])
            self.fixes += len(chunk["gnss"]["t_ns"])
            yield SourceBatch(out, chunk["t_end_ns"] - 1)

    def finish(self) -> None:
        self.report.info["summary"] = (f"simulated {self.samples} samples ({self.rate:g} Hz), "
                                       f"{self.fixes} GNSS fixes")
        clipped = self.sim.imu_model.clipped_count
        if any(c.any() for c in clipped.values()):
            # a value held at the range limit is not the input: say how often
            self.report.info["clipped"] = ", ".join(
                f"{sensor} {'/'.join(str(int(v)) for v in c)}" for sensor, c in clipped.items())
            self.report.warn(f"values at the sensor's range limit (x/y/z): {self.report.info['clipped']}")
