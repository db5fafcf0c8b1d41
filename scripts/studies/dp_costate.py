"""DP's costate along its own charge-sustaining run, beside A-ECMS's s: what a causal controller
would have to estimate.

    python scripts/studies/dp_costate.py [--vehicles prius,sonata] [--cycles wltp_c3,udds,nedc,...]

For each (vehicle, cycle), from the charge-sustaining start, the DP's price of charge at every
step of its run: -dJ/dSOC of its cost-to-go at the run's SOC (a centred difference over six grid
points), in kJ of fuel per kJ of battery output (divided by the battery's kJ per unit SOC and its
one-way efficiency). Prints its median and 10th-90th percentiles per cycle, and A-ECMS's
calibrated s0 for the vehicle. Output: scripts/results/dp_costate.txt.
"""

from __future__ import annotations

import argparse

import numpy as np


def costate_along_run(vehicle: str, cycle: str) -> np.ndarray:
    from hev_rl.optimal.dp import _simulated, solve_dp
    from hev_rl.optimal.problem import default_settings, make_problem
    from hev_rl.sim import physics as P
    from hev_rl.simulate import resolve_cycle, resolve_vehicle

    veh = resolve_vehicle(vehicle)
    solution = solve_dp(make_problem(veh, resolve_cycle(cycle), "cs", default_settings()))
    traces = _simulated(solution.problem, solution.actions)
    grid, cost_to_go = solution.problem.soc_grid, solution.cost_to_go_kj
    kj_per_soc = veh.ess_max_kwh * 3600.0
    price = np.empty(len(traces))
    for i, soc in enumerate(traces[:, P.SOC]):
        k = int(np.clip(np.searchsorted(grid, soc), 3, grid.size - 4))
        slope = (cost_to_go[i, k + 3] - cost_to_go[i, k - 3]) / (grid[k + 3] - grid[k - 3])
        price[i] = -slope / kj_per_soc * veh.kernel.ess_eff_sqrt
    return price


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,sonata")
    parser.add_argument("--cycles", default="wltp_c3,udds,hwfet,nedc,us06")
    args = parser.parse_args()
    from hev_rl.optimal.aecms import calibration
    from hev_rl.simulate import resolve_vehicle

    for vehicle in args.vehicles.split(","):
        calib = calibration(resolve_vehicle(vehicle), trip=False)
        print(f"{vehicle}: A-ECMS s0 {calib.equivalence_factor:.3f} (k {calib.soc_feedback:g}, "
              f"kinetic share {calib.soc_ref_kinetic:g})")
        for cycle in args.cycles.split(","):
            price = costate_along_run(vehicle, cycle)
            price = price[np.isfinite(price) & (np.abs(price) < 10)]
            p10, median, p90 = np.quantile(price, [0.1, 0.5, 0.9])
            print(f"  {cycle:8s} DP's price of charge: median {median:.3f}, 10-90 % "
                  f"{p10:.3f}-{p90:.3f} ({100 * (p90 - p10) / median:.1f} % of the median)")


if __name__ == "__main__":
    main()
