"""The equivalent-fuel reward's ceiling: greedy ECMS with the reward's own fixed s0 and SOC feedback.

    python scripts/studies/equivalence_factor.py [--vehicles prius,volt,cmax,i3,sonata]
                                         [--cycles wltp_c3,udds,hwfet,nedc,us06]
                                         [--feedback 5,20,50] [--s0 auto,fit,final]
                                         [--refs outputs/bench/cs/refs.csv]
                                         [--ref-below-start 0,halfstop] [--ref-kinetic 0,0.3]

A policy that maximised the `equivalent_fuel` reward step by step would be the greedy ECMS with
s = s0 + k (SOC_ref - SOC) / window, k = reward.soc_feedback: no bisection of s per cycle, as
the reward cannot have one. s0 by --s0:
  auto   1 / fc_peak_eff (reward.equivalence_factor: auto), a property of the vehicle;
  fit    the reward's `fit`: the s0 whose greedy run keeps the SOC at the reference on average
         over the training cycle (the first of --cycles), used unchanged on every cycle;
  final  the same fit, but of the final SOC instead of the mean (what ECMS's bisection does).
Its SOC-corrected fuel against DP's, and its end SOC against the start, is what the reward
allows an agent at best (to one step's look-ahead), and why k = 20 and s0 = fit were chosen.
--ref-kinetic: reward.soc_ref_kinetic, the target lowered by that share of the kinetic energy.
DP's fuel is read from --refs (scripts/bench_cs.py's refs.csv) when given, else solved here.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,volt,cmax,i3,sonata")
    parser.add_argument("--cycles", default="wltp_c3,udds,hwfet,nedc,us06")
    parser.add_argument("--feedback", default="5,20,50")
    parser.add_argument("--s0", default="auto,fit,final")
    parser.add_argument("--refs", default=None)
    parser.add_argument("--ref-below-start", default="0",
                        help="SOC targets below the start: numbers, or 'halfstop' (half the SOC "
                             "the training cycle's last stop returns under the rule, "
                             "scripts/studies/final_stop_regen.py); the greedy policy and the fit of s0 "
                             "both use start - this")
    parser.add_argument("--ref-kinetic", default="0",
                        help="shares of the vehicle's kinetic energy the SOC target sets aside "
                             "for the next stop's regeneration: target = start - share x "
                             "0.5 m v^2 / battery kWh (v the trace's speed at the step's start)")
    args = parser.parse_args()

    from final_stop_regen import final_deceleration_start

    from hev_rl.optimal import optimal
    from hev_rl.optimal.ecms import bisect_equivalence, final_soc, greedy_pass
    from hev_rl.optimal.problem import default_settings, make_problem
    from hev_rl.reward import fit_equivalence_factor, kinetic_soc
    from hev_rl.sim import physics as P
    from hev_rl.sim.run import result_from_traces
    from hev_rl.simulate import resolve_cycle, resolve_vehicle, simulate

    def below_start(option: str, veh, train_cycle: str) -> float:
        if option != "halfstop":
            return float(option)
        run = simulate(veh, train_cycle, "rule", init_soc="cs")
        soc, k = run.trace("soc"), final_deceleration_start(run.cycle_mps)
        return 0.5 * float(soc[-1] - soc[k])

    refs = pd.read_csv(args.refs) if args.refs else None
    cycles = args.cycles.split(",")
    rules = args.s0.split(",")
    unknown = set(rules) - {"auto", "fit", "final"}
    if unknown:
        parser.error(f"--s0 {sorted(unknown)}: allowed auto, fit, final")
    rows = []
    for name in args.vehicles.split(","):
        veh = resolve_vehicle(name)
        dp_kwh = {}
        for cycle in cycles:
            if refs is not None:
                hit = refs[(refs.vehicle == name) & (refs.cycle == cycle) & (refs.strategy == "dp")]
                dp_kwh[cycle] = float(hit.soc_corrected_fuel_kwh.iloc[0])
            else:
                dp_kwh[cycle] = optimal(veh, resolve_cycle(cycle), "dp", "cs").soc_corrected_fuel_kwh
        for k, below, kin in ((float(x), b, float(e)) for x in args.feedback.split(",")
                              for b in args.ref_below_start.split(",")
                              for e in args.ref_kinetic.split(",")):
            settings = default_settings(ecms_soc_feedback=k)
            train = make_problem(veh, resolve_cycle(cycles[0]), "cs", settings)
            ref = train.init_soc - below_start(below, veh, cycles[0])
            sustain = np.full(len(train.cycle), ref) - kinetic_soc(veh, train.cycle.speed_mps, kin)
            for rule in rules:
                if rule == "auto":
                    s0 = 1.0 / veh.fc_peak_eff
                elif rule == "fit":
                    s0 = fit_equivalence_factor(veh, train.cycle, train.init_soc, ref, k, kin)
                else:
                    s0 = bisect_equivalence(train, sustain, final_soc, train.init_soc,
                                            settings.ecms_s_low, settings.ecms_s_high)[0]
                for cycle in cycles:
                    cyc = resolve_cycle(cycle)
                    problem = make_problem(veh, cyc, "cs", settings)
                    traces, _ = greedy_pass(problem, s0, np.full(len(cyc), ref)
                                            - kinetic_soc(veh, cyc.speed_mps, kin))
                    res = result_from_traces(veh, cyc, "greedy", traces[None])
                    rows.append({"vehicle": name, "cycle": cycle, "s0_rule": rule, "s0": s0,
                                 "k": k, "ref_below_start": below, "ref_kinetic": kin,
                                 "share_of_dp_pct": 100 * dp_kwh[cycle] / res.soc_corrected_fuel_kwh,
                                 "d_soc": float(traces[-1, P.SOC] - traces[0, P.SOC]),
                                 "max_miss_mps": res.max_speed_miss_mps})
    frame = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(frame.round(4).to_string(index=False))
        print("\nper s0 rule, k and target below the start: worst share of DP, largest "
              "|end SOC - start|")
        print(frame.groupby(["s0_rule", "k", "ref_below_start", "ref_kinetic"]).agg(worst_share_pct=("share_of_dp_pct", "min"),
                                     median_share_pct=("share_of_dp_pct", "median"),
                                     max_abs_d_soc=("d_soc", lambda d: d.abs().max()))
              .round(3).to_string())


if __name__ == "__main__":
    main()
