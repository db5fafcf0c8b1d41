"""A-ECMS with an integral term on the charge-sustaining SOC: would it be a stronger controller
without learning? (It is not kept: docs/charge_sustaining.md.)

    python scripts/studies/cs_integral.py [--vehicles prius,sonata,cmax,volt,i3] [--gains 0,1,3,10]

Per vehicle, A-ECMS as calibrated (s0, k, kinetic share; hev_rl/optimal/aecms.py) with
s += ki J / window, J the time integral of (target - SOC) in units of 1800 s, from the
charge-sustaining start: the share of DP's SOC-corrected fuel (%) and the end SOC's change, on
the validation cycles (WLTP-C3 and the first three of its calibration crops) and, for the
record, the four transfer cycles. Output: scripts/results/cs_integral.txt.
"""

from __future__ import annotations

import argparse

import numpy as np

INTEGRAL_TIME_S = 1800.0


def greedy_with_integral(veh, cyc, env_cfg, reward_cfg, gains):
    """The A-ECMS runs of `reward_cfg` on `cyc`, one per gain, stepped together."""
    from hev_rl.batch import Runs
    from hev_rl.optimal.aecms import candidate_actions
    from hev_rl.reward import make_reward, resolve_equivalence_factor
    from hev_rl.sim import physics as P
    from hev_rl.sim.run import result_from_traces

    runs = Runs(veh, cyc, env_cfg, reward_cfg, len(gains), None)
    margin = float(runs.cfg["cs_soc_margin"])
    reward = make_reward(veh, resolve_equivalence_factor(veh, cyc, dict(reward_cfg),
                                                         runs.init_soc, margin), margin)
    rng = np.random.default_rng(0)  # unused: the runs start on the cycle, at init_soc
    for b in range(runs.n_runs):
        runs.reset_run(b, rng, None)
    target, window = reward.coeffs["soc_ref"], veh.max_soc - veh.min_soc
    gains, integral = np.asarray(gains, dtype=np.float64), np.zeros(len(gains))
    candidates = candidate_actions(41)
    for i in range(1, len(cyc)):
        s = runs.equivalence(reward) + gains * integral / window
        runs.step(runs.greedy_actions(candidates, s))
        soc = np.array([runs.traces[b][i][P.SOC] for b in range(runs.n_runs)])
        integral += (target - soc) * (cyc.time_s[i] - cyc.time_s[i - 1]) / INTEGRAL_TIME_S
    return [result_from_traces(veh, cyc, "aecms_pi", runs.traces[b][None].copy())
            for b in range(runs.n_runs)]


def main() -> None:
    from hev_rl.optimal import optimal
    from hev_rl.optimal.aecms import (
        aecms_reward,
        aecms_settings,
        calibration,
        calibration_cycles,
        preset_configs,
    )
    from hev_rl.simulate import resolve_cycle, resolve_vehicle

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,sonata,cmax,volt,i3")
    parser.add_argument("--gains", default="0,1,3,10")
    args = parser.parse_args()
    gains = [float(g) for g in args.gains.split(",")]
    env_cfg, reward_cfg = preset_configs(False)
    validation = calibration_cycles(aecms_settings())[:4]
    print(f"# scripts/studies/cs_integral.py --vehicles {args.vehicles} --gains {args.gains}\n"
          "# share of DP's SOC-corrected fuel, % (end SOC - start) per gain ki")
    for vehicle in args.vehicles.split(","):
        veh = resolve_vehicle(vehicle)
        calibrated = aecms_reward(calibration(veh, False), reward_cfg)
        shares = []
        for role, cyc in [("validation", c) for c in validation] + [
                ("test", resolve_cycle(c)) for c in ("udds", "hwfet", "nedc", "us06")]:
            results = greedy_with_integral(veh, cyc, env_cfg, calibrated, gains)
            dp = optimal(veh, cyc, method="dp", init_soc=results[0].init_soc)
            share = [100.0 * dp.soc_corrected_fuel_kwh / r.soc_corrected_fuel_kwh for r in results]
            if role == "validation":
                shares.append(share)
            print(f"{vehicle:7s} {role:10s} {cyc.name:20s} " + " ".join(
                f"ki {g:g}: {p:6.2f} ({r.final_soc - r.init_soc:+.3f})"
                for g, p, r in zip(gains, share, results, strict=True)), flush=True)
        means = np.mean(shares, axis=0)
        print(f"{vehicle:7s} validation mean        " + " ".join(
            f"ki {g:g}: {m:6.2f}" for g, m in zip(gains, means, strict=True)), flush=True)


if __name__ == "__main__":
    main()
