"""The A/B graph's stages in-process: each chain of the experiment as a wiring of the nodes of
``pipelines/paper-ab.yaml``, run with the very stage objects the services run.

Every stage (:mod:`imuflow.stages`: Prefilter, Denoise, AllanMonitor, Fusion, NavEval, driven by
:mod:`imuflow.stages.harness`) takes the params of its node in the graph over its manifest's
defaults (:data:`GRAPH`; nothing is copied here), so that a seed here gives the numbers
``imuflow run pipelines/paper-ab.yaml`` prints for that seed. The stages are fed the whole
flight in one batch; by their contract (a stream of batches equals the offline result) that
is what the services compute batch by batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import imuflow
from imuflow.experiment.environments import FS_HZ, OUTAGE_S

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


@dataclass(frozen=True)
class Chain:
    """A wiring of :data:`GRAPH`'s nodes between the simulated IMU and a fusion node (which
    takes the ``allan`` node's model when its ``noise`` input is wired)."""

    prefilter: bool
    wavelet: bool
    fusion: str          # node id: "ins_direct" or "ins_pre"
    label: str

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
}
"""Processing chains between the simulated IMU and the fusion."""


def _samples(t_ns, x, rate_hz=FS_HZ):
    from imuflow.imu import ImuSamples

    return ImuSamples(t_ns, x[:, :3], x[:, 3:], rate_hz=rate_hz, sensor_id="sim", frame="FRD")


def _through(stage_cls, params, t_ns, x):
    """A whole record through an IMU stage (the service's batches joined, the end flushed)."""
    from imuflow.stages import harness

    outs = harness.run(stage_cls, [("imu", _samples(t_ns, x))], params).outputs["imu"]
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


def run_chain(chain: str, t_ns, x, gnss, truth_sol, cache=None, fusion_params=None):
    """One chain on one flight: its pre-processing (cached by ``(prefilter, wavelet)``), the
    fusion (``fusion_params`` over its node's) and the evaluation. Returns (t_ns, x) fused, the
    fusion stage, errors, 1-sigma and the summary of :func:`evaluate_run`."""
    c = CHAINS[chain]
    key = (c.prefilter, c.wavelet)
    if cache is None or key not in cache:
        t, y = t_ns, x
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
