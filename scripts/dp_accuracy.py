"""DP's stated accuracy on the charge-sustaining benchmark: its default grid against a finer one.

    python scripts/dp_accuracy.py [--vehicles prius,...,rav4] [--cycles wltp_c3,udds,hwfet,nedc,us06]
                                  [--start-cost-kj 30] [--no-load-shifting]
                                  [--fine-soc-points 8000] [--fine-action-points 161] [--jobs 2]

For each (vehicle, cycle), from the charge-sustaining start, on the problem experiment=cs poses
(load-point shifting, starts at --start-cost-kj; the DP over SOC and the engine's state), the DP
at the default grid (conf/optimal.yaml) and at the finer one: the scored fuel of each (the
SOC-corrected fuel plus the starts at their price: what every table scores, and what the DP
minimises), their relative difference, the DP's estimate gap (its
relaxed backward pass's cost against the simulated run's) and the end SOC. The largest
difference over the cells is the DP's stated grid error (`stated_error` in
hev_rl/optimal/dp.py): a strategy whose SOC-corrected fuel lies below the default DP's by more
than that has found something the DP's grid misses. Output: scripts/results/dp_accuracy.txt.
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor


def _cell(args: tuple[str, str, int, int, dict]) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import time

    from hev_rl.benchmarks import optimal
    from hev_rl.sim.drive import scored_fuel_kwh

    vehicle, cycle, soc_points, action_points, problem = args
    began = time.perf_counter()
    default = optimal(vehicle, cycle, "dp", "cs", **problem)
    middle = time.perf_counter()
    fine = optimal(vehicle, cycle, "dp", "cs", soc_points=soc_points, action_points=action_points,
                   **problem)
    price = problem["start_cost_kj"]
    default_kwh, fine_kwh = scored_fuel_kwh(default, price), scored_fuel_kwh(fine, price)
    return {"vehicle": vehicle, "cycle": cycle,
            "default_kwh": default_kwh, "fine_kwh": fine_kwh,
            "fine_vs_default_pct": 100 * (fine_kwh / default_kwh - 1),
            "default_starts": default.engine_starts, "fine_starts": fine.engine_starts,
            "default_gap_pct": 100 * default.estimate_gap, "fine_gap_pct": 100 * fine.estimate_gap,
            "default_d_soc": default.final_soc - default.init_soc,
            "fine_d_soc": fine.final_soc - fine.init_soc,
            "default_s": middle - began, "fine_s": time.perf_counter() - middle}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,volt,cmax,i3,sonata,cmax_hev,yaris,"
                                              "prius_two,corolla_cross,rav4")
    parser.add_argument("--cycles", default="wltp_c3,udds,hwfet,nedc,us06")
    parser.add_argument("--start-cost-kj", type=float, default=30.0,
                        help="a start's price, kJ (conf/experiment/cs.yaml's)")
    parser.add_argument("--no-load-shifting", action="store_true",
                        help="the engine never gives more than the road asks")
    parser.add_argument("--fine-soc-points", type=int, default=8000)
    parser.add_argument("--fine-action-points", type=int, default=161)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()

    from hev_rl.optimal.dp import stated_error
    from hev_rl.report import format_table
    from hev_rl.resolve import optimal_settings as default_settings

    problem = {"load_shifting": not args.no_load_shifting, "start_cost_kj": args.start_cost_kj}
    cells = [(v, c, args.fine_soc_points, args.fine_action_points, problem)
             for v in args.vehicles.split(",") for c in args.cycles.split(",")]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(_cell, cells))
    base = default_settings()
    print(f"DP from the charge-sustaining start: default grid {base.soc_points} x "
          f"{base.action_points} against {args.fine_soc_points} x {args.fine_action_points} "
          f"(SOC points x action points); load shifting {problem['load_shifting']}, start cost "
          f"{problem['start_cost_kj']:g} kJ; scored fuel, kWh")
    print(format_table(rows, list(rows[0]), digits=4))
    worst = max(abs(r["fine_vs_default_pct"]) for r in rows)
    below = min(r["fine_vs_default_pct"] for r in rows)
    error = stated_error(problem["load_shifting"], problem["start_cost_kj"])
    verdict = ("none stated for this problem" if error is None else
               f"{100 * error:.2f} % -> {'holds' if worst <= 100 * error else 'DOES NOT HOLD'}")
    print(f"largest |fine - default|: {worst:.3f} % (the finer grid at most {-below:.3f} % "
          f"lower); stated error (hev_rl/optimal/dp.py stated_error): {verdict}")


if __name__ == "__main__":
    main()
