"""Drive cycles: FASTSim's bundled files, the NEDC from its regulation, user CSVs and bad input."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hev_rl import load_cycle
from hev_rl.errors import HevRlError
from hev_rl.sim.cycle import fastsim_cycle_names, nedc


def test_nedc_matches_regulation_figures():
    """UN ECE R83: 4 x ECE-15 (195 s each) + EUDC (400 s) = 1180 s, ~11.0 km, 120 km/h peak."""
    cyc = nedc()
    assert cyc.duration_s == 1180
    assert len(cyc) == 1181
    assert cyc.distance_km == pytest.approx(11.0, abs=0.05)
    assert cyc.max_speed_kmh == pytest.approx(120.0)
    kmh = cyc.speed_mps * 3.6
    urban = [kmh[k * 195:(k + 1) * 195 + 1] for k in range(4)]
    for part in urban[1:]:
        np.testing.assert_array_equal(part, urban[0])  # four identical urban parts
    assert urban[0].max() == pytest.approx(50.0)  # ECE-15 peaks at 50 km/h
    # Each part starts and ends at rest; the extra-urban part covers 6.955 km (R83).
    assert all(kmh[t] == 0 for t in (0, 195, 390, 585, 780, 1180))
    eudc_km = np.sum(cyc.speed_mps[781:] * cyc.dt_s[781:]) / 1000
    assert eudc_km == pytest.approx(6.955, abs=0.002)
    # Mean speeds: urban 18.7 km/h, extra-urban 62.6 km/h (R83 gives 18.77 and 62.6).
    assert np.mean(kmh[1:196]) == pytest.approx(18.7, abs=0.1)
    assert np.mean(kmh[781:]) == pytest.approx(62.6, abs=0.1)


@pytest.mark.parametrize("name", ["udds", "hwfet", "us06", "wltc_3b", "TSDC_tripno_42648_cycle"])
def test_bundled_cycles_equal_fastsims(name):
    logging.getLogger("fastsim").setLevel(logging.ERROR)
    from fastsim import cycle

    ref = cycle.Cycle.from_file(name)
    ours = load_cycle(name)
    np.testing.assert_array_equal(ours.time_s, ref.time_s)
    np.testing.assert_array_equal(ours.speed_mps, ref.mps)
    np.testing.assert_array_equal(ours.grade, ref.grade)


def test_config_names_select_the_documented_cycles():
    assert load_cycle("wltp_c3").duration_s == 1800
    np.testing.assert_array_equal(load_cycle("wltp_c3").speed_mps, load_cycle("wltc_3b").speed_mps)
    assert load_cycle("udds").distance_km == pytest.approx(11.99, abs=0.01)
    assert "wltc_3a" in fastsim_cycle_names()


def test_custom_csv(tmp_path):
    path = tmp_path / "ramp.csv"
    path.write_text("time_s,speed_mps,grade\n0,0,0\n1,1.5,0.01\n2,3.0,0.01\n3,0,0\n")
    cyc = load_cycle(str(path))
    assert cyc.name == "ramp"
    np.testing.assert_array_equal(cyc.speed_mps, [0, 1.5, 3.0, 0])
    np.testing.assert_array_equal(cyc.grade, [0, 0.01, 0.01, 0])
    no_grade = tmp_path / "flat.csv"
    no_grade.write_text("time_s,speed_mps\n0,0\n1,2\n")
    assert np.all(load_cycle(str(no_grade)).grade == 0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is empty"),
        ("time_s,speed_mps\n", "has a header but no data rows"),
        ("time,speed\n0,0\n1,1\n", "line 1: no column 'time_s'"),
        ("time_s,speed_mps\n0,0\n1,fast\n", "line 3: speed_mps='fast' is not a number"),
        ("time_s,speed_mps\n0,0\n1,nan\n", "line 3: speed_mps is not a finite number"),
        ("time_s,speed_mps\n0,0\n1,-2\n", "line 3: speed_mps=-2.0 is negative"),
        ("time_s,speed_mps\n0,0\n1,1\n1,2\n", "line 4: time_s=1.0 does not increase"),
        ("time_s,speed_mps\n0,0\n", "needs at least 2 samples"),
    ],
)
def test_bad_csv_is_a_one_line_error(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(HevRlError, match=message) as info:
        load_cycle(str(path))
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value)


def test_unknown_cycle_names_the_allowed_values():
    with pytest.raises(HevRlError, match=r"unknown cycle 'udd' \(did you mean udds"):
        load_cycle("udd")
    with pytest.raises(HevRlError, match="does not exist"):
        load_cycle("/nonexistent/cycle.csv")
