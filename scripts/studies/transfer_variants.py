"""Which training set-up makes a WLTP-C3-trained policy follow every transfer cycle?

    python scripts/studies/transfer_variants.py [--vehicle prius] [--seeds 0,1,2] [--jobs 2]
                                        [--variants paper,a2_1000,...] [--out DIR]

For every variant (a named set of Hydra overrides, below) and seed it trains on WLTP-C3 and
runs `hev-rl transfer` on UDDS, HWFET, NEDC and US06, then checks issue 4's criterion for the
final policy: on the trace on all five cycles (maximum speed miss <= rule-based + 0.1 m/s) and
total energy <= rule-based + 1 % on WLTP-C3, UDDS and HWFET. Prints one line per run and a
summary per variant; writes the long table to DIR/transfer_variants.csv.
"""

from __future__ import annotations

import argparse
import multiprocessing
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

AUGMENT = ["train.cycle_augment.enabled=true", "train.cycle_augment.speed_scale_max=1.4"]
AUGMENT_16 = ["train.cycle_augment.enabled=true", "train.cycle_augment.speed_scale_max=1.6"]
POWERTRAIN = ["env.observe_powertrain=true"]
# Every set-up before the shield existed was measured with the paper's raw action.
_UNSHIELDED = {
    "paper": [],
    "a2_1000": ["reward.a2=1000"],
    "a2_1000_scaled": ["reward.a2=1000", *AUGMENT],
    "a2_1000_powertrain": ["reward.a2=1000", *POWERTRAIN],
    "a2_1000_scaled_powertrain": ["reward.a2=1000", *AUGMENT, *POWERTRAIN],
    "a2_1000_scaled16": ["reward.a2=1000", *AUGMENT_16],
    "a2_1000_scaled16_powertrain": ["reward.a2=1000", *AUGMENT_16, *POWERTRAIN],
    # (a2_1000_scaled_preview and a2_1000_scaled_powertrain_preview, with the next 5 s of cycle
    # speed in the state, were measured here; env.preview_s is gone: docs/tried.md)
    "a2_1000_graded_scaled": ["reward.a2=1000", "reward.a2_per_mps=1000", *AUGMENT],
    "graded_scaled": ["reward.a2_per_mps=1000", *AUGMENT],
    "a2_1000_compressed": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                           "train.cycle_augment.time_scale_max=2.0"],
    "a2_1000_compressed15": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                             "train.cycle_augment.time_scale_max=1.5"],
    "a2_1000_compressed_ep15": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                "train.cycle_augment.time_scale_max=2.0", "train.episodes=15"],
    "a2_1000_compressed_prior02": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                   "train.cycle_augment.time_scale_max=2.0",
                                   "agent.action_prior_weight=0.2"],
    "a2_1000_compressed_prior05": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                   "train.cycle_augment.time_scale_max=2.0",
                                   "agent.action_prior_weight=0.5"],
    "a2_1000_compressed_half": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                "train.cycle_augment.time_scale_max=2.0",
                                "train.cycle_augment.time_scale_share=0.5"],
    "a2_1000_compressed_half_prior02": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                        "train.cycle_augment.time_scale_max=2.0",
                                        "train.cycle_augment.time_scale_share=0.5",
                                        "agent.action_prior_weight=0.2"],
    "a2_1000_compressed_half_ep15": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                     "train.cycle_augment.time_scale_max=2.0",
                                     "train.cycle_augment.time_scale_share=0.5",
                                     "train.episodes=15"],
    "a2_1000_compressed_ep30": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                "train.cycle_augment.time_scale_max=2.0", "train.episodes=30"],
    "a2_1000_compressed_prior02_ep30": ["reward.a2=1000", "train.cycle_augment.enabled=true",
                                        "train.cycle_augment.time_scale_max=2.0",
                                        "agent.action_prior_weight=0.2", "train.episodes=30"],
    "a2_1000_scaled_ep20": ["reward.a2=1000", *AUGMENT, "train.episodes=20"],
    "a2_1000_scaled16_powertrain_ep20": ["reward.a2=1000", *AUGMENT_16, *POWERTRAIN,
                                         "train.episodes=20"],
}
VARIANTS = {
    # The defaults: the paper's reward and state, with the drivability shield (env.shield=hold).
    "default": [],
    "shield_fill": ["env.shield=fill"],
    **{name: ["env.shield=none", *overrides] for name, overrides in _UNSHIELDED.items()},
}
ENERGY_CYCLES = ("wltp_c3", "udds", "hwfet")
ENERGY_SLACK = 0.01
TRACE_SLACK_MPS = 0.1


def run_one(vehicle: str, variant: str, seed: int, run_dir: str) -> tuple[pd.DataFrame, float]:
    from hev_rl.config import PAPER_TRANSFER_CYCLES, compose
    from hev_rl.train import train
    from hev_rl.transfer import transfer

    began = time.perf_counter()
    shutil.rmtree(run_dir, ignore_errors=True)
    train(compose("train", [f"vehicle={vehicle}", f"seed={seed}", "train.progress=false",
                            f"run_dir={run_dir}", *VARIANTS[variant]]))
    frame, _ = transfer(Path(run_dir), PAPER_TRANSFER_CYCLES)
    return frame.assign(vehicle=vehicle, variant=variant, seed=seed), time.perf_counter() - began


def judge(frame: pd.DataFrame) -> tuple[bool, str]:
    """Issue 4's criterion for one run's final policy, and a one-line account of it."""
    parts, ok = [], True
    for cycle, group in frame.groupby("cycle", sort=False):
        rule = group[group.strategy == "rule"].iloc[0]
        rl = group[group.strategy == "rl_final"].iloc[0]
        on_trace = rl.max_speed_miss_mps <= rule.max_speed_miss_mps + TRACE_SLACK_MPS
        energy_pct = 100 * (rl.total_kwh / rule.total_kwh - 1)
        energy_ok = cycle not in ENERGY_CYCLES or energy_pct <= 100 * ENERGY_SLACK
        ok &= on_trace and energy_ok
        parts.append(f"{cycle} {energy_pct:+.1f}% {rl.max_speed_miss_mps:.2f}/"
                     f"{rule.max_speed_miss_mps:.2f}{'' if on_trace and energy_ok else '!'}")
    return ok, "  ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="prius")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--out", default="outputs/bench/transfer_variants")
    args = parser.parse_args()
    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; allowed: {', '.join(VARIANTS)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    jobs = [(v, s) for v in variants for s in seeds]
    frames, passed = [], {v: 0 for v in variants}
    # spawn: see reproduce_paper.py (forked children of a torch/numba parent train slowly)
    with ProcessPoolExecutor(max_workers=args.jobs,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [(v, s, pool.submit(run_one, args.vehicle, v, s, str(out / f"{v}_s{s}")))
                   for v, s in jobs]
        for variant, seed, future in futures:
            frame, wall_s = future.result()
            ok, account = judge(frame)
            passed[variant] += ok
            frames.append(frame)
            print(f"{variant:27s} seed {seed}: {'pass' if ok else 'FAIL'} | energy vs rule, "
                  f"miss RL/rule m/s: {account} | {wall_s:.0f} s", flush=True)
    pd.concat(frames, ignore_index=True).to_csv(out / "transfer_variants.csv", index=False)
    for variant in variants:
        print(f"{variant:27s} {passed[variant]}/{len(seeds)} pass  ({' '.join(VARIANTS[variant])})")
    print(f"written {out / 'transfer_variants.csv'}")


if __name__ == "__main__":
    main()
