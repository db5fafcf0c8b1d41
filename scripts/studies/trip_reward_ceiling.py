"""The trip reward's ceiling: greedy ECMS with the reward's own s0, feedback and trip reference.

    python scripts/studies/trip_reward_ceiling.py [--vehicles prius] [--trips wltp_c3*4,...]
                                          [--s0 2.0,2.2,2.5] [--feedback 1,2,5,20]
                                          [--margin 0.01] [--refs outputs/bench/trips/refs.csv]

A policy that maximised the `equivalent_fuel` reward with `soc_ref: trip` step by step would be
the greedy ECMS with s = s0 + k (SOC_ref(d) - SOC) / window, SOC_ref falling linearly in
distance d from the start SOC (full) to min_soc + margin at the trip's end: no bisection of s per
trip, as the reward cannot have one. Its fuel against DP's (both from full, charge depleting),
and its end SOC against DP's, is what the reward allows an agent at best (to one step's
look-ahead); it is how reward.equivalence_factor and reward.soc_feedback of
conf/experiment/trip.yaml were chosen. DP is read from --refs (scripts/bench_trips.py's
refs.csv) when it has the cell, else solved here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

MIXED_TRIP = "udds+hwfet+us06+hwfet+udds+nedc"
# The metrics a reference row keeps (as scripts/bench_trips.py writes them).
REF_METRICS = ("fuel_kwh", "soc_corrected_fuel_kwh", "total_kwh", "max_speed_miss_mps",
               "init_soc", "final_soc")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius")
    parser.add_argument("--trips", default=f"wltp_c3*4,{MIXED_TRIP}")
    parser.add_argument("--s0", default="1.8,2.0,2.2,2.4,2.6", help="kW fuel per kW battery")
    parser.add_argument("--s0-scale", default=None,
                        help="instead of --s0: multiples of 1 / fc_peak_eff (the vehicle's auto)")
    parser.add_argument("--feedback", default="1,2,5,10,20")
    parser.add_argument("--margin", type=float, default=0.01,
                        help="the reference's end above min_soc (SOC)")
    parser.add_argument("--refs", default=None)
    args = parser.parse_args()

    from hev_rl.optimal import optimal
    from hev_rl.optimal.ecms import depletion_reference, greedy_pass
    from hev_rl.optimal.problem import default_settings, make_problem
    from hev_rl.sim import physics as P
    from hev_rl.sim.run import result_from_traces
    from hev_rl.simulate import resolve_cycle, resolve_vehicle

    refs = None
    if args.refs:
        path = Path(args.refs)
        path.parent.mkdir(parents=True, exist_ok=True)
        refs = pd.read_csv(path) if path.is_file() else pd.DataFrame(
            columns=["vehicle", "cycle", "strategy", *REF_METRICS])
    rows = []
    for name in args.vehicles.split(","):
        veh = resolve_vehicle(name)
        for trip in args.trips.split(","):
            cyc = resolve_cycle(trip)
            hit = (refs[(refs.vehicle == name) & (refs.cycle == trip) & (refs.strategy == "dp")]
                   if refs is not None else [])
            if len(hit):
                dp_fuel, dp_end = float(hit.fuel_kwh.iloc[0]), float(hit.final_soc.iloc[0])
            else:
                dp = optimal(veh, cyc, "dp", None)
                dp_fuel, dp_end = dp.metrics["fuel_kwh"], dp.metrics["final_soc"]
                if args.refs:  # kept for scripts/bench_trips.py and later calls
                    row = {"vehicle": name, "cycle": trip, "strategy": "dp",
                           **{key: dp.metrics[key] for key in REF_METRICS}}
                    refs = pd.concat([refs, pd.DataFrame([row])], ignore_index=True)
                    refs.to_csv(args.refs, index=False)
            print(f"{name} {trip}: {cyc.distance_km:.1f} km, DP fuel {dp_fuel:.3f} kWh, "
                  f"end SOC {dp_end:.3f}", flush=True)
            for k in (float(x) for x in args.feedback.split(",")):
                problem = make_problem(veh, cyc, None, default_settings(ecms_soc_feedback=k))
                reference = depletion_reference(problem, veh.min_soc + args.margin)
                if args.s0_scale:
                    s0s = [float(x) / veh.fc_peak_eff for x in args.s0_scale.split(",")]
                else:
                    s0s = [float(x) for x in args.s0.split(",")]
                for s0 in s0s:
                    traces, _ = greedy_pass(problem, s0, reference)
                    res = result_from_traces(veh, cyc, "greedy", traces[None])
                    m = res.metrics
                    rows.append({"vehicle": name, "trip": trip, "k": k,
                                 "s0_scale": round(s0 * veh.fc_peak_eff, 4), "s0": s0,
                                 "fuel_kwh": m["fuel_kwh"], "dp_fuel_kwh": dp_fuel,
                                 "fuel_over_dp": m["fuel_kwh"] / dp_fuel if dp_fuel > 0 else float("nan"),
                                 "end_soc": float(traces[-1, P.SOC]), "dp_end_soc": dp_end,
                                 "min_soc": float(traces[:, P.SOC].min()),
                                 "max_miss_mps": m["max_speed_miss_mps"]})
    frame = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_rows", 1000):
        print(frame.round(4).to_string(index=False))
        frame["ok"] = (frame.fuel_over_dp <= frame.trip.map(
            lambda t: 1.03 if t == "wltp_c3*4" else 1.06)) & (
            (frame.end_soc - frame.dp_end_soc).abs() <= 0.02)
        print("\nper (k, s0): worst fuel / DP over vehicles and trips, cells within the "
              "benchmark's fuel and end-SOC limits")
        by = ["k", "s0_scale"] if args.s0_scale else ["k", "s0"]
        print(frame.groupby(by).agg(worst=("fuel_over_dp", "max"),
                                             median=("fuel_over_dp", "median"),
                                             max_abs_d_end=("end_soc", lambda e: (
                                                 e - frame.loc[e.index, "dp_end_soc"]).abs().max()),
                                             ok=("ok", "sum"), cells=("ok", "size"))
              .round(4).to_string())


if __name__ == "__main__":
    main()
