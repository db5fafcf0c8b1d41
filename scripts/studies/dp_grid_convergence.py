"""Grid convergence of the DP: the optimum as the SOC and action grids grow.

    python scripts/studies/dp_grid_convergence.py [--cases prius:wltp_c3:cs,i3:udds:cs,...]
        [--soc-points 250,500,1000,2000,4000,8000] [--action-points 11,21,41,81,161]

For each case (vehicle:cycle:start, start cd or cs) it solves the DP with the SOC grid growing at
the default number of actions, then with the action grid growing at the default number of SOC
points, and prints the simulated objective (fuel_kwh in CS, total_kwh in CD), the DP's own
estimate, soc_corrected_fuel_kwh and the final SOC, with each objective's change from the
default grid's (conf/optimal.yaml). The default grid is converged where every refinement changes
the objective by less than LIMIT_PCT.
"""

from __future__ import annotations

import argparse
import time

LIMIT_PCT = 0.5
DEFAULT_CASES = ("prius:wltp_c3:cs,i3:udds:cs,sonata:udds:cs,volt:hwfet:cs,cmax:wltp_c3:cs,"
                 "sonata:wltp_c3:cd")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=DEFAULT_CASES)
    parser.add_argument("--soc-points", default="250,500,1000,2000,4000,8000")
    parser.add_argument("--action-points", default="11,21,41,81,161")
    args = parser.parse_args()

    from hev_rl.optimal import optimal
    from hev_rl.optimal.problem import default_settings
    from hev_rl.report import format_table

    base = default_settings()
    grids = [(int(n), base.action_points) for n in args.soc_points.split(",")]
    grids += [(base.soc_points, int(a)) for a in args.action_points.split(",")
              if (base.soc_points, int(a)) not in grids]
    verdicts = []
    for case in args.cases.split(","):
        vehicle, cycle, start = case.split(":")
        init_soc = "cs" if start == "cs" else None
        rows = []
        for soc_points, action_points in grids:
            began = time.perf_counter()
            res = optimal(vehicle, cycle, "dp", init_soc, soc_points=soc_points,
                          action_points=action_points)
            rows.append({"soc_points": soc_points, "actions": action_points,
                         "objective": res.objective_kwh, "estimate": res.estimate_kwh,
                         "gap_pct": 100 * res.estimate_gap,
                         "soc_corrected": res.soc_corrected_fuel_kwh,
                         "final_soc": res.final_soc, "wall_s": time.perf_counter() - began})
        default = next(r for r in rows if (r["soc_points"], r["actions"])
                       == (base.soc_points, base.action_points))
        for row in rows:
            row["vs_default_pct"] = 100 * (row["objective"] / default["objective"] - 1)
            row["default"] = "<-" if row is default else ""
        finer = [r for r in rows if r["soc_points"] >= base.soc_points
                 and r["actions"] >= base.action_points and r is not default]
        worst = max((abs(r["vs_default_pct"]) for r in finer), default=0.0)
        verdicts.append(f"{case}: finer grids change the objective by at most {worst:.3f} % "
                        f"({'converged' if worst < LIMIT_PCT else 'NOT converged'} at "
                        f"{base.soc_points} x {base.action_points}, limit {LIMIT_PCT} %)")
        print(f"\n{case} ({res.objective}, kWh)")
        print(format_table(rows, ["soc_points", "actions", "objective", "vs_default_pct",
                                  "estimate", "gap_pct", "soc_corrected", "final_soc", "wall_s",
                                  "default"], digits=4))
    print()
    for verdict in verdicts:
        print(verdict)


if __name__ == "__main__":
    main()
