"""Navigation-error evaluation: errors, summaries and NEES against constructed cases."""

import math

import numpy as np
import pytest

from imuflow.ins import earth, evaluate
from imuflow.ins.attitude import quat_multiply, rotvec_to_quat
from imuflow.ins.strapdown import NavSolution
from imuflow.sim.trajectory import from_segments


def test_compare_and_summary_against_known_errors():
    tr = from_segments([{"kind": "straight", "duration_s": 10}], {"speed_mps": 20}, 10.0)
    rm, rn = earth.radii(tr.lat_rad)
    off = np.where(tr.t_s > 5, 10.0, 1.0)
    nav = NavSolution(tr.t_ns, tr.lat_rad + off / (rm + tr.alt_m), tr.lon_rad,
                      tr.alt_m - 2.0, tr.vel_ned + [0.1, 0, 0],
                      quat_multiply(rotvec_to_quat([0, 0, 0.01]), tr.quat))
    e = evaluate.compare(nav, tr)
    np.testing.assert_allclose(e.ned[:, 0], off, rtol=1e-9)
    np.testing.assert_allclose(e.ned[:, 2], 2.0, atol=1e-9)
    np.testing.assert_allclose(e.vel[:, 0], 0.1, atol=1e-12)
    np.testing.assert_allclose(e.att, np.tile([0, 0, 0.01], (len(tr), 1)), atol=1e-12)
    s = evaluate.summarize(e, outages=[(tr.t_ns[50], tr.t_ns[-1])])
    assert s["rms_horizontal_gnss_m"] == pytest.approx(1.0)
    assert s["outages"][0]["ned_m"][0] == pytest.approx(10.0)
    assert s["max_3d_m"] == pytest.approx(math.hypot(10, 2))
    assert "outage" in evaluate.format_summary(s)
    assert evaluate.outages_from_fixes([0, 10**9, 5 * 10**9, 6 * 10**9]) == [(10**9, 5 * 10**9)]


def test_nees_of_gaussian_samples_averages_to_its_dimension():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    P = a @ a.T + 6 * np.eye(6)
    x = rng.multivariate_normal(np.zeros(6), P, 20000)
    assert evaluate.nees(x, P).mean() == pytest.approx(6.0, rel=0.02)
    lo, hi = evaluate.nees_bounds(6, 50)
    assert lo < 6 < hi and hi - lo < evaluate.nees_bounds(6, 10)[1] - evaluate.nees_bounds(6, 10)[0]
