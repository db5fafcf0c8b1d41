"""Where A-ECMS's distance to DP lies on charge-sustaining validation cycles: the price of
charge, its SOC feedback, or neither (docs/charge_sustaining.md).

    python scripts/studies/aecms_gap.py [--vehicles prius,sonata] [--feedback 2,5,10,20]

Per vehicle, on the validation cycles of scripts/studies/price_estimator.py (WLTP-C3 and five
generated crops of it; none of the benchmark's cycles), from the charge-sustaining start, in
experiment=cs's environment as it was then (the shield's hold; scripts/results/aecms_gap.txt), as a
share of DP's SOC-corrected fuel (%):
  aecms        A-ECMS as calibrated (s0, k, kinetic share: hev_rl/optimal/aecms.py);
  shift        the same with the best constant shift of s0 for that cycle (not causal: the most
               any price correction held over the cycle can give A-ECMS);
  k=K shift    A-ECMS at feedback K with its best constant shift (not causal: what a known
               price would let a weaker feedback give);
  ecms         ECMS, s bisected on the cycle (hev_rl/optimal/ecms.py: DP's action set, feedback
               5, no kinetic target).
"Best" is the least SOC-corrected fuel among the shifts of a 0.04 grid over +-0.8 whose run
ends within 0.02 of the start. Output: scripts/results/aecms_gap.txt.
"""

from __future__ import annotations

import argparse

import numpy as np

SHIFTS = np.linspace(-0.8, 0.8, 41)
SOC_TOLERANCE = 0.02


def best_shift_fuel(veh, cyc, env_cfg, reward_cfgs) -> list[float]:
    """Per reward config, the least SOC-corrected fuel (kWh) over the shifts ending within the
    tolerance (all runs stepped together)."""
    from hev_rl.optimal.aecms import run_greedy
    from hev_rl.optimal.argmin import candidate_actions
    from hev_rl.sim.run import batch_metrics

    traces = run_greedy(veh, cyc, env_cfg, reward_cfgs, [SHIFTS] * len(reward_cfgs),
                        candidate_actions(41))
    metrics = batch_metrics(veh, cyc, traces)
    fuel = np.asarray(metrics["soc_corrected_fuel_kwh"]).reshape(len(reward_cfgs), -1)
    d_soc = np.abs(np.asarray(metrics["final_soc"] - metrics["init_soc"])).reshape(fuel.shape)
    return [float(np.min(np.where(ok, f, np.inf))) if ok.any() else float("nan")
            for f, ok in zip(fuel, d_soc <= SOC_TOLERANCE, strict=True)]


def main() -> None:
    from price_estimator import validation_cycles

    from hev_rl.optimal import optimal
    from hev_rl.optimal.aecms import aecms_reward, calibration, preset_configs, run_aecms
    from hev_rl.simulate import resolve_vehicle

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,sonata")
    parser.add_argument("--feedback", default="2,5,10,20")
    args = parser.parse_args()
    feedbacks = [float(k) for k in args.feedback.split(",")]
    env_cfg, reward_cfg = preset_configs(False)
    validation = validation_cycles()
    labels = ["aecms", "shift", *[f"k={k:g} shift" for k in feedbacks], "ecms"]
    print(f"# scripts/studies/aecms_gap.py --vehicles {args.vehicles} --feedback {args.feedback}"
          "\n# share of DP's SOC-corrected fuel, %; 'shift': the best constant shift of s0 for "
          "the cycle (not causal)")
    for vehicle in args.vehicles.split(","):
        veh = resolve_vehicle(vehicle)
        calib = calibration(veh, False)
        calibrated = aecms_reward(calib, reward_cfg)
        cfgs = [calibrated] + [{**calibrated, "soc_feedback": k} for k in feedbacks]
        rows = []
        for cyc in validation:
            own, _, _ = run_aecms(veh, cyc, False)
            dp = optimal(veh, cyc, method="dp", init_soc=own.init_soc).soc_corrected_fuel_kwh
            ecms = optimal(veh, cyc, method="ecms", init_soc=own.init_soc)
            fuel = [own.soc_corrected_fuel_kwh, *best_shift_fuel(veh, cyc, env_cfg, cfgs),
                    ecms.soc_corrected_fuel_kwh]
            rows.append([100.0 * dp / f for f in fuel])
            print(f"{vehicle:7s} {cyc.name[:30]:30s} " + "  ".join(
                f"{label} {share:6.2f}" for label, share in zip(labels, rows[-1], strict=True)),
                flush=True)
        mean = np.nanmean(rows, axis=0)
        print(f"{vehicle:7s} {'validation mean (k ' + f'{calib.soc_feedback:g})':30s} " + "  ".join(
            f"{label} {share:6.2f}" for label, share in zip(labels, mean, strict=True)),
            flush=True)


if __name__ == "__main__":
    main()
