"""Vehicles: our derivation of FASTSim's derived quantities, for every row of its DB."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hev_rl.errors import HevRlError
from hev_rl.sim.vehicle import db_ids, load_vehicle

DERIVED_ARRAYS = ("fc_kw_out_array", "fc_eff_array", "mc_kw_out_array", "mc_kw_in_array",
                  "mc_full_eff_array")


def fastsim_vehicle(db_id: int, **overrides):
    """FASTSim's vehicle built from its DB row with the inputs changed (as a user's CSV would)."""
    logging.getLogger("fastsim").setLevel(logging.ERROR)
    from fastsim import vehicle

    frame = vehicle.DEFAULT_VEHDF.copy().set_index("selection", drop=False)
    for key, value in overrides.items():
        frame.loc[db_id, key] = value
    return vehicle.Vehicle.from_df(frame, db_id, veh_file=None)


@pytest.mark.parametrize("db_id", db_ids())
def test_derived_quantities_equal_fastsims(db_id):
    ours = load_vehicle(db_id)
    ref = fastsim_vehicle(db_id)
    assert ours.veh_kg == ref.veh_kg
    assert ours.max_trac_mps2 == ref.max_trac_mps2
    assert ours.no_elec_sys == ref.no_elec_sys
    assert ours.no_elec_aux == ref.no_elec_aux
    assert ours.max_fc_eff_kw == ref.max_fc_eff_kw
    assert ours.mc_peak_eff == ref.mc_peak_eff
    assert ours.max_regen_kwh == ref.max_regen_kwh
    for name in DERIVED_ARRAYS:
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name), err_msg=name)


@pytest.mark.parametrize("overrides", [{"ess_max_kwh": 12.0}, {"fc_max_kw": 50.0},
                                       {"mc_max_kw": 80.0, "cargo_kg": 300.0}])
def test_overrides_propagate_like_fastsims(overrides):
    """A bigger battery or a smaller engine changes the mass and the efficiency tables."""
    ours = load_vehicle(12, overrides)
    ref = fastsim_vehicle(12, **overrides)
    base = load_vehicle(12)
    assert ours.veh_kg == ref.veh_kg != base.veh_kg
    for name in DERIVED_ARRAYS:
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name), err_msg=name)


def test_override_changes_the_simulation():
    from hev_rl import simulate

    small = simulate(12, "wltp_c3")
    big = simulate(load_vehicle(12, {"ess_max_kwh": 20.0}), "wltp_c3")
    assert big.final_soc > small.final_soc  # same energy from a bigger battery
    assert big.vehicle.veh_kg > small.vehicle.veh_kg


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"ess_max_kwhh": 3}, "unknown vehicle parameter 'ess_max_kwhh'.*did you mean ess_max_kwh"),
        ({"ess_max_kwh": "big"}, "ess_max_kwh: 'big' is not a number"),
        ({"ess_max_kwh": -1}, "ess_max_kwh=-1.0: must be >= 0"),
        ({"min_soc": 0.95}, "min_soc must be below max_soc"),
        ({"trans_eff": 1.5}, r"trans_eff=1.5: must be within \[0, 1\]"),
        ({"fc_eff_type": "Steam"}, "fc_eff_type='Steam': allowed SI, Atkinson"),
        ({"stop_start": "maybe"}, "stop_start: 'maybe' is not true or false"),
        ({"fc_eff_map": [0.1, 0.2]}, "fc_eff_map has 2 values but fc_pwr_out_perc has 12"),
    ],
)
def test_bad_overrides_are_one_line_errors(overrides, message):
    with pytest.raises(HevRlError, match=message) as info:
        load_vehicle(12, overrides)
    assert "\n" not in str(info.value)


def test_unknown_db_row():
    with pytest.raises(HevRlError, match=r"vehicle.db_id=99 is not in FASTSim's vehicle DB: allowed 1..70"):
        load_vehicle(99)
