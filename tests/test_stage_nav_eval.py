"""The evaluation stage in-process (imuflow/stages/nav_eval.py): known offsets against a
truth give known errors, RMS, outage-end error and NEES; rows it cannot compare are counted."""

import numpy as np
import pytest

from imuflow.ins.earth import radii
from imuflow.ins.rows import NavRows
from imuflow.ins.strapdown import NavSolution
from imuflow.msg.flags import NavFlag
from imuflow.stages import NavEval, harness

LAT0 = np.radians(40.0)


def truth(n=3001, dt_ns=100_000_000, alt=True):
    t = np.arange(n, dtype=np.int64) * dt_ns
    lat = np.full(n, LAT0)
    return NavSolution(t, lat, np.full(n, np.radians(120.0)), np.full(n, 100.0 if alt else np.nan),
                       np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)))


def estimate(tr, north_m, std_m=5.0):
    """The truth moved ``north_m`` (n,) metres north, with 1-sigma ``std_m`` on every state."""
    rm, _ = radii(LAT0)
    sol = tr.take(slice(None))
    sol.lat_rad = tr.lat_rad + north_m / (rm + 100.0)
    sol.alt_m = np.full(len(tr), 100.0)
    std = np.full((len(tr), 15), std_m)
    return sol, std


def test_known_offsets_give_known_rms_outage_error_and_nees():
    tr = truth()
    outage = (tr.t_ns > 121.5e9) & (tr.t_ns <= 150e9)
    north = np.where(outage, 40.0, 3.0)
    sol, std = estimate(tr, north)
    flags = np.where(outage, int(NavFlag.GNSS_OUTAGE), 0).astype(np.uint32)
    run = harness.run(NavEval, [("truth", tr), ("nav", NavRows(sol, std, flags))])
    s = run.final
    assert s["rms_horizontal_gnss_m"] == pytest.approx(3.0, abs=1e-3)
    (o,) = s["outages"]
    assert o["end_s"] == pytest.approx(150.0) and o["ned_m"][0] == pytest.approx(40.0, abs=1e-3)
    # an error north only, 1-sigma 5 m: NEES (3/5)^2 outside the outage, (40/5)^2 inside
    assert s["mean_nees"] == pytest.approx(np.mean(np.where(outage, 64.0, 0.36)), rel=1e-6)
    assert s["nees_states"].startswith("pN pE pD vN vE vD (6)")


def test_rows_it_cannot_compare_are_counted():
    tr = truth(1001)
    sol, std = estimate(tr, np.zeros(1001))
    early = sol.take(slice(None))
    early.t_ns = early.t_ns - 5_000_000_000             # 50 rows before the truth starts
    sol.lat_rad[100:150] = np.nan                       # the filter not aligned
    run = harness.run(NavEval, [("truth", tr.take(slice(0, 1001))),
                                ("nav", NavRows(early.take(slice(0, 100)), std[:100], np.zeros(100, np.uint32))),
                                ("nav", NavRows(sol.take(slice(100, None)), std[100:], np.zeros(901, np.uint32)))])
    c = run.report.counters
    assert c["nav_before_truth"] == 50 and c["nav_not_aligned"] == 50
    assert run.final["rms_horizontal_gnss_m"] == pytest.approx(0.0, abs=1e-6)


def test_a_truth_without_altitude_is_compared_horizontally_only():
    tr = truth(500, alt=False)
    sol, std = estimate(tr, np.full(500, 2.0))
    run = harness.run(NavEval, [("truth", tr), ("nav", NavRows(sol, std, np.zeros(500, np.uint32)))])
    assert run.final["rms_horizontal_gnss_m"] == pytest.approx(2.0, abs=1e-3)
    assert np.isnan(run.final["rms_3d_gnss_m"]) and "not compared" in run.final["vertical"]


def test_heights_above_another_datum_than_the_truths_are_not_compared():
    """An estimate above mean sea level against an ellipsoidal truth: like with like, so
    the horizontal only (a geoid height of 20 m would otherwise pass for a vertical error)."""
    tr = truth(500)
    sol, std = estimate(tr, np.full(500, 2.0))
    sol.alt_m = sol.alt_m - 20.0
    sol.alt_datum = "msl"
    run = harness.run(NavEval, [("truth", tr), ("nav", NavRows(sol, std, np.zeros(500, np.uint32)))])
    assert run.final["rms_horizontal_gnss_m"] == pytest.approx(2.0, abs=1e-3)
    assert np.isnan(run.final["rms_3d_gnss_m"])
    assert run.final["vertical"] == ("not compared: the estimate's heights are above msl, the "
                                     "truth's above ellipsoid")


def test_nothing_to_compare_is_a_warning():
    tr = truth(100)
    sol, std = estimate(tr, np.zeros(100))
    sol.t_ns = sol.t_ns + 10**12                         # long after the truth
    run = harness.run(NavEval, [("truth", tr), ("nav", NavRows(sol, std, np.zeros(100, np.uint32)))])
    assert run.final is None and "nothing to evaluate" in run.report.warnings[0].message
