"""Does the paper's cycle generator, keeping the episode that scored best on WLTP-C3, or another
authority of the residual (env.residual_engine_kj) make the engine-timing agent
(experiment=cs_engine) carry beyond WLTP-C3? A validation study for issue 37, on validation data
only.

    python scripts/study_cs_generator.py [--vehicles prius,yaris] [--seeds 0,1,2]
        [--refs outputs/bench/real_val] [--out outputs/study/cs_generator] [--jobs 2]
        [--episodes 10] [--variants base,generator]

Trains experiment=cs_engine on WLTP-C3 for each (vehicle, seed), as it is (`base`) and with the
generator (`generator`: the cycle_generator ablation's settings, each episode WLTP-C3 joined
with itself in random order, cropped to at least half, 0.5 m/s of smoothed speed noise), with
a checkpoint after every episode. Each is scored twice on the 8 validation days of
conf/real_split.yaml (data no setting of the WLTP-C3 bench was chosen on besides SAC's check,
docs/hybrids.md): its final actor, and the actor of the episode whose evaluation on WLTP-C3
(metrics.csv, the training cycle) had the least scored fuel (`_best`), and that among the
episodes whose evaluation there ended within 0.02 of the start (`_bestbal`, where any did). The references (DP,
A-ECMS calibrated on WLTP-C3) come from a `scripts/bench_real.py --days validation` run's
--out (--refs); those of a vehicle it did not run are made here and added to its refs.csv.
Prints the mean share of DP of each, and the paired bootstrap of each against A-ECMS, against
base and (a `_best`) against its own last. Trained with train.keep_best=false whatever the preset
says, so that final.pt is the last episode's. `engine_kj5` and `engine_kj20`: the residual's authority at 5 and 20 kJ a unit of
u instead of cs_engine's 10. `gamma099` (cs_engine's critic until 2026-12-25, `base` then),
`nstep30`, `gamma09` (cs_engine's since): the critic's horizon, gamma 0.99 with 10- and 30-step
returns, gamma 0.9 with 5-step returns. Runs are reused by name under --out, and `base` is the
preset as it was when its runs were trained: outputs/study/cs_generator30/base holds gamma 0.99
runs (pass `gamma099` to name them, or a new --out for today's preset).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
from _bench import evaluate_final, kept_references, train_timed, worker_pool
from bench_cs import FUEL, metrics_of, paired_bootstrap, problem_of
from bench_real import _refs, real_aecms_settings

VARIANTS = {
    "base": [],
    "generator": ["train.cycle_augment.enabled=true", "train.cycle_augment.concat=[wltp_c3]",
                  "train.cycle_augment.crop_min_fraction=0.5",
                  "train.cycle_augment.speed_noise_std_mps=0.5",
                  "train.cycle_augment.noise_smoothing_s=5"],
    # the residual's authority: env.residual_engine_kj x u on every engine-on candidate (10 kJ,
    # cs_engine's, in `base`)
    "engine_kj5": ["env.residual_engine_kj=5"],
    "engine_kj20": ["env.residual_engine_kj=20"],
    # the residual within a SOC band of A-ECMS's reference: beyond it u may only push back
    "soc_band01": ["env.residual_soc_band=0.01"],
    "soc_band02": ["env.residual_soc_band=0.02"],
    # the critic's horizon: cs_engine had inherited cs_residual's gamma 0.99 and 10-step returns,
    # never measured on the engine-timing policy (a start pays over the engine-on stretch it
    # opens); gamma 0.9 with 5-step returns since 2026-12-25, chosen with these variants
    "gamma099": ["agent.gamma=0.99", "agent.n_step=10"],
    "nstep30": ["agent.gamma=0.99", "agent.n_step=30"],
    "gamma09": ["agent.gamma=0.9", "agent.n_step=5"],
}


# `_bestbal`: the best among the evaluations on WLTP-C3 that ended within this of the start
# (train.keep_best_soc_tol's value in conf/experiment/cs_engine.yaml when it was chosen here)
BALANCED_SOC_TOL = 0.02


def best_checkpoint(run_dir: Path, soc_tol: float | None = None) -> str:
    """The checkpoint of the episode whose evaluation on the training cycle had the least scored
    fuel (the last of equals); with `soc_tol`, among those that ended within it of the start
    (train.keep_best's choice, with train.keep_best_soc_tol)."""
    from hev_rl.train import kept_episode
    from hev_rl.transfer import open_run

    metrics = pd.read_csv(run_dir / "metrics.csv")
    init_soc = open_run(run_dir).setup.init_soc if soc_tol is not None else None
    episode = kept_episode(metrics.to_dict("records"), init_soc, soc_tol)
    return "final.pt" if episode == int(metrics.episode.iloc[-1]) else f"episode_{episode}.pt"


def _trained_and_scored(variant: str, vehicle: str, seed: int, out: Path, days: list[str],
                        start_cost_kj: float, episodes: int) -> list[dict]:
    every = "[" + ",".join(str(e) for e in range(1, episodes)) + "]"
    # the last episode's actor as final.pt, whatever the preset delivers: this study scores the
    # last and the best itself (keep_best's choice, made here from the same metrics.csv)
    row = train_timed("cs_engine", vehicle, seed, out / variant, [
        *VARIANTS[variant], f"train.episodes={episodes}", f"train.checkpoint_episodes={every}",
        "train.keep_best=false"])
    rows, scored = [], {}
    run_dir = Path(row["run_dir"])
    for label, checkpoint in ((variant, "final.pt"),
                              (f"{variant}_best", best_checkpoint(run_dir)),
                              (f"{variant}_bestbal", best_checkpoint(run_dir, BALANCED_SOC_TOL))):
        if checkpoint not in scored:  # the same actor is scored once
            scored[checkpoint] = evaluate_final(
                row, days, lambda res: metrics_of(res, start_cost_kj), checkpoint)
        rows += [{**r, "strategy": label, "checkpoint": checkpoint, "wall_s": row["wall_s"],
                  "cpu_s": row["cpu_s"]} for r in scored[checkpoint]]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,yaris")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--refs", default="outputs/bench/real_val",
                        help="a bench_real.py --days validation --out")
    parser.add_argument("--out", default="outputs/study/cs_generator")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=10,
                        help="train.episodes (cs_engine's: 30 since this study, 10 before)")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    args = parser.parse_args()
    from hev_rl import runs
    from hev_rl.sim.real import split_days

    days = split_days("validation")
    vehicles, seeds = args.vehicles.split(","), [int(s) for s in args.seeds.split(",")]
    out, refs_path = Path(args.out), Path(args.refs) / "refs.csv"
    done = pd.read_csv(refs_path) if refs_path.is_file() else pd.DataFrame(
        columns=["vehicle", "cycle"])
    have = set(zip(done.vehicle, done.cycle, strict=True))
    missing = {v: [d for d in days if (v, d) not in have] for v in vehicles}
    with worker_pool(args.jobs) as pool:
        # a vehicle the --refs run did not cover gets bench_real's references here, kept there
        references = [pool.submit(_refs, v, ds, problem_of("cs_real", v, []),
                                  real_aecms_settings([]))
                      for v, ds in missing.items() if ds]
        futures = [pool.submit(_trained_and_scored, variant, v, s, out, days,
                               problem_of("cs_engine", v, [])["start_cost_kj"], args.episodes)
                   for s in seeds for v in vehicles for variant in args.variants.split(",")]
        refs = kept_references(refs_path, done, references)
        cells = pd.DataFrame([r for f in futures for r in f.result()])
    runs.write_atomic(out / "cells.csv", cells.to_csv(index=False))  # whole or not at all
    dp = refs[refs.strategy == "dp"].set_index(["vehicle", "cycle"])[FUEL].rename("dp_fuel")
    aecms = refs[refs.strategy == "aecms_wltp"].merge(cells[["vehicle", "seed"]].drop_duplicates(),
                                                      on="vehicle")
    both = pd.concat([cells, aecms], ignore_index=True).join(dp, on=["vehicle", "cycle"])
    both["share_of_dp_pct"] = 100 * both.dp_fuel / both[FUEL]
    wide = both.pivot_table(index=["vehicle", "seed", "cycle"], columns="strategy",
                            values="share_of_dp_pct")
    print(f"share of DP's scored fuel, %, on the {len(days)} validation days, mean over seeds:")
    with pd.option_context("display.float_format", "{:.2f}".format, "display.width", 200):
        print(wide.groupby("vehicle").mean().to_string())
    print("mean " + "  ".join(f"{c} {wide[c].mean():.3f}" for c in wide.columns))
    for a in [c for c in wide.columns if c != "aecms_wltp"]:
        own = a.removesuffix("_bestbal").removesuffix("_best")
        mine = (own, f"{own}_best") if a.endswith("_bestbal") else (own,)
        for b in dict.fromkeys(("aecms_wltp", "base", *mine)):
            if a == b or b not in wide:
                continue
            diff = (wide[a] - wide[b]).to_numpy()
            low, high = paired_bootstrap(diff)
            print(f"{a} - {b}: {diff.mean():+.3f} [{low:+.3f}, {high:+.3f}] over {len(diff)} "
                  f"cells, above in {int((diff > 0).sum())}")
    soc = (both.final_soc - both.init_soc).abs() > 0.02
    print("|end SOC - start| > 0.02: " + ", ".join(
        f"{s} {int(soc[both.strategy == s].sum())}/{int((both.strategy == s).sum())}"
        for s in wide.columns))
    kept = cells.drop_duplicates(["vehicle", "seed", "strategy"])
    print("checkpoints kept: " + ", ".join(
        f"{r.strategy} {r.vehicle} s{r.seed} {r.checkpoint}" for r in kept.itertuples()
        if r.strategy.endswith(("_best", "_bestbal"))))
    trained = kept.strategy.str.replace(r"_best(bal)?$", "", regex=True)
    print(f"training CPU s: {kept.groupby(trained).cpu_s.mean().round(1).to_dict()}")


if __name__ == "__main__":
    main()
