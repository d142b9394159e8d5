"""One simulated flight through a named variant, in-process, with the services' own stages.

The experiment of Ma, Zheng & Wu 2007, section 5 (Fig. 7): the paper's flight (120 E, 40 N,
5000 m, due north at 300 m/s for 300 s, GNSS at 1 Hz lost from 120 s to 150 s) through

- (A) *direct Kalman integration*: the raw IMU into the GNSS/INS filter with the data-sheet
  noise model (:func:`imuflow.ins.noise.datasheet`), and
- (B) *pre-processed*: the optimal FIR low-pass, Donoho wavelet de-noising, and the filter
  with the Allan-identified model (the prior the ``allan`` node publishes, identified on a
  simulated 7 h static record),

plus the chains in between (:data:`CHAINS`) and several IMU environments
(:data:`ENVIRONMENTS`). A *variant* is ``"<environment>/<chain>"``.

Every stage is the very object its service runs (:mod:`imuflow.stages`: Prefilter, Denoise,
AllanMonitor, Fusion, NavEval, driven by :mod:`imuflow.stages.harness`), with the params of
its node in ``pipelines/paper-ab.yaml`` over its manifest's defaults (:data:`GRAPH`; nothing
is copied here), so that a seed here gives the numbers ``imuflow run pipelines/paper-ab.yaml``
prints for that seed. A chain is a wiring of that graph's nodes (:class:`Chain`). The stages
are fed the whole flight in one batch; by their contract (a stream of batches equals the
offline result) that is what the services compute batch by batch.

The stated rules (nothing tuned to the paper's numbers; the same for every run): the stages'
params are those of the A/B graph, which are the default pipeline's (passband 10 Hz = the
upper edge of the motion band assumed for an aircraft, stopband 20 Hz, 0.1 dB ripple, 60 dB,
Parks-McClellan, linear phase; db5, level 4 (the middle of the paper's 3-5), universal
threshold, soft; the ``gnss_fusion`` and ``nav_eval`` defaults); vibration
(:data:`VIBRATION`): 1 deg/s RMS per gyro axis and 0.1 g RMS per accelerometer axis, half the
power in one sinusoidal line and half in a 20 Hz wide random band around it; "above the
motion band": line at 30 Hz, band 25-45 Hz (between the prefilter's 20 Hz stopband edge and
the 50 Hz Nyquist frequency); "aliased into the band": line at 95 Hz (folds to 5 Hz), band
90-110 Hz (folds onto 0-10 Hz); applied before sampling with no anti-alias filter, as a MEMS
without one sees it.

Also here: the free-inertial references (:func:`free_inertial`, a strapdown run over the
outage from the true state) and their closed forms (:func:`free_inertial_closed_form`), and
:func:`run_experiment`, which runs seeds in parallel processes.

Units: SI; times int64 ns inside, seconds in the results.
"""

from __future__ import annotations

import fnmatch
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import imuflow

PACKAGE = Path(imuflow.__file__).resolve().parent
GRAPH_FILE = PACKAGE / "pipelines" / "paper-ab.yaml"
"""The A/B graph whose nodes' params the experiment runs."""

FS_HZ = 100.0
"""The paper's IMU rate, Hz."""
OUTAGE_S = (120.0, 150.0)
"""The paper's GNSS outage, s from the start of the flight."""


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
PRIOR_MODEL = PACKAGE / node_params("allan")["prior"]
"""The Allan model the ``allan`` node publishes as its prior (path relative to the checkout)."""

# --- the stated rules -----------------------------------------------------------------------

GYRO_VIB_RMS_DEG_S = 1.0
ACCEL_VIB_RMS_G = 0.1

VIBRATION = {
    "above": {"line_hz": 30.0, "band_hz": (25.0, 45.0)},
    "aliased": {"line_hz": 95.0, "band_hz": (90.0, 110.0)},
}
"""Vibration rules (module docstring): a line and a random band, equal power in each."""

WHITE_ONLY = {"base": "ideal", "gyro": {"arw_deg_per_sqrt_s": 0.0325},
              "accel": {"vrw_m_per_s_per_sqrt_s": 0.0076}}
"""White noise only: the paper's identified N (Tables 3 and 4), nothing else."""


def _vibration(kind: str) -> tuple[dict, dict]:
    """Gyro and accelerometer ``vibration`` sections (simulator YAML form) for ``kind``."""
    v = VIBRATION[kind]
    f1, f2 = v["band_hz"]
    out = []
    for rms, amp_key, psd_key in ((GYRO_VIB_RMS_DEG_S, "amplitude_deg_per_s", "psd_deg2_per_s2_per_hz"),
                                  (ACCEL_VIB_RMS_G, "amplitude_g", "psd_g2_per_hz")):
        half = rms ** 2 / 2.0                      # variance in the line, and in the band
        out.append({"lines": [{"freq_hz": v["line_hz"], amp_key: math.sqrt(2.0 * half)}],
                    "random": {psd_key: [[f1, half / (f2 - f1)], [f2, half / (f2 - f1)]]}})
    return out[0], out[1]


def _environment(base: str, vib: str | None) -> dict:
    imu = {"base": "paper"} if base == "paper" else {k: (dict(v) if isinstance(v, dict) else v)
                                                     for k, v in WHITE_ONLY.items()}
    imu.setdefault("gyro", {})
    imu.setdefault("accel", {})
    if vib:
        g, a = _vibration(vib)
        imu["gyro"]["vibration"] = g
        imu["accel"]["vibration"] = a
    return imu


ENVIRONMENTS = {
    "paper": {"imu": _environment("paper", None),
              "label": "the paper's IMU: Tables 2-4 (white noise, bias instability, rate random walk, "
                       "turn-on bias, scale factor)"},
    "white": {"imu": _environment("white", None), "label": "white noise only (N of Tables 3-4)"},
    "white+above": {"imu": _environment("white", "above"),
                    "label": "white noise + vibration above the motion band (30 Hz line, 25-45 Hz)"},
    "white+aliased": {"imu": _environment("white", "aliased"),
                      "label": "white noise + vibration aliased into the band (95 Hz -> 5 Hz, "
                               "90-110 Hz -> 0-10 Hz)"},
    "paper+above": {"imu": _environment("paper", "above"),
                    "label": "the paper's IMU + vibration above the motion band"},
    "paper+aliased": {"imu": _environment("paper", "aliased"),
                      "label": "the paper's IMU + vibration aliased into the band"},
}
"""IMU environments: ``imu`` is the simulator's ``imu`` section (see imuflow/sim/imu_errors.py)."""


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

HEADLINE = ("paper/A", "paper/B")
"""The paper's comparison: its IMU, direct against pre-processed."""

DEFAULT_VARIANTS = tuple(f"{e}/{c}" for e in ENVIRONMENTS for c in CHAINS)


@dataclass(frozen=True)
class Variant:
    environment: str
    chain: str

    @property
    def name(self) -> str:
        return f"{self.environment}/{self.chain}"


def parse_variants(specs) -> list[Variant]:
    """Variants from names or shell patterns (``paper/*``, ``*/B``, ``A`` = ``*/A``).

    Raises ``ValueError`` naming the accepted environments and chains.
    """
    out: list[str] = []
    for spec in specs:
        for part in str(spec).split(","):
            part = part.strip()
            if not part:
                continue
            if "/" not in part:
                part = f"*/{part}" if part in CHAINS else f"{part}/*"
            hit = [v for v in DEFAULT_VARIANTS if fnmatch.fnmatchcase(v, part)]
            if not hit:
                raise ValueError(f"unknown variant {part!r}: give ENVIRONMENT/CHAIN with environment "
                                 f"in {', '.join(ENVIRONMENTS)} and chain in {', '.join(CHAINS)} "
                                 "(shell patterns allowed)")
            out += [v for v in hit if v not in out]
    return [Variant(*v.split("/")) for v in out]


# --- the graph's stages, in-process -----------------------------------------------------------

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


def fuse(t_ns, gyro, accel, gnss: dict, node: str = "ins_pre"):
    """The fusion node ``node`` offline: every fix, then its noise model if its ``noise``
    input is wired, then the IMU in one batch.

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
    run = harness.run(Fusion, script, node_params(node))
    from imuflow.ins.rows import NavRows

    outs = run.outputs["nav"]
    rows = NavRows(type(outs[0].solution).concatenate([o.solution for o in outs]),
                   np.concatenate([o.std for o in outs]), np.concatenate([o.flags for o in outs]))
    return rows, run.stage


def truth_solution(truth):
    """The simulator's truth as a NavSolution."""
    from imuflow.stages.sources import truth_solution as ts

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
    run = harness.run(NavEval, [("truth", truth_sol), ("nav", rows)], params)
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


def run_chain(chain: str, t_ns, x, gnss, truth_sol, cache=None):
    """One chain on one flight: its pre-processing (cached by ``(prefilter, wavelet)``), the
    fusion and the evaluation. Returns (t_ns, x) fused, the fusion stage, errors, 1-sigma and
    the summary of :func:`evaluate_run`."""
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
    rows, fusion = fuse(t, y[:, :3], y[:, 3:], gnss, c.fusion)
    err, std, s = evaluate_run(rows, truth_sol)
    return t, y, fusion, err, std, s


# --- free-inertial references -----------------------------------------------------------------

def free_inertial(imu_t, gyro, accel, truth, t_start_s=OUTAGE_S[0], t_end_s=OUTAGE_S[1],
                  correction=None, start=None):
    """Strapdown from the true state at ``t_start_s`` to ``t_end_s`` (no GNSS, no filter).

    Parameters
    ----------
    imu_t, gyro, accel : the IMU record (ns, rad/s, m/s^2)
    truth : dict of the simulator's truth
    correction : (gyro (n,3), accel (n,3)) or (gyro (3,), accel (3,)) or None
        Subtracted from the IMU first (e.g. the sensor errors known at the start).
    start : InsState, optional
        Start from this state (at its own time) instead of the truth.

    Returns
    -------
    ndarray (3,)
        North, east, down position error at ``t_end_s``, m.
    """
    from imuflow.ins import evaluate
    from imuflow.ins.strapdown import InsState, Strapdown

    tt = truth["t_ns"]
    ta = tt[0] + int(round(t_start_s * 1e9))
    tb = tt[0] + int(round(t_end_s * 1e9))
    i = int(np.searchsorted(tt, ta))
    st = start if start is not None else InsState(
        int(tt[i]), float(truth["lat_rad"][i]), float(truth["lon_rad"][i]), float(truth["alt_m"][i]),
        truth["vel_ned"][i].copy(), truth["quat"][i].copy())
    sel = (imu_t > st.t_ns) & (imu_t <= tb)
    g, a = gyro[sel], accel[sel]
    if correction is not None:
        cg, ca = (np.asarray(c, float) for c in correction)
        g = g - (cg[sel] if cg.ndim == 2 else cg)
        a = a - (ca[sel] if ca.ndim == 2 else ca)
    sol = Strapdown(st).process(imu_t[sel], g, a)
    last = sol.state(-1)
    from imuflow.ins.strapdown import NavSolution

    one = NavSolution(np.array([last.t_ns]), np.array([last.lat_rad]), np.array([last.lon_rad]),
                      np.array([last.alt_m]), last.vel_ned[None], last.quat[None])
    return evaluate.compare(one, truth_solution(truth)).ned[0]


def sensor_errors_at(sim, truth, imu_t, t_start_s=OUTAGE_S[0]):
    """The slowly varying sensor errors frozen at ``t_start_s``: scale factor and misalignment
    on the true input (``(M - I) u``) plus the true bias at that instant; (gyro, accel) at the
    IMU times (rad/s, m/s^2)."""
    real = sim.imu_model.realization
    tt = truth["t_ns"]
    i = int(np.searchsorted(tt, tt[0] + int(round(t_start_s * 1e9))))
    out = []
    for key, mat in (("gyro", real["gyro_matrix"]), ("accel", real["accel_matrix"])):
        u = np.column_stack([np.interp(imu_t, tt, truth[key][:, k]) for k in range(3)])
        out.append(u @ (mat - np.eye(3)).T + truth[f"{key}_bias"][i])
    return out[0], out[1]


def _aliased_density(sensor, fs_hz):
    """One-sided PSD near 0 Hz, after sampling at ``fs_hz`` without an anti-alias filter, of
    a triad's random vibration: the sum of the PSD at the multiples of ``fs_hz`` (both sides
    of each fold), SI^2/Hz; 0 without random vibration."""
    rv = sensor.vibration.random
    if rv is None:
        return 0.0
    k = np.arange(1, int(rv.f_max_hz / fs_hz) + 2) * fs_hz
    eps = 1e-6 * fs_hz
    return float(np.sum(rv.psd_at(k - eps) + rv.psd_at(k + eps)))


def _quad_var(weights, cov):
    return float(weights @ cov @ weights)


def free_inertial_closed_form(imu_params=None, T=OUTAGE_S[1] - OUTAGE_S[0], t_before=OUTAGE_S[0],
                              lat_deg=40.0, alt_m=5000.0, fs_hz=FS_HZ, n=600):
    """1-sigma position error of a free-inertial run over ``T`` s from a perfect state, from
    the IMU error model alone (level, unaccelerated flight, over a time << the Schuler period).

    North error: g times the triple integral of the east-axis (pitch) gyro error plus the
    double integral of the north accelerometer error; east alike; down: the double integral
    of the vertical accelerometer error (gyro errors do not reach it to first order). With a
    weight ``w(r)`` = (T - r)^2 / 2 (gyro) or (T - r) (accelerometer), the variance of
    ``int w e`` is ``w^T C w`` for the error's covariance ``C``; closed forms (g^2 N^2 T^5/20,
    N^2 T^3/3, g b T^3/6, g^2 K^2 T^7/252, ...) hold for the white, constant and random-walk
    parts, and the bias instability uses the simulator's definition (a sum of Gauss-Markov
    processes, :func:`imuflow.sim.imu_errors.fit_bias_instability`) by quadrature on ``n``
    points.

    Two cases:

    - ``sensor_known``: the state and the sensor errors (bias, scale factor) are exact at the
      start: only white noise, rate random walk and the bias-instability *change* act;
    - ``sensor_unknown``: the state is exact but nothing is known of the sensor (no filter at
      all): the turn-on bias, the bias instability and random walk accumulated over
      ``t_before`` s, and the accelerometer scale factor on gravity add.

    Returns
    -------
    dict
        ``{case: {"ned_m": [sN, sE, sD], "horizontal_rms_m": sqrt(sN^2 + sE^2), "terms":
        {name: [sN, sE, sD]}}}``.
    """
    from imuflow.ins.earth import gravity
    from imuflow.sim.bias_instability import fit_bias_instability
    from imuflow.sim.imu_params import ImuErrorParams

    p = imu_params if imu_params is not None else ImuErrorParams.paper()
    g = float(gravity(math.radians(lat_deg), alt_m))
    r = (np.arange(n) + 0.5) * T / n
    dr = T / n
    w_gyro = g * (T - r) ** 2 / 2.0 * dr        # rate error -> horizontal position (times g)
    w_acc = (T - r) * dr                        # specific-force error -> position
    rr1, rr2 = np.meshgrid(r, r, indexing="ij")
    mn = np.minimum(rr1, rr2)

    def gm_cov(sensor, known):
        tau_min, tau_max = sensor.bias_instability_tau_s
        tc, var, _ = fit_bias_instability(tau_min, tau_max, 1.0 / fs_hz)
        c = np.zeros_like(rr1)
        for tci, vi in zip(tc, var):
            e = np.exp(-np.abs(rr1 - rr2) / tci)
            if known:   # b(r) - b(0): cov e^{-|r1-r2|/tc} - e^{-r1/tc} - e^{-r2/tc} + 1
                e = e - np.exp(-rr1 / tci) - np.exp(-rr2 / tci) + 1.0
            c += vi * e
        return c       # for B = 1

    cases = {}
    for case, known in (("sensor_known", True), ("sensor_unknown", False)):
        terms = {}
        for sensor, w, axes in ((p.gyro, w_gyro, (1, 0, None)), (p.accel, w_acc, (0, 1, 2))):
            # axes: the sensor axis driving north, east, down (FRD body heading north: the
            # pitch gyro is y, the roll gyro x; accelerometer x north, y east, z down)
            name = "gyro" if sensor is p.gyro else "accel"
            cgm = gm_cov(sensor, known) if np.any(sensor.bias_instability > 0) else None
            for term in ("white", "bias_instability", "random_walk", "turn_on", "scale_factor"):
                vals = []
                for k in axes:
                    if k is None:
                        vals.append(0.0)
                        continue
                    if term == "white":
                        v = sensor.white_noise[k] ** 2 * float(w @ w) / dr
                    elif term == "bias_instability":
                        v = 0.0 if cgm is None else sensor.bias_instability[k] ** 2 * _quad_var(w, cgm)
                    elif term == "random_walk":
                        cov = mn if known else mn + t_before
                        v = sensor.random_walk[k] ** 2 * _quad_var(w, cov)
                    elif term == "turn_on":
                        v = 0.0 if known else (sensor.turn_on_bias_sigma[k] ** 2 + sensor.bias[k] ** 2) * w.sum() ** 2
                    else:   # scale factor on the true input: gravity on the vertical accelerometer
                        u = g if (name == "accel" and k == 2) else 0.0
                        v = 0.0 if known else (sensor.scale_factor_sigma[k] ** 2 + sensor.scale_factor[k] ** 2) * (u * w.sum()) ** 2
                    vals.append(v)
                terms[f"{name}_{term}"] = vals
        for sensor, w, axes, name in ((p.gyro, w_gyro, (1, 0, None), "gyro"),
                                      (p.accel, w_acc, (0, 1, 2), "accel")):
            s0 = _aliased_density(sensor, fs_hz)
            if s0 > 0:
                # random vibration folded onto 0 Hz acts as white noise of density N^2 = S/2
                ax_scale = sensor.vibration.random.axes
                terms[f"{name}_vibration_aliased"] = [
                    0.0 if k is None else s0 / 2.0 * ax_scale[k] ** 2 * float(w @ w) / dr for k in axes]
        tot = np.sqrt(np.sum([v for v in terms.values()], axis=0))
        cases[case] = {"ned_m": tot.tolist(), "horizontal_rms_m": float(math.hypot(tot[0], tot[1])),
                       "terms": {k: np.sqrt(v).tolist() for k, v in terms.items() if np.any(np.asarray(v) > 0)}}
    return cases


# --- one seed ---------------------------------------------------------------------------------

def state_errors_at(sol, truth, t_s):
    """The fusion's errors at ``t_s`` (s from the start), estimate minus truth: ``gyro_bias``
    (rad/s), ``accel_bias`` (m/s^2), ``att`` (NED rotation vector, rad), ``vel`` (m/s)."""
    from imuflow.ins import evaluate
    from imuflow.ins.strapdown import NavSolution

    tt = truth["t_ns"]
    target = tt[0] + int(round(t_s * 1e9))
    i = int(np.searchsorted(sol.t_ns, target))
    j = int(np.searchsorted(tt, sol.t_ns[min(i, len(sol.t_ns) - 1)]))
    if i >= len(sol.t_ns) or j >= len(tt) or not np.isfinite(sol.lat_rad[i]):
        return None
    one = NavSolution(sol.t_ns[i:i + 1], sol.lat_rad[i:i + 1], sol.lon_rad[i:i + 1], sol.alt_m[i:i + 1],
                      sol.vel_ned[i:i + 1], sol.quat[i:i + 1])
    e = evaluate.compare(one, truth_solution(truth))
    return {"gyro_bias": (sol.gyro_bias[i] - truth["gyro_bias"][j]).tolist(),
            "accel_bias": (sol.accel_bias[i] - truth["accel_bias"][j]).tolist(),
            "att": e.att[0].tolist(), "vel": e.vel[0].tolist()}


def decompose_outage(sol, imu_t, imu, truth, sim, t_start_s=OUTAGE_S[0], t_end_s=OUTAGE_S[1]):
    """Which part of the fusion's state at the outage start drives the error at its end.

    Free-inertial runs over the outage on the IMU the fusion saw (N, E, D error at the end, m):

    - ``bias_estimates``: from the true navigation state, the IMU corrected by the filter's
      bias estimates at the start (what the estimated biases alone cost);
    - ``nav_state``: from the filter's navigation state (position, velocity, attitude
      including heading), the IMU corrected by the true sensor errors at the start (what the
      navigation state alone costs);
    - ``fusion``: from the filter's state with its own bias estimates: the fusion itself.
    """
    from imuflow.ins.strapdown import InsState

    tt = truth["t_ns"]
    i = int(np.searchsorted(sol.t_ns, tt[0] + int(round(t_start_s * 1e9))))
    if i >= len(sol.t_ns) or not np.isfinite(sol.lat_rad[i]):
        return None
    est = InsState(int(sol.t_ns[i]), float(sol.lat_rad[i]), float(sol.lon_rad[i]), float(sol.alt_m[i]),
                   sol.vel_ned[i].copy(), sol.quat[i].copy())
    bias_est = (sol.gyro_bias[i], sol.accel_bias[i])
    true_err = sensor_errors_at(sim, truth, imu_t, t_start_s)
    g, a = imu[:, :3], imu[:, 3:]
    return {"bias_estimates": free_inertial(imu_t, g, a, truth, t_start_s, t_end_s, bias_est).tolist(),
            "nav_state": free_inertial(imu_t, g, a, truth, t_start_s, t_end_s, true_err, start=est).tolist(),
            "fusion": free_inertial(imu_t, g, a, truth, t_start_s, t_end_s, bias_est, start=est).tolist()}


def heading_check(seeds, chain="A"):
    """The paper's IMU with and without the vertical gyro's turn-on bias: RMS heading error
    and x/y gyro-bias error at the outage start (deg, deg/s) and mean horizontal error at its
    end (m), to tell whether the (unobservable) heading matters for the outage."""
    from imuflow.sim.scenario import Simulator
    from imuflow.units import DEG, DEG_PER_S

    cases = {"paper": "paper",
             "paper, no vertical turn-on bias": {"base": "paper", "gyro": {"turn_on_bias_sigma_deg_per_s": [0.3, 0.3, 0.0]}}}
    out = {}
    for name, imu in cases.items():
        hd, bxy, hor = [], [], []
        for seed in seeds:
            d = Simulator({"scenario": "paper", "seed": int(seed), "imu": imu}).run()
            i = d["imu"]
            x = np.column_stack([i["gyro"], i["accel"]])
            _, _, fusion, _, _, s = run_chain(chain, i["t_ns"], x, d["gnss"], truth_solution(d["truth"]))
            st = state_errors_at(fusion.full_rate, d["truth"], OUTAGE_S[0])
            if st is None or s["outage"] is None:
                continue
            hd.append(st["att"][2] / DEG)
            bxy.append(np.array(st["gyro_bias"][:2]) / DEG_PER_S)
            hor.append(s["outage"]["horizontal_m"])
        out[name] = {"heading_deg": float(np.sqrt(np.mean(np.square(hd)))),
                     "gyro_bias_xy_deg_s": np.sqrt(np.mean(np.square(bxy), axis=0)).tolist(),
                     "outage_horizontal_m": float(np.mean(hor)), "seeds": len(hor)}
    return out


RECEIVERS = {
    "default": {"base": "paper"},
    "white": {"base": "paper", "gm_sigma_ned_m": [0.0, 0.0, 0.0],
              "white_sigma_ned_m": [math.sqrt(5.0), math.sqrt(5.0), math.sqrt(20.0)]},
}
"""GNSS receivers for :func:`gnss_check`: the simulator's default (white 1/1/2 m plus a 300 s
Gauss-Markov 2/2/4 m) and one with the same stated accuracy, all of it white."""


def gnss_check(seeds, env="paper", chain="A"):
    """The same flights with each receiver of :data:`RECEIVERS`: the fixes' own error, the
    fused error while GNSS is valid, the mean NEES and the outage-end horizontal error
    (means over ``seeds``)."""
    from imuflow.sim.scenario import Simulator

    out = {}
    for name, gn in RECEIVERS.items():
        rows = []
        for seed in seeds:
            d = Simulator({"scenario": "paper", "seed": int(seed), "imu": ENVIRONMENTS[env]["imu"],
                           "gnss": gn}).run()
            imu = d["imu"]
            x = np.column_stack([imu["gyro"], imu["accel"]])
            s = run_chain(chain, imu["t_ns"], x, d["gnss"], truth_solution(d["truth"]))[-1]
            rows.append([_gnss_error(d["gnss"], d["truth"])["horizontal_rms_m"], s["rms_horizontal_gnss_m"],
                         s["mean_nees"], s["outage"]["horizontal_m"] if s["outage"] else math.nan])
        m = np.nanmean(np.array(rows), axis=0)
        out[name] = {"fix_horizontal_rms_m": float(m[0]), "fused_horizontal_rms_m": float(m[1]),
                     "mean_nees": float(m[2]), "outage_horizontal_m": float(m[3]), "seeds": len(rows)}
    return out


def _gnss_error(gnss, truth, outage=OUTAGE_S):
    """Horizontal and vertical RMS error of the fixes themselves (against truth), m."""
    from imuflow.ins.earth import radii

    tt = truth["t_ns"]
    j = np.clip(np.searchsorted(tt, gnss["t_ns"]), 0, len(tt) - 1)
    lat = truth["lat_rad"][j]
    rm, rn = radii(lat)
    alt = truth["alt_m"][j]
    dn = (np.radians(gnss["lat_deg"]) - lat) * (rm + alt)
    de = (np.radians(gnss["lon_deg"]) - truth["lon_rad"][j]) * (rn + alt) * np.cos(lat)
    dd = -(gnss["alt_m"] - alt)
    rel = (gnss["t_ns"] - tt[0]) / 1e9
    ok = rel >= node_params("eval_pre")["settle_s"]
    if not ok.any():
        return {"horizontal_rms_m": math.nan, "down_rms_m": math.nan}
    return {"horizontal_rms_m": float(np.sqrt(np.mean(dn[ok] ** 2 + de[ok] ** 2))),
            "down_rms_m": float(np.sqrt(np.mean(dd[ok] ** 2)))}


def run_seed(seed: int, variants, *, duration_s=None, keep_series=True, free=True):
    """Simulate each environment of ``variants`` once for ``seed`` and run its chains.

    Parameters
    ----------
    seed : int
    variants : iterable of Variant (or names)
    duration_s : float, optional
        Shorter flight (tests); the outage stays at 120-150 s, so >= 160 s.
    keep_series : bool
        Keep the 10 Hz error series (for Fig. 7).
    free : bool
        Also run the free-inertial references.

    Returns
    -------
    dict
        ``{"seed", "runs": {variant: result}, "env": {environment: {...}}}``; a result has
        ``rms_horizontal_gnss_m``, ``rms_ned_gnss_m``, ``outage`` (``ned_m``, ``horizontal_m``,
        ``sigma_ned_m`` (the filter's own 1-sigma there), ``end_s``), ``mean_nees``,
        ``fixes_used``, ``fixes_rejected``, ``seconds`` and optionally ``t_s`` / ``ned_m``
        (float32) series.
    """
    from imuflow.sim.scenario import Simulator

    variants = list(variants)
    vs = variants if all(isinstance(v, Variant) for v in variants) else parse_variants(
        [v.name if isinstance(v, Variant) else v for v in variants])
    by_env: dict[str, list[str]] = {}
    for v in vs:
        by_env.setdefault(v.environment, []).append(v.chain)
    out = {"seed": int(seed), "runs": {}, "env": {}}
    for env, chains in by_env.items():
        t0 = time.perf_counter()
        cfg = {"scenario": "paper", "seed": int(seed), "imu": ENVIRONMENTS[env]["imu"]}
        if duration_s:
            cfg["duration_s"] = float(duration_s)
        sim = Simulator(cfg)
        data = sim.run()
        imu, gnss, truth = data["imu"], data["gnss"], data["truth"]
        truth_sol = truth_solution(truth)
        t_sim = time.perf_counter() - t0
        x = np.column_stack([imu["gyro"], imu["accel"]])
        info = {"gnss": _gnss_error(gnss, truth), "simulate_s": t_sim,
                "clipped": {k: v.tolist() for k, v in sim.imu_model.clipped_count.items()}}
        cache: dict = {}
        for chain in chains:
            t1 = time.perf_counter()
            t_ns, y, fusion, err, std, s = run_chain(chain, imu["t_ns"], x, gnss, truth_sol, cache)
            sol, f = fusion.full_rate, fusion.ekf
            res = {"rms_horizontal_gnss_m": s["rms_horizontal_gnss_m"], "rms_ned_gnss_m": s["rms_ned_gnss_m"],
                   "rms_3d_gnss_m": s["rms_3d_gnss_m"], "mean_nees": s["mean_nees"], "outage": s["outage"],
                   "nav_eval": s["nav_eval"],
                   "fixes_used": int(f.stats["fixes_used"]), "fixes_rejected": int(f.stats["fixes_rejected_gate"]),
                   "seconds": time.perf_counter() - t1}
            res["at_outage_start"] = state_errors_at(sol, truth, OUTAGE_S[0])
            if free and (duration_s is None or duration_s >= OUTAGE_S[1]):
                res["decomposition"] = decompose_outage(sol, t_ns, y, truth, sim)
            if keep_series:
                res["t_s"] = ((err.t_ns - truth["t_ns"][0]) / 1e9).astype(np.float32)
                res["ned_m"] = err.ned.astype(np.float32)
                res["sigma_ned_m"] = std[:, :3].astype(np.float32)
            out["runs"][f"{env}/{chain}"] = res
        if free and (duration_s is None or duration_s >= OUTAGE_S[1]):
            corr = sensor_errors_at(sim, truth, imu["t_ns"])
            fr = {"raw_sensor_unknown": free_inertial(imu["t_ns"], imu["gyro"], imu["accel"], truth).tolist(),
                  "raw_sensor_known": free_inertial(imu["t_ns"], imu["gyro"], imu["accel"], truth,
                                                    correction=corr).tolist()}
            if (True, True) in cache:
                t_ns, y = cache[(True, True)]
                corr_b = sensor_errors_at(sim, truth, t_ns)
                fr["pre_sensor_known"] = free_inertial(t_ns, y[:, :3], y[:, 3:], truth,
                                                       correction=corr_b).tolist()
            info["free_inertial_ned_m"] = fr
        out["env"][env] = info
    return out


# --- many seeds -------------------------------------------------------------------------------

def _warm_up():
    """Compile (or load from the numba cache) every kernel of a flight once, before forking,
    so that the workers inherit them instead of compiling each its own."""
    run_seed(0, [Variant("paper", "B")], duration_s=3.0, keep_series=False, free=False)
    from imuflow.ins.strapdown import InsState, Strapdown

    st = InsState(0, 0.7, 2.1, 100.0, np.zeros(3), np.array([1.0, 0, 0, 0]))
    Strapdown(st).process(np.array([10_000_000], np.int64), np.zeros((1, 3)), np.zeros((1, 3)))


def _task(args):
    seed, names, duration_s, keep_series = args
    return run_seed(seed, names, duration_s=duration_s, keep_series=keep_series)


def run_experiment(seeds, variants=DEFAULT_VARIANTS, *, workers=None, duration_s=None,
                   keep_series=True, progress=None):
    """Run ``variants`` for every seed, in ``workers`` processes (default: the CPU count).

    Tasks are (seed, environment) pairs so both cores stay busy to the end. ``progress(k)``
    is called with the number of flights (variant runs) finished by each task.

    Returns
    -------
    dict
        ``{"seeds": [...], "variants": [...], "results": [run_seed output per seed, merged],
        "wall_s": float, "workers": int}``.
    """
    vs = parse_variants(variants) if not all(isinstance(v, Variant) for v in variants) else list(variants)
    names = [v.name for v in vs]
    envs = list(dict.fromkeys(v.environment for v in vs))
    tasks = [(int(s), [n for n in names if n.startswith(e + "/")], duration_s, keep_series)
             for s in seeds for e in envs]
    workers = workers or os.cpu_count() or 1
    workers = max(1, min(workers, len(tasks)))
    t0 = time.perf_counter()
    merged: dict[int, dict] = {}

    def collect(r, k):
        m = merged.setdefault(r["seed"], {"seed": r["seed"], "runs": {}, "env": {}})
        m["runs"].update(r["runs"])
        m["env"].update(r["env"])
        if progress is not None:
            progress(k)

    if workers == 1:
        for tk in tasks:
            collect(_task(tk), len(tk[1]))
    else:
        import multiprocessing as mp

        _warm_up()      # numba kernels compiled (or loaded) once, inherited by the workers
        ctx = mp.get_context("fork")
        with ctx.Pool(workers) as pool:
            for r in pool.imap_unordered(_task, tasks):
                collect(r, len(r["runs"]))
    results = [merged[int(s)] for s in seeds]
    return {"seeds": [int(s) for s in seeds], "variants": names, "results": results,
            "wall_s": time.perf_counter() - t0, "workers": workers}
