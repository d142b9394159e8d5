"""imuflow.ins.datum: the datum of a fix table (never MSL labelled as ellipsoidal) and one
datum for a run, conversions with the geoid height the source gives."""

import numpy as np
import pytest

from imuflow.ins.datum import DatumKeeper, fix_table_altitude


def test_a_table_without_datum_columns_is_ellipsoidal():
    alt, datum, geoid = fix_table_altitude({"alt_m": np.array([5.0])})
    assert datum == "ellipsoid" and alt.tolist() == [5.0] and geoid is None


def test_ellipsoid_heights_of_every_fix_state_the_ellipsoid_with_the_geoid_height():
    alt, datum, geoid = fix_table_altitude({"alt_ellipsoid_m": np.array([620.0, 621.0]),
                                            "alt_msl_m": np.array([600.0, 601.0])})
    assert datum == "ellipsoid" and alt.tolist() == [620.0, 621.0]
    assert geoid.tolist() == [20.0, 20.0]


def test_one_fix_without_ellipsoid_height_makes_the_table_msl():
    alt, datum, geoid = fix_table_altitude({"alt_ellipsoid_m": np.array([620.0, np.nan]),
                                            "alt_msl_m": np.array([600.0, 601.0]),
                                            "alt_m": np.array([620.0, 601.0])})
    assert datum == "msl" and alt.tolist() == [600.0, 601.0]
    assert geoid[0] == 20.0 and np.isnan(geoid[1])


def test_a_fix_without_any_height_does_not_decide():
    _, datum, _ = fix_table_altitude({"alt_ellipsoid_m": np.array([620.0, np.nan]),
                                      "alt_msl_m": np.array([600.0, np.nan])})
    assert datum == "ellipsoid"


def test_msl_only_and_a_stated_datum():
    assert fix_table_altitude({"alt_msl_m": np.array([588.8])})[1] == "msl"
    alt, datum, _ = fix_table_altitude({"alt_m": np.array([1.0]), "alt_datum": "msl"})
    assert datum == "msl"
    with pytest.raises(ValueError, match="alt_datum 'geoid'"):
        fix_table_altitude({"alt_m": np.array([1.0]), "alt_datum": "geoid"})


def test_the_run_keeps_the_first_datum_and_converts_with_the_geoid_height():
    k = DatumKeeper()
    first = k.heights({"alt_msl_m": np.array([600.0])})                 # MSL, N unknown
    assert k.datum == "msl" and first.tolist() == [600.0]
    # an ellipsoidal fix with both heights: converted with its own N
    got = k.heights({"alt_ellipsoid_m": np.array([622.0]), "alt_msl_m": np.array([602.0])})
    assert got.tolist() == [602.0] and k.geoid_m == 20.0
    # a later ellipsoidal fix without N: the last N known
    got = k.heights({"alt_m": np.array([625.0]), "alt_datum": "ellipsoid"})
    assert got.tolist() == [605.0] and k.dropped == 0


def test_a_height_that_cannot_be_converted_is_dropped_and_counted():
    k = DatumKeeper()
    k.heights({"alt_m": np.array([620.0])})                             # ellipsoid
    got = k.heights({"alt_msl_m": np.array([600.0])})                   # MSL, no N ever
    assert np.isnan(got[0]) and k.dropped == 1
