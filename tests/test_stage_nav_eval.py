"""The evaluation stage in-process (imuflow/stages/nav_eval.py): known offsets against a
truth give known errors, RMS, outage-end error and NEES; rows it cannot compare are counted;
against the autopilot's estimate (a reference) the same offsets are differences, named so."""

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


def test_a_reference_above_mean_sea_level_is_compared_vertically_only_with_msl_heights():
    """GLOBAL_POSITION_INT's MSL altitude: the vertical difference from an estimate above MSL
    too, none from one above the ellipsoid (the geoid height would pass for a difference)."""
    ref = truth(500)
    ref.alt_datum = "msl"
    for datum, down in (("msl", 1.5), ("ellipsoid", None)):
        sol, std = estimate(ref, np.full(500, 2.0))
        sol.alt_m = sol.alt_m - 1.5                     # 1.5 m below the reference
        sol.alt_datum = datum
        run = harness.run(NavEval, [("reference", ref), ("nav", NavRows(sol, std, np.zeros(500, np.uint32)))])
        s = run.final
        assert s["compared_with"] == "reference"
        assert s["rms_horizontal_gnss_m"] == pytest.approx(2.0, abs=1e-3)
        if down is None:
            assert np.isnan(s["rms_3d_gnss_m"])
            assert s["vertical"] == ("not compared: the estimate's heights are above ellipsoid, "
                                     "the reference's above msl")
        else:
            assert "vertical" not in s and s["rms_ned_gnss_m"][2] == pytest.approx(down, abs=1e-6)


def test_nothing_to_compare_is_a_warning():
    tr = truth(100)
    sol, std = estimate(tr, np.zeros(100))
    sol.t_ns = sol.t_ns + 10**12                         # long after the truth
    run = harness.run(NavEval, [("truth", tr), ("nav", NavRows(sol, std, np.zeros(100, np.uint32)))])
    assert run.final is None and "nothing to evaluate" in run.report.warnings[0].message


def moved(tr, north_m, east_m=0.0):
    """``tr`` moved north and east by the given metres (a reference that is not the truth)."""
    rm, rn = radii(LAT0)
    sol = tr.take(slice(None))
    sol.lat_rad = tr.lat_rad + north_m / (rm + 100.0)
    sol.lon_rad = tr.lon_rad + east_m / ((rn + 100.0) * np.cos(LAT0))
    return sol


def test_against_the_autopilots_estimate_the_offsets_are_differences_never_errors():
    ref = truth(500, alt=False)          # GLOBAL_POSITION_INT: no height above the ellipsoid
    ref.quat = np.full((500, 4), np.nan)  # ... and no attitude
    sol, std = estimate(ref, np.full(500, 2.0))
    run = harness.run(NavEval.from_params(keep_rows=True),
                      [("reference", ref), ("nav", NavRows(sol, std, np.zeros(500, np.uint32)))])
    s = run.final
    assert s["compared_with"] == "reference" and s["label"] == "difference from the autopilot's estimate"
    assert s["rms_horizontal_gnss_m"] == pytest.approx(2.0, abs=1e-3)
    assert "reference has no height" in s["vertical"]
    info = run.report.info
    assert info["summary"].startswith("difference from the autopilot's estimate")
    assert "error" not in info["summary"] and "rms_horizontal_gnss_m" not in info
    assert float(info["difference_rms_horizontal_gnss_m"]) == pytest.approx(2.0, abs=1e-3)
    assert all(e.kind == "reference" for e in run.stage.evaluated)
    assert np.isnan(np.concatenate([e.errors.att for e in run.stage.evaluated])).all()


def test_with_a_truth_and_a_reference_the_truth_leads_and_the_difference_is_added():
    tr = truth(600)
    ref = moved(truth(600, alt=False), 0.0, 1.0)      # the autopilot 1 m east of the truth
    sol, std = estimate(tr, np.full(600, 3.0))        # the filter 3 m north of it
    run = harness.run(NavEval, [("truth", tr), ("reference", ref),
                                ("nav", NavRows(sol, std, np.zeros(600, np.uint32)))])
    s = run.final
    assert s["compared_with"] == "truth" and s["rms_horizontal_gnss_m"] == pytest.approx(3.0, abs=1e-3)
    d = s["reference"]
    assert d["label"] == "difference from the autopilot's estimate"
    assert d["rms_horizontal_gnss_m"] == pytest.approx(np.hypot(3.0, 1.0), abs=1e-3)
    assert d["rms_ned_gnss_m"][1] == pytest.approx(1.0, abs=1e-3)
    info = run.report.info
    assert info["rms_horizontal_gnss_m"] == "3.000"
    assert info["reference_summary"].startswith("difference from the autopilot's estimate")


def test_the_kind_the_sender_states_decides_what_a_batch_is_compared_as():
    tr = truth(300)
    sol, std = estimate(tr, np.full(300, 1.5))
    stage = NavEval.from_params()
    stage.process(tr, "truth", kind="reference")       # the autopilot's estimate on `truth`
    stage.process(NavRows(sol, std, np.zeros(300, np.uint32)), "nav")
    s = stage.finish()
    assert s["compared_with"] == "reference" and set(stage.bases) == {"reference"}
    (note,) = stage.report.notes
    assert "kind 'reference'" in note.message and "difference" in note.message

