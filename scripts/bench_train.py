"""Training quality and speed: DDPG after `train.episodes` on WLTP-C3 against the rule-based
strategy, for the paper's five vehicles.

    python scripts/bench_train.py [--vehicles prius,i3,volt,cmax,sonata] [--seeds 0]
                                  [--starts default,cs] [--out outputs/bench/train.csv]
                                  [override ...]

For every (vehicle, start, seed) it trains with the project's defaults (plus any Hydra
overrides given), evaluates the final policy deterministically on the training cycle and prints:
total energy (fuel + battery, the paper's metric) against the rule-based strategy's, the speed
miss, the end SOC, and the SOC-corrected fuel (FASTSim's correction) for both, with wall time,
environment steps/s and learner updates/s. Pass criteria (issue 3): max speed miss <= rule's +
0.1 m/s and total energy <= rule's + 1 %.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,i3,volt,cmax,sonata")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--starts", default="default,cs")
    parser.add_argument("--out", default="outputs/bench/train.csv")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()

    from hev_rl.config import compose
    from hev_rl.simulate import simulate
    from hev_rl.train import train

    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for vehicle in args.vehicles.split(","):
            for start in args.starts.split(","):
                for seed in (int(s) for s in args.seeds.split(",")):
                    init = [] if start == "default" else ["env.init_soc=cs"]
                    run_dir = Path(scratch) / f"{vehicle}_{start}_{seed}"
                    cfg = compose("train", [f"vehicle={vehicle}", f"seed={seed}", *init,
                                            "train.progress=false", f"run_dir={run_dir}",
                                            *args.overrides])
                    began = time.perf_counter()
                    train(cfg)
                    wall_s = time.perf_counter() - began
                    final = pd.read_csv(run_dir / "metrics.csv").iloc[-1]
                    init_soc = pd.read_csv(run_dir / "eval_traces.csv")["soc"].iloc[0]
                    rule = simulate(vehicle, "wltp_c3", init_soc=init_soc)
                    row = {
                        "vehicle": vehicle, "start": start, "seed": seed,
                        "rl_kwh": final.total_kwh, "rule_kwh": rule.total_kwh,
                        "rl_vs_rule_pct": 100 * (final.total_kwh / rule.total_kwh - 1),
                        "rl_miss_mps": final.max_speed_miss_mps,
                        "rule_miss_mps": rule.max_speed_miss_mps,
                        "rl_final_soc": final.final_soc, "rule_final_soc": rule.final_soc,
                        "rl_soc_corr_fuel_kwh": final.soc_corrected_fuel_kwh,
                        "rule_soc_corr_fuel_kwh": rule.soc_corrected_fuel_kwh,
                        "wall_s": wall_s, "env_steps_per_s": final.env_steps / final.wall_s,
                        "updates_per_s": final.updates / final.wall_s,
                    }
                    row["pass"] = bool(row["rl_miss_mps"] <= row["rule_miss_mps"] + 0.1
                                       and row["rl_vs_rule_pct"] <= 1.0)
                    rows.append(row)
                    print(f"{vehicle:7s} {start:8s} seed {seed}: RL {row['rl_kwh']:.3f} kWh vs "
                          f"rule {row['rule_kwh']:.3f} ({row['rl_vs_rule_pct']:+.2f} %), miss "
                          f"{row['rl_miss_mps']:.2f} vs {row['rule_miss_mps']:.2f} m/s, end SOC "
                          f"{row['rl_final_soc']:.3f} vs {row['rule_final_soc']:.3f}, SOC-corr. "
                          f"fuel {row['rl_soc_corr_fuel_kwh']:.3f} vs "
                          f"{row['rule_soc_corr_fuel_kwh']:.3f} kWh | {wall_s:.1f} s, "
                          f"{row['env_steps_per_s']:.0f} steps/s, {row['updates_per_s']:.0f} "
                          f"updates/s | {'pass' if row['pass'] else 'FAIL'}", flush=True)
    frame = pd.DataFrame(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out, index=False)
    print(f"{int(frame['pass'].sum())}/{len(frame)} pass; wall time per training "
          f"{frame.wall_s.min():.1f}-{frame.wall_s.max():.1f} s; written {out}")


if __name__ == "__main__":
    main()
