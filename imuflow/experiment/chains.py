"""The A/B graph's stages in-process: each chain of the experiment as a wiring of the nodes of
``pipelines/paper-ab.yaml``, run with the very stage objects the services run.

Every stage (:mod:`imuflow.stages`: Prefilter, Denoise, AllanMonitor, Fusion, NavEval, driven by
:mod:`imuflow.stages.harness`) takes the params of its node in the graph over its manifest's
defaults (:data:`GRAPH`; nothing is copied here), so that a seed here gives the numbers
``imuflow run pipelines/paper-ab.yaml`` prints for that seed. The stages are fed the whole
flight in one batch; by their contract (a stream of batches equals the offline result) that
is what the services compute batch by batch.

The sensor-rate chains (issue 15) put a front end before A or B, for the environments sampled
at :data:`imuflow.experiment.environments.SENSOR_RATE_HZ`: the ``decimate`` stage to the
paper's 100 Hz, naive (every 10th sample, :data:`NAIVE`) or through the paper's optimal FIR
as anti-alias filter (:data:`DECIMATE`), and optionally before it the ``prefilter`` stage at
1 kHz as a dynamic notch that follows the simulator's rotor speed (:data:`NOTCH`), as
``pipelines/vibration-1khz.yaml`` wires them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import imuflow
from imuflow.experiment.environments import FS_HZ, OUTAGE_S, SENSOR_RATE_HZ

PACKAGE = Path(imuflow.__file__).resolve().parent
GRAPH_FILE = PACKAGE / "pipelines" / "paper-ab.yaml"
"""The A/B graph whose nodes' params the experiment runs."""


def _graph():
    from imuflow.runtime import graph

    return graph.load(GRAPH_FILE)


GRAPH = _graph()
"""``pipelines/paper-ab.yaml``, checked, every node's params over its manifest's defaults."""


def node_params(node: str) -> dict:
    """The params of node ``node`` of :data:`GRAPH`."""
    return dict(GRAPH.nodes[node].params)


PREFILTER = node_params("lpf")
WAVELET = node_params("wden")
FUSION = node_params("ins_pre")
"""``prefilter``, ``wavelet_denoise`` and (pre-processed) ``gnss_fusion`` params of the graph."""
PRIOR_MODEL = Path(node_params("allan")["prior"])
"""The Allan model the ``allan`` node publishes as its prior (the graph resolves it relative to
the pipeline file)."""


DECIMATE = {"rate_hz": FS_HZ, "mode": "fir", "fs_hz": SENSOR_RATE_HZ}
"""The ``decimate`` stage's params of the FIR front end over its manifest's defaults (passband
40 Hz, stopband at the 50 Hz output Nyquist frequency, 60 dB, Parks-McClellan)."""
NAIVE = {"rate_hz": FS_HZ, "mode": "naive", "fs_hz": SENSOR_RATE_HZ}
"""The ``decimate`` stage's params of the naive front end: every 10th sample, unfiltered."""
NOTCH = {"notch_mode": "dynamic", "notch_harmonics": 2, "notch_q": 5.0, "notch_min_hz": 50.0,
         "notch_max_hz": 450.0, "passband_hz": 300.0, "stopband_hz": 400.0, "attenuation_db": 40.0,
         "fs_hz": SENSOR_RATE_HZ}
"""The ``prefilter`` stage's params of the dynamic notch at 1 kHz: notches at the rotor speed
and twice it (Q 5), a low-pass wide open (300 Hz passband) so that only the notches act."""


@dataclass(frozen=True)
class Chain:
    """A wiring of :data:`GRAPH`'s nodes between the simulated IMU and a fusion node (which
    takes the ``allan`` node's model when its ``noise`` input is wired), after an optional
    sensor-rate front end: ``decimate`` ``"naive"`` or ``"fir"`` (:data:`NAIVE`,
    :data:`DECIMATE`), with ``notch`` the dynamic notch (:data:`NOTCH`) before it."""

    prefilter: bool
    wavelet: bool
    fusion: str          # node id: "ins_direct" or "ins_pre"
    label: str
    decimate: str | None = None
    notch: bool = False

    @property
    def sensor_rate(self) -> bool:
        """True if the chain takes a sensor-rate IMU (it decimates)."""
        return self.decimate is not None

    @property
    def noise(self) -> str:
        """``"allan"`` if the fusion node takes the Allan model, else ``"datasheet"``."""
        return "allan" if "noise" in GRAPH.nodes[self.fusion].inputs else "datasheet"


CHAINS = {
    "A": Chain(False, False, "ins_direct", "direct: raw IMU, data-sheet noise model"),
    "A+allan": Chain(False, False, "ins_pre", "raw IMU, Allan noise model"),
    "lpf": Chain(True, False, "ins_pre", "prefilter only, Allan model"),
    "wden": Chain(False, True, "ins_pre", "wavelet only, Allan model"),
    "B": Chain(True, True, "ins_pre", "pre-processed: prefilter + wavelet, Allan model"),
    "naive-A": Chain(False, False, "ins_direct", "every 10th sample, then A", "naive"),
    "naive-B": Chain(True, True, "ins_pre", "every 10th sample, then B", "naive"),
    "fir-A": Chain(False, False, "ins_direct", "FIR decimation, then A", "fir"),
    "fir-B": Chain(True, True, "ins_pre", "FIR decimation, then B", "fir"),
    "fir+notch-A": Chain(False, False, "ins_direct", "dynamic notch + FIR decimation, then A", "fir", True),
    "fir+notch-B": Chain(True, True, "ins_pre", "dynamic notch + FIR decimation, then B", "fir", True),
}
"""Processing chains between the simulated IMU and the fusion."""


def _samples(t_ns, x, rate_hz=FS_HZ):
    from imuflow.imu import ImuSamples

    return ImuSamples(t_ns, x[:, :3], x[:, 3:], rate_hz=rate_hz, sensor_id="sim", frame="FRD")


def _through(stage_cls, params, t_ns, x, rate_hz=FS_HZ, before=()):
    """A whole record through an IMU stage (the service's batches joined, the end flushed);
    ``before``: ``(input, value)`` pairs fed first (what a dynamic notch follows)."""
    from imuflow.stages import harness

    script = [*before, ("imu", _samples(t_ns, x, rate_hz))]
    outs = harness.run(stage_cls, script, params).outputs["imu"]
    if not outs:
        return np.empty(0, np.int64), np.empty((0, x.shape[1]))
    return np.concatenate([o.t_ns for o in outs]), np.concatenate([o.x for o in outs])


def prefilter(t_ns, x, params=PREFILTER):
    """The ``lpf`` node on a whole record (n, 6): FIR, delay compensated in the timestamps.

    Returns (t_ns, x) with the samples the service emits (the last ``delay`` samples stay in
    the filter, as in the service, which does not flush a FIR).
    """
    from imuflow.stages import Prefilter

    return _through(Prefilter, params, t_ns, x)


def decimate(t_ns, x, params=DECIMATE):
    """The ``decimate`` stage on a whole sensor-rate record (n, 6): 1 kHz to 100 Hz, each
    output at the time of the input sample it is centred on (the end flushed)."""
    from imuflow.stages import Decimate

    return _through(Decimate, params, t_ns, x, SENSOR_RATE_HZ)


def notch(t_ns, x, rotor, params=NOTCH):
    """The ``prefilter`` stage as a dynamic notch at 1 kHz on a whole record (n, 6), following
    ``rotor`` (:class:`imuflow.imu.RotorSpeed`, fed before the IMU as the simulator sends it
    ahead of each batch's samples)."""
    from imuflow.stages import Prefilter

    return _through(Prefilter, params, t_ns, x, SENSOR_RATE_HZ, before=[("rotor", rotor)])


def front_end(chain: str, t_ns, x, rotor=None):
    """The sensor-rate front end of ``chain`` (notch, decimation) on a record; the record
    unchanged for a 100 Hz chain."""
    c = CHAINS[chain]
    if c.notch:
        if rotor is None:
            raise ValueError(f"chain {chain} follows a rotor speed: the environment has none")
        t_ns, x = notch(t_ns, x, rotor)
    if c.decimate:
        t_ns, x = decimate(t_ns, x, NAIVE if c.decimate == "naive" else DECIMATE)
    return t_ns, x


def wavelet(t_ns, x, params=WAVELET):
    """The ``wden`` node on a whole record (n, 6) (process, then flush at the end)."""
    from imuflow.stages import Denoise

    return _through(Denoise, params, t_ns, x)


def denoiser(params=WAVELET):
    """The ``wden`` node's StreamingDenoiser (block, hop and edge of the block scheme)."""
    from imuflow.stages import Denoise

    return Denoise.from_params(params).denoiser


_PRIOR: dict = {}


def prior_model() -> dict:
    """The model the ``allan`` node publishes at its start (its prior, dict form)."""
    if "model" not in _PRIOR:
        from imuflow.stages import AllanMonitor

        allan = node_params("allan")
        allan["prior"] = str(PRIOR_MODEL)
        _PRIOR["model"] = AllanMonitor.from_params(allan).start()
    return _PRIOR["model"]


def prior_term(axis: str, term: str) -> float:
    """One identified term of :func:`prior_model` (SI), e.g. ``prior_term("gyro_y", "B")``."""
    ax = next(a for a in prior_model()["axes"] if a["axis"] == axis)
    return float(ax["terms"][term]["value"])


def fuse(t_ns, gyro, accel, gnss: dict, node: str = "ins_pre", params=None):
    """The fusion node ``node`` offline: every fix, then its noise model if its ``noise``
    input is wired, then the IMU in one batch; ``params`` (dict) over the node's.

    Returns
    -------
    rows : NavOutput
        The rows the service publishes (``output_rate_hz``).
    fusion : Fusion
        The stage (``full_rate``: the solution at every IMU sample; ``ekf``).
    """
    from imuflow.imu import ImuSamples
    from imuflow.stages import Fusion, harness

    script = [("gnss", gnss)]
    if "noise" in GRAPH.nodes[node].inputs:
        script.append(("noise", prior_model()))
    script.append(("imu", ImuSamples(t_ns, gyro, accel, rate_hz=FS_HZ)))
    run = harness.run(Fusion, script, {**node_params(node), **(params or {})})
    from imuflow.ins.rows import NavRows

    outs = run.outputs["nav"]
    rows = NavRows(type(outs[0].solution).concatenate([o.solution for o in outs]),
                   np.concatenate([o.std for o in outs]), np.concatenate([o.flags for o in outs]))
    return rows, run.stage


def truth_solution(truth):
    """The simulator's truth as a NavSolution."""
    from imuflow.stages.source_sim import truth_solution as ts

    return ts(truth)


def evaluate_run(rows, truth_sol, outage_s=OUTAGE_S):
    """The ``eval_*`` node (``nav_eval``) on the published rows, plus the paper's figures.

    Returns
    -------
    err : NavErrors
        At the rows compared (those after the filter aligned, within the truth).
    std : ndarray (n, 15)
        The filter's own 1-sigma at those rows.
    summary : dict
        ``nav_eval``: the service's summary (its outages are every run of rows without an
        accepted fix for ``outage_s`` of the fusion, so gate rejections add some); and the
        paper's figures, with the GNSS validity *scheduled* by the scenario:
        ``rms_horizontal_gnss_m``, ``rms_ned_gnss_m``, ``rms_3d_gnss_m`` over the rows after
        ``settle_s`` outside the outage, and ``outage``: the error at the last row before the
        outage's end (before the first fix after it is applied) with ``ned_m``,
        ``horizontal_m``, ``d3_m``, ``sigma_ned_m`` (the filter's 1-sigma there) and
        ``end_s``.
    """
    from imuflow.ins import evaluate
    from imuflow.stages import NavEval, harness

    params = node_params("eval_pre")
    run = harness.run(NavEval.from_params(params, keep_rows=True),
                      [("truth", truth_sol), ("nav", rows)])
    ev = run.stage.evaluated
    err = evaluate.NavErrors.concatenate([e.errors for e in ev])
    std = np.concatenate([e.std for e in ev])
    ne = run.final
    e = np.column_stack([err.ned, err.vel])
    with np.errstate(invalid="ignore", divide="ignore"):
        nees = np.sum((e / std[:, :6]) ** 2, axis=1)
    rel = (err.t_ns - truth_sol.t_ns[0]) / 1e9
    ok = np.all(np.isfinite(err.ned), axis=1)
    valid = ok & (rel >= params["settle_s"]) & ~((rel > outage_s[0]) & (rel <= outage_s[1]))

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")

    s = {"nav_eval": {"rms_horizontal_gnss_m": ne["rms_horizontal_gnss_m"], "outages": len(ne["outages"]),
                      "mean_nees": ne.get("mean_nees")},
         "rms_horizontal_gnss_m": rms(err.horizontal[valid]), "rms_3d_gnss_m": rms(err.d3[valid]),
         "rms_ned_gnss_m": [rms(err.ned[valid, i]) for i in range(3)],
         "mean_nees": float(np.nanmean(nees[valid])) if valid.any() else float("nan"),
         "outage": None}
    end = np.flatnonzero(ok & (rel < outage_s[1]) & (rel > outage_s[0]))
    if end.size:
        i = int(end[-1])
        s["outage"] = {"end_s": float(rel[i]), "ned_m": [float(v) for v in err.ned[i]],
                       "horizontal_m": float(err.horizontal[i]), "d3_m": float(err.d3[i]),
                       "sigma_ned_m": [float(v) for v in std[i, :3]]}
    return err, std, s


def run_chain(chain: str, t_ns, x, gnss, truth_sol, cache=None, fusion_params=None, rotor=None):
    """One chain on one flight: its front end (:func:`front_end`, ``rotor`` the motor speed)
    and pre-processing (cached by :func:`cache_key`), the fusion (``fusion_params`` over its
    node's) and the evaluation. Returns (t_ns, x) fused, the fusion stage, errors, 1-sigma and
    the summary of :func:`evaluate_run`."""
    c = CHAINS[chain]
    key = cache_key(chain)
    if cache is None or key not in cache:
        front = key[:2] + (False, False)
        if cache is not None and front in cache:
            t, y = cache[front]
        else:
            t, y = front_end(chain, t_ns, x, rotor)
            if cache is not None:
                cache[front] = (t, y)
        if c.prefilter:
            t, y = prefilter(t, y)
        if c.wavelet:
            t, y = wavelet(t, y)
        if cache is not None:
            cache[key] = (t, y)
    else:
        t, y = cache[key]
    rows, fusion = fuse(t, y[:, :3], y[:, 3:], gnss, c.fusion, fusion_params)
    err, std, s = evaluate_run(rows, truth_sol)
    return t, y, fusion, err, std, s


def cache_key(chain: str) -> tuple:
    """``(decimate, notch, prefilter, wavelet)`` of ``chain``: chains with the same key feed
    the fusion the same IMU."""
    c = CHAINS[chain]
    return (c.decimate, c.notch, c.prefilter, c.wavelet)
