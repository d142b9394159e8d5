"""Every SP 1065 deviation at chosen cluster times with its EDF and bounds
(imuflow/allan/family.py), against allantools 2024.6: deviations, Greenhall / Table 7 EDF
and chi-square bounds, kind by kind."""

import contextlib
import io

import allantools
import numpy as np
import pytest
from allantools import ci as atci

from imuflow.allan.family import FAMILY, deviation_family

FS = 100.0
N = 100_000                  # every m below divides N: the estimators use the whole record
TAUS = [0.1, 1.0, 10.0, 100.0]
D = {"adev": 2, "oadev": 2, "mdev": 2, "tdev": 2, "hdev": 3, "ohdev": 3}
OVERLAPPING = {"adev": False, "oadev": True, "mdev": True, "tdev": True, "hdev": False,
               "ohdev": True}


@pytest.fixture(scope="module")
def record():
    rng = np.random.default_rng(21)
    white = rng.normal(0, 0.01, (N, 2))
    walk = np.cumsum(rng.normal(0, 2e-5, (N, 1)), axis=0) + rng.normal(0, 0.01, (N, 1))
    return np.hstack([white, walk])


def test_the_family_is_the_seven_deviations():
    assert FAMILY == ("adev", "oadev", "mdev", "tdev", "hdev", "ohdev", "totdev")


@pytest.mark.parametrize("kind", FAMILY)
def test_each_deviation_edf_and_bounds_equal_allantools(record, kind):
    fam = deviation_family(record, FS, [kind], TAUS)[kind]
    assert fam.taus.tolist() == TAUS and not fam.missing_taus
    for j in range(record.shape[1]):
        t, ref, _, _ = getattr(allantools, kind)(record[:, j], rate=FS, data_type="freq",
                                                 taus=np.array(TAUS))
        np.testing.assert_allclose(fam.dev[:, j], ref, rtol=1e-9)
        for i, m in enumerate(fam.m):
            alpha = int(fam.alpha[i, j])
            if kind == "totdev":
                ref_edf = atci.edf_totdev(N, int(m), alpha)
            else:
                with contextlib.redirect_stdout(io.StringIO()):
                    ref_edf = atci.edf_greenhall(alpha, D[kind], int(m), N + 1,
                                                 overlapping=OVERLAPPING[kind],
                                                 modified=kind in ("mdev", "tdev"))
            assert fam.edf[i, j] == pytest.approx(ref_edf, rel=1e-9), (kind, m, alpha)
            lo, hi = atci.confidence_interval(fam.dev[i, j], fam.edf[i, j], fam.confidence)
            assert fam.lo[i, j] == pytest.approx(lo, rel=1e-12)
            assert fam.hi[i, j] == pytest.approx(hi, rel=1e-12)


def test_the_noise_type_comes_from_the_model_when_given(record):
    white = {"Q": 0.0, "N": 1e-4, "B": 0.0, "K": 0.0, "R": 0.0}
    walk = {"Q": 0.0, "N": 0.0, "B": 0.0, "K": 1e-3, "R": 0.0}
    fam = deviation_family(record[:, :2], FS, ["oadev"], TAUS, models=[white, walk])["oadev"]
    assert fam.alpha[:, 0].tolist() == [0, 0, 0, 0] and fam.alpha[:, 1].tolist() == [-2] * 4


def test_a_tau_longer_than_the_record_is_reported_missing(record):
    fam = deviation_family(record[:2000], FS, ["oadev", "totdev"], [1.0, 1000.0])
    assert fam["oadev"].missing_taus == [1000.0] and fam["oadev"].taus.tolist() == [1.0]


def test_totdev_of_a_split_record_uses_the_longest_segment(record):
    breaks = np.zeros(N, bool)
    breaks[30_000] = True
    fam = deviation_family(record, FS, ["totdev"], [1.0], breaks=breaks)["totdev"]
    assert "longest of 2 segments (70000 samples)" in fam.note
    _, ref, _, _ = allantools.totdev(record[30_000:, 0], rate=FS, data_type="freq",
                                     taus=np.array([1.0]))
    assert fam.dev[0, 0] == pytest.approx(ref[0], rel=1e-9)
