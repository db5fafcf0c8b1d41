"""How close, to the bit, our loop comes to FASTSim 2.1.5's own Python `SimDrive`.

    python scripts/check_bitwise.py

Runs every vehicle-cycle-start combination of tests/test_fidelity.py through both (the five
paper vehicles on WLTP-C3, UDDS, HWFET and US06, and FASTSim's other hybrids on six more
bundled cycles, from FASTSim's start and from min_soc + 0.05; conventional and battery-electric
vehicles on two cycles) and compares ten per-step traces. Prints, per group, how many runs are
equal to the last bit in every trace, the largest absolute difference elsewhere, and the worst
energy audit error of FASTSim's run and of ours. The suite
checks the tolerances; this script says how far inside them we are.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_fidelity import (  # noqa: E402  (the suite's own case lists, not a copy)
    OTHER_CYCLES,
    OTHER_HYBRIDS,
    OTHER_POWERTRAINS,
    PAPER_CYCLES,
    PAPER_VEHICLES,
)

# Our trace name -> FASTSim's SimDrive attribute.
TRACES = {"mps_ach": "mps_ach", "soc": "soc", "fc_kw_out": "fc_kw_out_ach",
          "fc_kw_in": "fc_kw_in_ach", "ess_kw_out": "ess_kw_out_ach",
          "mc_mech_kw_out": "mc_mech_kw_out_ach", "mc_elec_kw_in": "mc_elec_kw_in_ach",
          "trans_kw_out": "trans_kw_out_ach", "fric_brake_kw": "cyc_fric_brake_kw",
          "cur_max_trans_kw_out": "cur_max_trans_kw_out"}


def fastsim_run(db_id: int, cycle_file: str, init_soc: float | None
                ) -> tuple[dict[str, np.ndarray], float]:
    """FASTSim's per-step traces and its energy audit error."""
    from fastsim import cycle, simdrive, vehicle

    sd = simdrive.SimDrive(cycle.Cycle.from_file(cycle_file), vehicle.Vehicle.from_vehdb(db_id))
    sd.sim_drive(init_soc)
    traces = {ours: np.asarray(getattr(sd, theirs), dtype=float) for ours, theirs in TRACES.items()}
    return traces, float(sd.energy_audit_error)


def cases() -> list[tuple[str, int, str, str, str]]:
    """(group, DB row, our cycle name, FASTSim's cycle file, start)."""
    out = []
    for start in ("default", "cs"):
        out += [("paper vehicles", db, name, file, start)
                for db in PAPER_VEHICLES.values() for name, file in PAPER_CYCLES.items()]
        out += [("other hybrids", db, c, c, start) for db in OTHER_HYBRIDS for c in OTHER_CYCLES]
    out += [("conventional, electric", db, c, c, "default")
            for db in OTHER_POWERTRAINS for c in ("udds", "us06")]
    return out


def main() -> None:
    logging.getLogger("fastsim").setLevel(logging.ERROR)
    from hev_rl import simulate
    from hev_rl.errors import HevRlError
    from hev_rl.sim.vehicle import load_vehicle

    began = time.perf_counter()
    groups: dict[str, dict[str, float]] = {}
    for group, db_id, name, file, start in cases():
        init_soc = None if start == "default" else load_vehicle(db_id).min_soc + 0.05
        try:
            ref, ref_audit = fastsim_run(db_id, file, init_soc)
        except ValueError:  # FASTSim refuses this HEV start (tested in the suite); skip it
            continue
        try:
            ours = simulate(db_id, name, init_soc=init_soc)
        except HevRlError:
            continue
        diff = max(float(np.max(np.abs(ours.trace(k) - v))) for k, v in ref.items())
        g = groups.setdefault(group, {"runs": 0, "bitwise": 0, "max_diff": 0.0,
                                      "audit_fastsim": 0.0, "audit_ours": 0.0})
        g["runs"] += 1
        g["bitwise"] += diff == 0.0
        g["max_diff"] = max(g["max_diff"], diff)
        g["audit_fastsim"] = max(g["audit_fastsim"], abs(ref_audit))
        g["audit_ours"] = max(g["audit_ours"], abs(ours.energy_audit_error))
    total = {k: sum(g[k] for g in groups.values()) for k in ("runs", "bitwise")}
    for group, g in groups.items():
        print(f"{group:24s} {g['bitwise']:3d} of {g['runs']:3d} runs equal to the last bit; "
              f"largest difference elsewhere {g['max_diff']:.2e}; worst energy audit error "
              f"FASTSim {100 * g['audit_fastsim']:.3f} %, ours {100 * g['audit_ours']:.3f} %")
    print(f"{'all':24s} {total['bitwise']:3d} of {total['runs']:3d} runs equal to the last bit "
          f"({time.perf_counter() - began:.0f} s)")


if __name__ == "__main__":
    main()
