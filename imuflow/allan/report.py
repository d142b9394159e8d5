"""Reports of an Allan analysis: tables, Kalibr imu.yaml, EKF parameters, JSON, a log-log PNG,
and the paper's Tables 3 and 4 side by side with the identified values.

Units people use (all conversions through :mod:`imuflow.units`):

=========  =================  ==========================  ============================
term       SI (gyro / accel)  gyro                        accelerometer
=========  =================  ==========================  ============================
Q          rad / m/s          urad                        mm/s
N          rad/sqrt(s)        deg/sqrt(h), deg/h/sqrt(Hz) m/s/sqrt(h), ug/sqrt(Hz)
           / m/s/sqrt(s)
B          rad/s / m/s^2      deg/h                       ug
K          rad/s/sqrt(s)      deg/h/sqrt(h)               mg/sqrt(h)
           / m/s^2/sqrt(s)
R          rad/s^2 / m/s^3    deg/h^2                     mg/h
=========  =================  ==========================  ============================

Kalibr (ethz-asl/kalibr wiki, "IMU Noise Model"): noise density = N (rad/s/sqrt(Hz) is
rad/sqrt(s); m/s^2/sqrt(Hz) is m/s/sqrt(s)), random walk = K (rad/s^2/sqrt(Hz),
m/s^3/sqrt(Hz)): the SI numbers unchanged.

PX4 EKF2 and ArduPilot EKF3 take a 1-sigma rate noise per prediction step and a bias
process noise whose variance grows by (q dt)^2 per step (PX4 ``covariance.cpp``:
``d_ang_var = sq(dt * gyro_noise)``, ``P += sq(dt * gyro_bias_p_noise)``; EKF3 the same on
delta-angle bias, ``dAngBiasSigma = sq(dt) * _gyroBiasProcessNoise``). Matching a white noise
of density N and a bias random walk K over the prediction interval dt gives

    EKF2_GYR_NOISE = N_gyro sqrt(f),   EKF2_GYR_B_NOISE = K_gyro sqrt(f),
    EKF2_ACC_NOISE = N_accel sqrt(f),  EKF2_ACC_B_NOISE = K_accel sqrt(f),

with f = 1/dt the filter's prediction rate (PX4 EKF2_PREDICT_US, 10 ms -> 100 Hz; ArduPilot
EKF3 EKF_TARGET_DT = 12 ms -> 83.3 Hz), and the same for EK3_GYRO_P_NSE, EK3_ACC_P_NSE,
EK3_GBIAS_P_NSE, EK3_ABIAS_P_NSE. These parameters are tuning values: the shipped defaults are
several times the sensor's own noise because they must also absorb vibration, scale-factor
and misalignment errors, coning/sculling and timing jitter. The "matched" values here are the
sensor alone (a lower limit); ``inflate`` scales them, and flight logs (innovation test
ratios) should set the final values. Where K is not detected the bias walk is taken from the
random-walk line through the ADEV minimum, K_eq = sigma_min sqrt(3 / tau_min).
"""

from __future__ import annotations

import math

import numpy as np

from imuflow import units as U
from imuflow.allan.identify import B_FACTOR_SLOPE
from imuflow.allan.model import FACTORS, POWERS, TERMS
from imuflow.allan.result import SIGNAL_UNITS

__all__ = ["PEOPLE_UNITS", "DATASHEET_N", "convert", "table", "family_table",
           "deviation_unit", "kalibr_yaml", "ekf_params", "report_dict", "plot", "paper_tables",
           "PAPER"]

PEOPLE_UNITS = {
    "gyro": {"Q": ("urad", U.URAD), "N": ("deg/sqrt(h)", U.DEG_PER_SQRT_H),
             "B": ("deg/h", U.DEG_PER_H), "K": ("deg/h/sqrt(h)", U.DEG_PER_H_PER_SQRT_H),
             "R": ("deg/h^2", U.DEG_PER_H2)},
    "accel": {"Q": ("mm/s", U.MM), "N": ("m/s/sqrt(h)", U.M_PER_S_PER_SQRT_H),
              "B": ("ug", U.UG), "K": ("mg/sqrt(h)", U.MG_PER_SQRT_H),
              "R": ("mg/h", U.MG_PER_H)},
}
"""(unit name, SI per unit) for each sensor and term."""

DATASHEET_N = {"gyro": ("deg/h/sqrt(Hz)", U.DEG_PER_H_PER_SQRT_HZ),
               "accel": ("ug/sqrt(Hz)", U.UG_PER_SQRT_HZ)}
"""The white-noise density as data sheets print it (the paper's Table 2)."""

PAPER = {
    "gyro": {"N": (0.0325, "deg/sqrt(s)", U.DEG_PER_SQRT_S),
             "B": (0.024, "deg/s", U.DEG_PER_S),
             "K": (0.0015, "deg/s/sqrt(s)", U.DEG_PER_S_PER_SQRT_S)},
    "accel": {"N": (0.0076, "m/s/sqrt(s)", U.M_PER_S_PER_SQRT_S),
              "B": (0.00354, "m/s^2", 1.0)},
}
"""Ma, Zheng & Wu 2007, Tables 3 (gyro, B = 0.024 +- 0.003 deg/s) and 4 (accelerometer):
value, unit, SI per unit."""


def convert(term, sensor):
    """A NoiseTerm in people's units: (value, lo, hi, unit name)."""
    name, k = PEOPLE_UNITS[sensor][term.name]
    return term.value / k, term.lo / k, term.hi / k, name


def _g(v, w=10):
    if v is None or not np.isfinite(v):
        return "-".rjust(w)
    return f"{v:{w}.4g}"


def table(result, *, people=True, measured=True):
    """A text table of every axis: the identified terms (the weighted NNLS fit beside the
    IEEE slope read-offs) and the measured deviation beside the fit.

    Parameters
    ----------
    result : AllanResult
    people : bool
        Values in people's units (True) or SI.
    measured : bool
        Also list, per cluster time, the measured ADEV with its bounds and EDF beside the
        fitted model's.

    Returns
    -------
    str
    """
    lines = [f"Allan analysis: {result.n_samples} samples at {result.fs_hz:g} Hz "
             f"({result.duration_s / 3600:.3g} h), {result.kind}, "
             f"{100 * result.confidence:.3g} % bounds, {result.segments} segment(s)"]
    for ax in result.axes:
        lines.append("")
        lines.append(f"{ax.axis}  (fit on tau {ax.fit_tau_range[0]:g} .. "
                     f"{ax.fit_tau_range[1]:g} s)")
        sel = ax.selection.get("selected") if ax.selection else None
        if sel is not None:
            lines.append(f"  selected by AIC (the terms the data support): {', '.join(sel) or 'none'}")
        lines.append(f"  {'term':4} {'fit':>10} {'lo':>10} {'hi':>10} {'slope':>10} "
                     f"{'fit/slope':>9}  {'unit':15}{'tau range s':>20}  note")
        for t in TERMS:
            term = ax.terms[t]
            sl = ax.slope.get(t)
            if people:
                v, lo, hi, unit = convert(term, ax.sensor)
                sv = convert(sl, ax.sensor)[0] if sl is not None else None
            else:
                v, lo, hi, unit = term.value, term.lo, term.hi, term.unit
                sv = sl.value if sl is not None else None
            if sl is not None and not sl.valid:
                sv = None
            rng = f"{term.tau_min_s:g}..{term.tau_max_s:g}" if np.isfinite(term.tau_min_s) \
                else "-"
            flag = "" if term.valid else "(not identified) "
            ag = ax.agreement.get(t, {}) if ax.agreement else {}
            ratio = ag.get("ratio", math.nan)
            if ag.get("agree") is False:
                flag += "(fit and slope read-off disagree) "
            lines.append(f"  {t:4} {_g(v)} {_g(lo)} {_g(hi)} {_g(sv)} {_g(ratio, 9)}  "
                         f"{unit:15}{rng:>20}  {flag}{term.note}")
        flat = ax.agreement.get("B", {}).get("fit_flat_level") if ax.agreement else None
        if flat is not None and np.isfinite(flat):
            k = PEOPLE_UNITS[ax.sensor]["B"][1] if people else 1.0
            unit = PEOPLE_UNITS[ax.sensor]["B"][0] if people else ax.terms["B"].unit
            lines.append(f"  B read off the fitted curve's minimum (/ {B_FACTOR_SLOPE:g}, as the slope "
                         f"read-off): {flat / k:.4g} {unit}")
        if ax.band and ax.band.get("confidence"):
            lines.append(f"  model inside the {100 * ax.band['confidence']:.3g} % band of the "
                         f"measured ADEV at {100 * ax.band['inside_fraction']:.3g} % of the "
                         "fitted cluster times")
            for r in ax.band.get("regions", []):
                lines.append(f"  does not fit at tau {r['tau_min_s']:g}..{r['tau_max_s']:g} s "
                             f"(model / measured {r['ratio_min']:.3g}..{r['ratio_max']:.3g}): "
                             f"{r['reason']}")
        if people:
            name, k = DATASHEET_N[ax.sensor]
            lines.append(f"  N as a data sheet prints it: {ax.n.value / k:.4g} {name}")
        if measured:
            lines += _measured(ax, people)
    for w in result.warnings:
        lines.append(f"[{w['severity']}] {w['message']}")
    return "\n".join(lines)


def deviation_unit(sensor, people, integrated=False):
    """(unit name, SI per unit) of a deviation: of the rate (ADEV...) or of its integral
    (TDEV), in people's units (gyro deg/h or deg, accelerometer ug or mm/s) or SI."""
    if integrated:
        return (("deg", U.DEG) if sensor == "gyro" else ("mm/s", U.MM)) if people else \
            (("rad", 1.0) if sensor == "gyro" else ("m/s", 1.0))
    if people:
        return PEOPLE_UNITS[sensor]["B"]
    return SIGNAL_UNITS[sensor], 1.0


def _measured(ax, people):
    unit, k = deviation_unit(ax.sensor, people)
    model = ax.model_adev()
    out = [f"  measured ADEV beside the fit ({unit}; {100 * ax.confidence:.3g} % bounds)",
           f"  {'tau s':>10} {'adev':>10} {'lo':>10} {'hi':>10} {'fit':>10} {'fit/adev':>9} "
           f"{'edf':>9}"]
    for i, tau in enumerate(ax.taus):
        a = ax.adev[i]
        ratio = model[i] / a if np.isfinite(a) and a > 0 else math.nan
        out.append(f"  {tau:10.4g} {_g(a / k)} {_g(ax.lo[i] / k)} {_g(ax.hi[i] / k)} "
                   f"{_g(model[i] / k)} {_g(ratio, 9)} {_g(ax.edf[i], 9)}")
    return out


def family_table(fam, axes, *, people=True):
    """Text tables of :func:`imuflow.allan.family.deviation_family`'s result: per kind, each
    tau with, per axis, the deviation [lo, hi] and its EDF."""
    from imuflow.allan.result import sensor_of

    lines = []
    for kind, d in fam.items():
        lines.append("")
        edf = "SP 1065 Table 7 EDF" if kind == "totdev" else "Greenhall EDF"
        lines.append(f"{kind.upper()} ({100 * d.confidence:.3g} % bounds, {edf}"
                     + (f"; {d.note}" if d.note else "") + ")")
        if d.missing_taus:
            lines.append(f"  no terms at tau {', '.join(f'{t:g}' for t in d.missing_taus)} s "
                         f"(longer than the record allows)")
        for j, ax in enumerate(axes):
            sensor = sensor_of(ax)
            unit, k = deviation_unit(sensor, people, integrated=kind == "tdev")
            lines.append(f"  {ax} ({unit})")
            lines.append(f"  {'tau s':>10} {'dev':>10} {'lo':>10} {'hi':>10} {'edf':>10} "
                         f"{'alpha':>5}")
            for i, tau in enumerate(d.taus):
                lines.append(f"  {tau:10.4g} {_g(d.dev[i, j] / k)} {_g(d.lo[i, j] / k)} "
                             f"{_g(d.hi[i, j] / k)} {_g(d.edf[i, j])} {int(d.alpha[i, j]):>5}")
    return "\n".join(lines)


def _axes_of(result, sensor):
    return [a for a in result.axes if a.sensor == sensor]


def _k_equivalent(ax):
    """K if identified, else the random-walk line through the ADEV minimum, SI."""
    if ax.k.valid and ax.k.value > 0:
        return ax.k.value, "K identified"
    ok = np.isfinite(ax.adev) & (ax.adev > 0)
    lo, hi = ax.fit_tau_range
    if np.isfinite(lo):
        ok &= (ax.taus >= lo) & (ax.taus <= hi)
    if not ok.any():
        return math.nan, "no data"
    i = int(np.nanargmin(np.where(ok, ax.adev, np.nan)))
    return float(ax.adev[i] * math.sqrt(3.0 / ax.taus[i])), (
        f"K not detected: random-walk line through the minimum at tau = {ax.taus[i]:g} s")


def _worst(result, sensor, what):
    vals = []
    notes = []
    for ax in _axes_of(result, sensor):
        if what == "N":
            vals.append(ax.n.value if ax.n.valid else math.nan)
        else:
            v, note = _k_equivalent(ax)
            vals.append(v)
            notes.append(f"{ax.axis}: {note}")
    vals = np.array(vals, dtype=float)
    if vals.size == 0 or not np.isfinite(vals).any():
        return math.nan, notes
    return float(np.nanmax(vals)), notes


def kalibr_yaml(result, *, rostopic="/imu0", inflate_noise=1.0, inflate_walk=1.0):
    """A Kalibr ``imu.yaml`` (continuous-time densities, the largest of the three axes).

    Parameters
    ----------
    result : AllanResult
    rostopic : str
    inflate_noise, inflate_walk : float
        Factors applied to the densities (Kalibr users often inflate for real motion).

    Returns
    -------
    str
        YAML text.
    """
    gn, _ = _worst(result, "gyro", "N")
    gk, gnotes = _worst(result, "gyro", "K")
    an, _ = _worst(result, "accel", "N")
    ak, anotes = _worst(result, "accel", "K")
    notes = "; ".join(n for n in gnotes + anotes if "not detected" in n)

    def num(v, f):
        return "null" if not np.isfinite(v) else f"{v * f:.6e}"

    lines = [
        "# Kalibr IMU noise model (ethz-asl/kalibr wiki, IMU Noise Model), from imuflow allan",
        f"# record: {result.n_samples} samples at {result.fs_hz:g} Hz; largest of the 3 axes;",
        f"# measured values x inflate (noise {inflate_noise:g}, walk {inflate_walk:g})",
    ]
    if notes:
        lines.append(f"# {notes}")
    lines += [
        "#Accelerometers",
        f"accelerometer_noise_density: {num(an, inflate_noise)}  # m/s^2/sqrt(Hz)",
        f"accelerometer_random_walk: {num(ak, inflate_walk)}  # m/s^3/sqrt(Hz)",
        "#Gyroscopes",
        f"gyroscope_noise_density: {num(gn, inflate_noise)}  # rad/s/sqrt(Hz)",
        f"gyroscope_random_walk: {num(gk, inflate_walk)}  # rad/s^2/sqrt(Hz)",
        f"rostopic: {rostopic}",
        f"update_rate: {result.fs_hz:g}  # Hz",
        "",
    ]
    return "\n".join(lines)


def ekf_params(result, *, px4_predict_hz=100.0, ardupilot_predict_hz=1.0 / 0.012, inflate=1.0):
    """Suggested PX4 EKF2 and ArduPilot EKF3 IMU noise parameters (see the module text).

    Parameters
    ----------
    result : AllanResult
    px4_predict_hz : float
        PX4 EKF2 prediction rate, Hz (1e6 / EKF2_PREDICT_US).
    ardupilot_predict_hz : float
        ArduPilot EKF3 prediction rate, Hz (1 / EKF_TARGET_DT).
    inflate : float
        Factor applied to the matched values (1: the sensor alone).

    Returns
    -------
    dict
        {"px4": {name: value}, "ardupilot": {name: value}, "matched": {...}, "notes": [...]}
    """
    gn, _ = _worst(result, "gyro", "N")
    gk, gnotes = _worst(result, "gyro", "K")
    an, _ = _worst(result, "accel", "N")
    ak, anotes = _worst(result, "accel", "K")
    fp = math.sqrt(px4_predict_hz)
    fa = math.sqrt(ardupilot_predict_hz)

    def v(x):
        return None if not np.isfinite(x) else float(x)

    px4 = {"EKF2_GYR_NOISE": v(gn * fp * inflate), "EKF2_ACC_NOISE": v(an * fp * inflate),
           "EKF2_GYR_B_NOISE": v(gk * fp * inflate), "EKF2_ACC_B_NOISE": v(ak * fp * inflate)}
    ap = {"EK3_GYRO_P_NSE": v(gn * fa * inflate), "EK3_ACC_P_NSE": v(an * fa * inflate),
          "EK3_GBIAS_P_NSE": v(gk * fa * inflate), "EK3_ABIAS_P_NSE": v(ak * fa * inflate)}
    notes = [
        f"value = density x sqrt(prediction rate) x {inflate:g}: PX4 at {px4_predict_hz:g} Hz, "
        f"EKF3 at {ardupilot_predict_hz:.4g} Hz; units rad/s, m/s^2 (noise), rad/s^2, m/s^3 "
        "(bias)",
        "these EKF parameters are tuning values, normally several times larger than the "
        "sensor's own noise (vibration, scale factor, misalignment, coning, timing): treat "
        "the matched values as a lower limit and tune on flight logs",
    ] + [n for n in gnotes + anotes if "not detected" in n]
    return {"px4": px4, "ardupilot": ap,
            "matched": {"gyro_noise_density": v(gn), "gyro_bias_walk": v(gk),
                        "accel_noise_density": v(an), "accel_bias_walk": v(ak)},
            "notes": notes}


def report_dict(result, **ekf_kw):
    """Everything in one JSON-ready dict: the result, people's units, Kalibr and EKF."""
    d = result.to_dict()
    for ax, axd in zip(result.axes, d["axes"]):
        pu = {}
        for t in TERMS:
            val, lo, hi, unit = convert(ax.terms[t], ax.sensor)
            pu[t] = {"value": _fin(val), "lo": _fin(lo), "hi": _fin(hi), "unit": unit}
        axd["terms_people_units"] = pu
    d["kalibr_yaml"] = kalibr_yaml(result)
    d["ekf"] = ekf_params(result, **ekf_kw)
    return d


def _fin(v):
    return float(v) if v is not None and np.isfinite(v) else None


def plot(result, path, *, title=None, dpi=110):
    """Write a log-log PNG: ADEV per axis, its confidence band, the model and its terms.

    Parameters
    ----------
    result : AllanResult
    path : str or path-like
        Output PNG.
    title : str, optional
    dpi : int

    Returns
    -------
    path
    """
    # matplotlib here, not at the top: it takes about 0.5 s to import and only plot() needs it
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    sensors = [s for s in ("gyro", "accel") if _axes_of(result, s)]
    fig = Figure(figsize=(7.5 * len(sensors), 5.6))
    colours = ["tab:blue", "tab:orange", "tab:green"]
    styles = {"Q": ":", "N": "--", "B": "-.", "K": (0, (5, 2, 1, 2)), "R": (0, (1, 3))}
    for p, sensor in enumerate(sensors):
        axp = fig.add_subplot(1, len(sensors), p + 1)
        ymin, ymax = np.inf, 0.0
        for c, ax in zip(colours * 2, _axes_of(result, sensor)):
            ok = np.isfinite(ax.adev) & (ax.adev > 0)
            t = ax.taus[ok]
            axp.fill_between(t, ax.lo[ok], ax.hi[ok], color=c, alpha=0.2, lw=0)
            axp.loglog(t, ax.adev[ok], "o-", color=c, ms=3, lw=1.2, label=f"{ax.axis}")
            if t.size:
                ymin = min(ymin, float(np.nanmin(np.where(ax.lo[ok] > 0, ax.lo[ok],
                                                          ax.adev[ok]))))
                ymax = max(ymax, float(np.nanmax(ax.hi[ok])))
            if t.size:
                tt = np.geomspace(t[0], t[-1], 200)
                axp.loglog(tt, ax.model_adev(tt), "-", color=c, lw=0.8, alpha=0.8)
                for j, name in enumerate(TERMS):
                    term = ax.terms[name]
                    if term.valid and term.value > 0:
                        line = np.sqrt(FACTORS[j] * term.value ** 2 * tt ** POWERS[j])
                        axp.loglog(tt, line, color=c, lw=0.7, ls=styles[name], alpha=0.7)
        lo, hi = _axes_of(result, sensor)[0].fit_tau_range
        if np.isfinite(lo):
            axp.axvspan(lo, hi, color="0.5", alpha=0.06, lw=0)
        if np.isfinite(ymin) and ymax > 0:
            axp.set_ylim(ymin / 3.0, ymax * 3.0)
        axp.set_xlabel("cluster time tau [s]")
        axp.set_ylabel(f"Allan deviation [{SIGNAL_UNITS[sensor]}]")
        axp.set_title(f"{sensor}: overlapping ADEV with {100 * result.confidence:.3g} % "
                      "band, fitted model and terms (shaded: fit range)", fontsize=9)
        axp.grid(True, which="major", alpha=0.3)
        handles, labels = axp.get_legend_handles_labels()
        handles.append(Line2D([], [], color="k", lw=0.8, label="model"))
        for name in TERMS:
            handles.append(Line2D([], [], color="k", lw=0.7, ls=styles[name],
                                  label=f"term {name}"))
        axp.legend(handles=handles, fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return path


def paper_tables(result, *, gyro_axis="gyro_x", accel_axis="accel_x"):
    """The paper's Tables 3 (gyro) and 4 (accelerometer) beside the identified values.

    Parameters
    ----------
    result : AllanResult
        An analysis of a 7 h, 100 Hz static record (e.g. simulated with the paper's values).
    gyro_axis, accel_axis : str
        Axes compared (the paper reports the X axes).

    Returns
    -------
    str
        Two tables in the paper's units: paper value, identified value [bounds], ratio, and
        whether the paper's value lies inside the bounds.
    """
    out = []
    for sensor, axis, title in (("gyro", gyro_axis, "Table 3, gyro errors"),
                                ("accel", accel_axis, "Table 4, accelerometer errors")):
        ax = result.axis(axis)
        out.append(f"{title} ({axis}; {100 * result.confidence:.3g} % bounds; "
                   f"record {result.duration_s / 3600:.3g} h at {result.fs_hz:g} Hz)")
        out.append(f"  {'term':4} {'unit':14} {'paper':>10} {'identified':>11} "
                   f"{'lo':>10} {'hi':>10} {'ratio':>7}  inside  tau range s")
        for t, (pv, unit, k) in PAPER[sensor].items():
            term = ax.terms[t]
            v, lo, hi = term.value / k, term.lo / k, term.hi / k
            ratio = v / pv if pv else math.nan
            inside = "yes" if lo <= pv <= hi else "no"
            extra = " (paper: +-0.003)" if sensor == "gyro" and t == "B" else ""
            out.append(f"  {t:4} {unit:14} {pv:10.4g} {_g(v, 11)} {_g(lo)} {_g(hi)} "
                       f"{ratio:7.3f}  {inside:6}  {term.tau_min_s:g}..{term.tau_max_s:g}"
                       f"{extra}")
        out.append("")
    return "\n".join(out)
