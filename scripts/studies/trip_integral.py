"""The trip reward's greedy policy with an integral term, on validation trips: how the preset's
reward.soc_integral and trip_end_soc_margin were chosen.

    python scripts/studies/trip_integral.py [--vehicles prius,cmax,sonata,volt,i3]
        [--gains 0,5,10,20] [--margins 0.01,0]

For each vehicle and validation trip (made of WLTP-C3 and its phases only: 4 x WLTP-C3, the low
phase x 24, low + medium x 9, extra-high x 9, each about 70-93 km), from full: DP's fuel and end
SOC, and the reward's greedy policy (A-ECMS at experiment=trip's s0 and k, `run_greedy`) for each
integral gain ki and line end margin, as fuel / DP's (end SOC). No benchmark trip is read.
Output: scripts/results/trip_integral.txt.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

VALIDATION_TRIPS = ("wltp_c3*4", "wltp_c3_low*24", "wltp_c3_low_medium*9", "wltp_c3_extra_high*9")


def main() -> None:
    from hev_rl.optimal import optimal
    from hev_rl.optimal.aecms import candidate_actions, preset_configs, run_greedy
    from hev_rl.sim import physics as P
    from hev_rl.sim.cycle import load_cycle
    from hev_rl.sim.run import result_from_traces
    from hev_rl.simulate import resolve_vehicle

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,cmax,sonata,volt,i3")
    parser.add_argument("--gains", default="0,5,10,20")
    parser.add_argument("--margins", default="0.01,0")
    args = parser.parse_args()
    env_cfg, reward_cfg = preset_configs(True)
    settings = list(itertools.product([float(m) for m in args.margins.split(",")],
                                      [float(g) for g in args.gains.split(",")]))
    print(f"# scripts/studies/trip_integral.py --vehicles {args.vehicles} --gains {args.gains} "
          f"--margins {args.margins}\n# greedy (A-ECMS at experiment=trip's s0 = "
          f"{reward_cfg['equivalence_factor_scale']} / fc_peak_eff, k = "
          f"{reward_cfg['soc_feedback']}) from full; fuel / DP's fuel (end SOC); columns: "
          "margin/ki")
    print(f"{'vehicle':8s} {'trip':22s} {'DP kWh (SOC)':>15s} "
          + " ".join(f"{f'{m:g}/{g:g}':>14s}" for m, g in settings))
    for vehicle in args.vehicles.split(","):
        veh = resolve_vehicle(vehicle)
        for trip in VALIDATION_TRIPS:
            cyc = load_cycle(trip)
            dp = optimal(veh, cyc, method="dp", init_soc=None)
            cells = []
            # One batch per line end (the runs of a batch share the env's line); the gains in it.
            for margin in dict.fromkeys(m for m, _ in settings):
                configs = [dict(reward_cfg, trip_end_soc_margin=margin, soc_integral=g)
                           for m, g in settings if m == margin]
                traces = run_greedy(veh, cyc, dict(env_cfg, observe_soc_integral=True), configs,
                                    [np.zeros(1)] * len(configs), candidate_actions(41))
                for run in traces:
                    res = result_from_traces(veh, cyc, "greedy", run[None].copy())
                    assert run[-1, P.SOC] >= veh.min_soc - 1e-9
                    cells.append(f"{res.fuel_kwh / dp.fuel_kwh:6.3f} ({res.final_soc:.3f})"
                                 if dp.fuel_kwh > 1e-9
                                 else f"{res.fuel_kwh:6.4f} ({res.final_soc:.3f})")
            print(f"{vehicle:8s} {trip:22s} {dp.fuel_kwh:7.3f} ({dp.final_soc:.3f}) "
                  + " ".join(f"{c:>14s}" for c in cells), flush=True)
    print("(where DP burns no fuel: the greedy policy's fuel in kWh)")


if __name__ == "__main__":
    main()
