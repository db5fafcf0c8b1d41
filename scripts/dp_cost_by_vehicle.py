"""Why DP costs more on some vehicles: the share of its SOC grid whose battery limits differ
from the reference's, and what screening each action there saves.

    python scripts/dp_cost_by_vehicle.py                      # bench_cs's ten vehicles, a real day
    python scripts/dp_cost_by_vehicle.py --cycle wltp_c3 --no-time

The backward pass (`hev_rl.optimal.kernels.backward_induction_engine`) steps every action once
from a mid-window SOC and reuses those rows at every grid point whose battery limits come out
the same (`kernels._same_outcome`). On a small battery the limits depend on SOC near both ends
of the window (the charge a 1 s step can take or give is below what the motor could move), so
the share of points where they differ is large. Such a point steps only the actions its motor
limits bind and takes the reference's rows for the rest (`kernels._action_unlimited`); before,
it stepped them all. Printed per vehicle, on the problem bench_real's references solve
(`--experiment`'s load-point shifting, start price and start SOC, as `bench_cs.problem_of`
reads them from conf/): the share, counted with the kernel's own functions at the cycle's most
common step; and (unless --no-time) one backward pass from the relaxed state, as the DP's
first, timed in this process with the screen (`pass_s`, and its ratio to the first vehicle's)
and without it (`unscreened_s`) one after the other, and the ratio of the two, with the largest
difference between the two cost-to-go arrays relative to their size (they are the same to
rounding: the screen keeps only rows the point would step to the same outcome).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from bench_cs import VEHICLES, problem_of

os.environ.setdefault("OMP_NUM_THREADS", "1")


def stepped_share(problem) -> float:
    """The share of the grid's points that step every action themselves (`_same_outcome`
    false against the mid-window reference) at the cycle's most common step length."""
    from hev_rl.optimal import kernels as K
    from hev_rl.sim import physics as P

    veh = problem.vehicle.kernel
    steps, counts = np.unique(np.diff(problem.cycle.time_s), return_counts=True)
    dt_s = float(steps[np.argmax(counts)])
    free_out_kw, free_chg_kw = K.free_limits_kw(veh)
    ref = np.zeros(P.N_SIGNALS)
    ref[P.CUR_ESS_MAX_KW_OUT], ref[P.CUR_MAX_ESS_CHG_KW] = K._battery_limits(
        veh, 0.5 * (veh.min_soc + veh.max_soc), dt_s)
    same = [K._same_outcome(veh, float(soc), dt_s, ref, free_out_kw, free_chg_kw)
            for soc in problem.soc_grid]
    return 1.0 - float(np.mean(same))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default=VEHICLES)
    parser.add_argument("--cycle", default="cmap/4107032_1/2007-05-22",
                        help="any cycle name (default: a validation day of conf/real_split.yaml)")
    parser.add_argument("--experiment", default="cs_real",
                        help="the preset whose problem DP solves (bench_real's: cs_real)")
    parser.add_argument("--no-time", action="store_true", help="count only, time no pass")
    args = parser.parse_args()
    from hev_rl.optimal.dp import backward
    from hev_rl.optimal.problem import make_problem
    from hev_rl.resolve import optimal_settings, resolve_cycle, resolve_vehicle
    from hev_rl.sim.cycle import crop_cycle

    cyc = resolve_cycle(args.cycle)
    vehicles = args.vehicles.split(",")
    problems = {v: problem_of(args.experiment, v, []) for v in vehicles}

    def dp_problem(vehicle: str, cycle):
        posed = problems[vehicle]
        settings = optimal_settings(load_shifting=posed["load_shifting"],
                                    start_cost_kj=posed["start_cost_kj"])
        return make_problem(resolve_vehicle(vehicle), cycle, posed["init_soc"], settings)

    posed = problems[vehicles[0]]
    print(f"{args.cycle}: {len(cyc)} steps; DP grid {optimal_settings().soc_points} SOC points; "
          f"experiment={args.experiment}: load shifting {posed['load_shifting']}, "
          f"{posed['start_cost_kj']:g} kJ a start")
    print(f"{'vehicle':14s} {'battery':>9s} {'window':>9s} {'stepped':>8s}"
          + ("" if args.no_time else f" {'pass_s':>7s} {'x first':>7s} {'unscreened_s':>12s}"
                                      f" {'screened/un':>11s} {'max rel diff':>12s}"))
    first_s = None
    if not args.no_time:  # the kernel loaded (or compiled) before any pass is timed
        backward(dp_problem(vehicles[0], crop_cycle(cyc, 0, 60, "warm-up")))
    for name in vehicles:
        problem = dp_problem(name, cyc)
        kv = problem.vehicle.kernel
        line = (f"{name:14s} {kv.ess_max_kwh:6.2f} kWh {kv.min_soc:.2f}-{kv.max_soc:.2f} "
                f"{100 * stepped_share(problem):7.1f}%")
        if not args.no_time:
            began = time.perf_counter()
            screened = backward(problem)
            pass_s = time.perf_counter() - began
            began = time.perf_counter()
            unscreened = backward(problem, screen_actions=False)
            unscreened_s = time.perf_counter() - began
            first_s = first_s or pass_s
            diff = float(np.max(np.abs(screened - unscreened)
                                / np.maximum(np.abs(unscreened), 1.0)))
            line += (f" {pass_s:7.1f} {pass_s / first_s:7.2f} {unscreened_s:12.1f}"
                     f" {pass_s / unscreened_s:11.2f} {diff:12.1e}")
        print(line, flush=True)


if __name__ == "__main__":
    main()
