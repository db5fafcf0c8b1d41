"""DP's refining passes: what each costs, and what keeping the cheapest of k of them gives.

    python scripts/dp_passes.py [--vehicles prius,...,rav4] [--cycles wltp_c3]
                                [--start-costs-kj 0,30] [--passes 8] [--jobs 2]

For each (vehicle, cycle, start price), from the charge-sustaining start, on the problem
experiment=cs poses (load-point shifting), the DP with up to --passes backward passes
(grid.refine_gap as conf/optimal.yaml has it: a run within it above the relaxed pass's
estimate is not refined). Each refining pass takes the last forward run's engine and motor
power as the state the grid does not carry, and refining goes on while each pass's run is the
cheapest yet (hev_rl/optimal/dp.py). Printed per cell: the relaxed pass's estimate (the lower
bound), the forward run's cost after each pass, kWh, in the DP's own terms (fuel + starts at
their price + speed-miss penalty + the end SOC at the prices solved with), of the last of the
solves that settle the end SOC's prices; the pass kept; what keeping the cheapest of the first
2, 4 and --passes gives against the first pass alone; and the kept run's distance above the
bound. grid.backward_passes is chosen on this: its default cycle is WLTP-C3, the training
cycle.
Output: scripts/results/dp_passes.txt.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor


def _cell(args: tuple[str, str, float, int]) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.optimal.dp import solve_dp
    from hev_rl.optimal.problem import make_problem
    from hev_rl.resolve import optimal_settings, resolve_cycle, resolve_vehicle

    vehicle, cycle, start_cost_kj, passes = args
    settings = optimal_settings(load_shifting=True, start_cost_kj=start_cost_kj,
                                backward_passes=passes)
    began = time.perf_counter()
    dp = solve_dp(make_problem(resolve_vehicle(vehicle), resolve_cycle(cycle), "cs", settings))
    costs = [kj / 3600.0 for kj in dp.pass_forward_kj]
    bound = dp.bound_kj / 3600.0

    def change(kwh: float) -> float:
        return 100 * (kwh / costs[0] - 1)

    return {"vehicle": vehicle, "cycle": cycle, "start_kj": start_cost_kj, "bound_kwh": bound,
            "passes_kwh": " ".join(f"{c:.5f}" for c in costs), "kept": dp.kept_pass,
            "best_of_2_pct": change(min(costs[:2])), "best_of_4_pct": change(min(costs[:4])),
            f"best_of_{passes}_pct": change(min(costs)),
            "kept_above_bound_pct": 100 * (min(costs) / bound - 1),
            "solve_s": time.perf_counter() - began}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,volt,cmax,i3,sonata,cmax_hev,yaris,"
                                              "prius_two,corolla_cross,rav4")
    parser.add_argument("--cycles", default="wltp_c3")
    parser.add_argument("--start-costs-kj", default="0,30")
    parser.add_argument("--passes", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()

    from hev_rl.report import format_table
    from hev_rl.resolve import optimal_settings

    cells = [(v, c, float(k), args.passes) for v in args.vehicles.split(",")
             for c in args.cycles.split(",") for k in args.start_costs_kj.split(",")]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(_cell, cells))
    print(f"DP from the charge-sustaining start, load shifting, up to {args.passes} backward "
          f"passes (refine_gap {optimal_settings().refine_gap}); forward cost per pass in the "
          "DP's own terms, kWh (bound: the relaxed pass's estimate); best_of_k: the cheapest of "
          "the first k against the first, %")
    print(format_table(rows, list(rows[0]), digits=5))
    for k in sorted({2, 4, args.passes}):
        gain = min(r[f"best_of_{k}_pct"] for r in rows)
        print(f"the cheapest of the first {k} passes: at most {-gain:.4f} % below the first")
    if args.passes > 4:
        beyond = max(r["best_of_4_pct"] - r[f"best_of_{args.passes}_pct"] for r in rows)
        print(f"passes 5-{args.passes} win at most {beyond:.4f} % over the cheapest of 4")


if __name__ == "__main__":
    main()
