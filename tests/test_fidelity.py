"""Reference tier: our loop against FASTSim 2.1.5's own Python `SimDrive`.

Tolerances are the project's (issue 2): fuel and battery kWh within 0.5 % (or 0.005 kWh), final
SOC within 0.002, maximum speed miss within 0.02 m/s. Beyond them, the per-step traces of the
paper's runs are compared too: the re-code evaluates FASTSim's expressions in FASTSim's order
and agrees to within rounding (most runs bit for bit; see README, "Other checks").
"""

from __future__ import annotations

import numpy as np
import pytest

from hev_rl import simulate
from hev_rl.errors import HevRlError

PAPER_VEHICLES = {"prius": 12, "volt": 13, "cmax": 14, "i3": 15, "sonata": 16}
PAPER_CYCLES = {"wltp_c3": "wltc_3b", "udds": "udds", "hwfet": "hwfet", "us06": "us06"}

# FASTSim's other hybrids (HEVs, a stop-start HEV, two fuel-cell HEVs) on more bundled cycles,
# one with road grade (TSDC), one beyond the traction limit (accel).
OTHER_HYBRIDS = (9, 10, 11, 23, 24, 35, 36, 55, 63)
OTHER_CYCLES = ("wltc_3a", "udds", "us06", "NREL13", "TSDC_tripno_42648_cycle", "accel")
# Conventional and battery-electric vehicles run through the same loop.
OTHER_POWERTRAINS = (1, 7, 27, 17, 19, 22)


def assert_matches(ours, ref):
    def close(a, b):
        return abs(a - b) <= max(0.005, 0.005 * abs(b))

    assert close(ours.fuel_kwh, ref["fuel_kwh"]), (ours.fuel_kwh, ref["fuel_kwh"])
    assert close(ours.ess_kwh, ref["ess_kwh"]), (ours.ess_kwh, ref["ess_kwh"])
    assert abs(ours.final_soc - ref["final_soc"]) <= 0.002
    assert abs(ours.max_speed_miss_mps - ref["max_speed_miss_mps"]) <= 0.02
    # Our audit closes within 0.2 % wherever FASTSim's does. In a few runs FASTSim's own rule
    # control loses energy (its motor delivers more than the wheels take and the engine output
    # is clipped at zero); a faithful re-code loses the same, so there ours must be no worse.
    # (Ours also counts the wheels' rotational energy, which FASTSim's audit leaves out.)
    if abs(ref["energy_audit_error"]) < 0.002:
        assert abs(ours.energy_audit_error) < 0.002
    else:
        assert abs(ours.energy_audit_error) <= abs(ref["energy_audit_error"]) + 1e-4


def cs_start(ref_db_id: int) -> float:
    from hev_rl.sim.vehicle import load_vehicle

    return load_vehicle(ref_db_id).min_soc + 0.05


@pytest.mark.parametrize("cycle", PAPER_CYCLES)
@pytest.mark.parametrize("vehicle", PAPER_VEHICLES)
@pytest.mark.parametrize("start", ["default", "charge_sustaining"])
def test_paper_vehicles_match_fastsim(vehicle, cycle, start, fastsim_reference):
    db_id = PAPER_VEHICLES[vehicle]
    init_soc = None if start == "default" else cs_start(db_id)
    ref = fastsim_reference(db_id, PAPER_CYCLES[cycle], init_soc)
    ours = simulate(vehicle, cycle, init_soc=init_soc)
    assert_matches(ours, ref)
    for name, values in ref["traces"].items():
        np.testing.assert_allclose(ours.trace(name), values, rtol=0, atol=1e-9, err_msg=name)


# The default run keeps UDDS for every other hybrid; the other five cycles are `slow` (108
# FASTSim Python runs in all would take a third of the 4-minute budget).
_OTHER_CYCLE_PARAMS = [c if c == "udds" else pytest.param(c, marks=pytest.mark.slow)
                       for c in OTHER_CYCLES]


@pytest.mark.parametrize("cycle", _OTHER_CYCLE_PARAMS)
@pytest.mark.parametrize("db_id", OTHER_HYBRIDS)
@pytest.mark.parametrize("start", ["default", "charge_sustaining"])
def test_other_hybrids_match_fastsim(db_id, cycle, start, fastsim_reference):
    init_soc = None if start == "default" else cs_start(db_id)
    try:
        ref = fastsim_reference(db_id, cycle, init_soc)
    except ValueError as exc:
        # FASTSim refuses a charge-balanced start that ends outside the SOC window; so do we.
        assert "outside range" in str(exc)
        with pytest.raises(HevRlError, match="outside"):
            simulate(db_id, cycle, init_soc=init_soc)
        return
    assert_matches(simulate(db_id, cycle, init_soc=init_soc), ref)


@pytest.mark.parametrize("cycle", ("udds", "us06"))
@pytest.mark.parametrize("db_id", OTHER_POWERTRAINS)
def test_conventional_and_electric_match_fastsim(db_id, cycle, fastsim_reference):
    assert_matches(simulate(db_id, cycle), fastsim_reference(db_id, cycle, None))


def test_hev_default_start_is_fastsims_charge_balance(fastsim_reference):
    """For an HEV, FASTSim iterates the start SOC to charge balance; ours lands on the same."""
    ours = simulate(36, "udds")
    assert ours.hev_soc_passes > 1
    ref = fastsim_reference(36, "udds", None)
    assert ours.init_soc == pytest.approx(float(ref["traces"]["soc"][0]), abs=1e-12)
