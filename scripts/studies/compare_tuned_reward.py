"""A tuned reward against the paper's, at the same training budget, on the validation cycles.

    python scripts/studies/compare_tuned_reward.py --reward outputs/tune/reward/best_reward.yaml
        [--vehicle prius] [--seeds 0,1,2] [--cycles udds,hwfet,nedc,us06] [override ...]

Trains with `reward=paper` and with the tuned reward file (same config otherwise, e.g.
train.episodes), evaluates each final policy deterministically on the validation cycles and
prints per cycle the total energy and speed miss, and the tuning objective (energy + 10 kWh per
m/s of miss beyond 0.1 m/s, as conf/tune/default.yaml), averaged over seeds.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import pandas as pd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reward", required=True, help="tuned reward YAML (best_reward.yaml)")
    parser.add_argument("--vehicle", default="prius")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--cycles", default="udds,hwfet,nedc,us06")
    parser.add_argument("--out", default="outputs/bench/tuned_vs_paper.csv")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()

    from omegaconf import OmegaConf

    from hev_rl.config import compose
    from hev_rl.evaluate import evaluate_policy
    from hev_rl.simulate import resolve_cycle
    from hev_rl.train import train
    from hev_rl.transfer import open_run

    tune_cfg = compose("tune", [])
    tolerance = float(tune_cfg.tune.miss_tolerance_mps)
    penalty = float(tune_cfg.tune.miss_penalty_kwh_per_mps)
    cycles = {name: resolve_cycle(name) for name in args.cycles.split(",")}
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for label, reward in (("paper", "reward=paper"), ("tuned", f"reward={args.reward}")):
            for seed in (int(s) for s in args.seeds.split(",")):
                run_dir = Path(scratch) / f"{label}_{seed}"
                cfg = compose("train", [f"vehicle={args.vehicle}", reward, f"seed={seed}",
                                        "train.progress=false", f"run_dir={run_dir}",
                                        *args.overrides])
                train(cfg)
                run = open_run(run_dir)
                agent = run.policy("final.pt")
                reward_cfg = OmegaConf.to_container(cfg.reward, resolve=True)
                for name, cyc in cycles.items():
                    res = evaluate_policy(agent, run.vehicle, cyc, run.env_cfg, reward_cfg).result
                    rows.append({"reward": label, "seed": seed, "cycle": name,
                                 "total_kwh": res.total_kwh,
                                 "max_speed_miss_mps": res.max_speed_miss_mps,
                                 "final_soc": res.final_soc})
                print(f"{label} seed {seed}: done", flush=True)
    frame = pd.DataFrame(rows)
    frame["objective_kwh"] = frame.total_kwh + penalty * (frame.max_speed_miss_mps
                                                          - tolerance).clip(lower=0)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out, index=False)
    per_cycle = frame.groupby(["reward", "cycle"])[["total_kwh", "max_speed_miss_mps",
                                                    "objective_kwh"]].mean().unstack("reward")
    print(per_cycle.round(3).to_string())
    totals = frame.groupby(["reward", "seed"]).objective_kwh.sum().groupby("reward")
    print("objective (sum over cycles), mean over seeds: "
          + ", ".join(f"{r} {v:.3f} kWh" for r, v in totals.mean().items())
          + f"; per seed: {totals.apply(list).to_dict()}")


if __name__ == "__main__":
    main()
