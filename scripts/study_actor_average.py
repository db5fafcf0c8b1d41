"""Does an averaged actor carry the engine-timing agent (experiment=cs_engine) further than its
final one? A validation study for issue 37, on validation data only, with no training: it scores
the runs of a `scripts/study_cs_generator.py` call (`base`, a checkpoint after every episode).

    python scripts/study_actor_average.py --study outputs/study/cs_generator30 --episodes 30
        [--refs outputs/bench/real_val] [--jobs 2]

For each (vehicle, seed) run under --study/base/runs, four actors are scored on the 8 validation
days of conf/real_split.yaml, from the run's charge-sustaining start:
  final     the final checkpoint's actor (what training returns);
  target    its target actor (Polyak-averaged, tau = agent.tau, over the last few hundred updates);
  avg5      the mean of the weights of the last 5 episodes' actors (the last one final.pt);
  avg10     the same over the last 10.
The averaged ones are written beside the run's checkpoints as avg_<name>.pt (the final one with
its actor replaced). Also `gated`: the final actor where its scored fuel on WLTP-C3 (the training
cycle, its last evaluation in metrics.csv) is at most A-ECMS's there (from a bench_cs.py call's
refs.csv, --wltp-refs), else A-ECMS itself (u = 0 of the residual): a gate on training data only. Prints, against A-ECMS calibrated on WLTP-C3 (from the bench_real call of
--refs) and against `final`, the mean share of DP's scored fuel and a 95 % paired bootstrap.
"""

from __future__ import annotations

import argparse
import copy
import io
from pathlib import Path

import pandas as pd
from _bench import evaluate_final, worker_pool
from bench_cs import FUEL, metrics_of, paired_bootstrap, problem_of

AVERAGED_EPISODES = {"avg5": 5, "avg10": 10}


def averaged_checkpoints(run_dir: Path, episodes: int) -> dict[str, str]:
    """{actor name: checkpoint file} of the four actors, the averaged ones written here."""
    import torch

    from hev_rl import runs

    folder = run_dir / "checkpoints"
    final = torch.load(folder / "final.pt", weights_only=False)
    actors = {"target": final["agent"]["actor_target"]}
    for name, last in AVERAGED_EPISODES.items():
        files = [f"episode_{e}.pt" for e in range(episodes - last + 1, episodes)] + ["final.pt"]
        weights = [torch.load(folder / f, weights_only=False)["agent"]["actor"] for f in files]
        actors[name] = {k: sum(w[k] for w in weights) / len(weights) for k in weights[0]}
    names = {"final": "final.pt"}
    for name, actor in actors.items():
        state = copy.deepcopy(final)
        state["agent"]["actor"] = actor
        buffer = io.BytesIO()
        torch.save(state, buffer)
        runs.write_atomic(folder / f"avg_{name}.pt", buffer.getvalue())
        names[name] = f"avg_{name}.pt"
    return names


def gated(cells: pd.DataFrame, aecms: pd.DataFrame, study: Path, wltp_refs: str) -> pd.DataFrame:
    """The `gated` cells: each run's final cells where it beat A-ECMS on WLTP-C3, else A-ECMS's."""
    refs = pd.read_csv(wltp_refs)
    on_wltp = refs[(refs.strategy == "aecms") & (refs.cycle == "wltp_c3")].set_index("vehicle")
    parts = []
    for (vehicle, seed), final in cells[cells.strategy == "final"].groupby(["vehicle", "seed"]):
        rl_kwh = pd.read_csv(study / "base" / "runs" / f"{vehicle}_s{seed}" / "metrics.csv"
                             ).scored_fuel_kwh.iloc[-1]
        kept = final if rl_kwh <= on_wltp.loc[vehicle, FUEL] else aecms[
            (aecms.vehicle == vehicle) & (aecms.seed == seed)]
        print(f"gate {vehicle} s{seed}: RL {rl_kwh:.4f} kWh on WLTP-C3, A-ECMS "
              f"{on_wltp.loc[vehicle, FUEL]:.4f}: {'RL' if kept is final else 'A-ECMS'} kept")
        parts.append(kept.assign(strategy="gated"))
    return pd.concat(parts, ignore_index=True)


def _scored(run_dir: str, vehicle: str, seed: int, days: list[str], episodes: int) -> list[dict]:
    start_cost_kj = problem_of("cs_engine", vehicle, [])["start_cost_kj"]
    row = {"run_dir": run_dir, "vehicle": vehicle, "seed": seed}
    rows = []
    for name, checkpoint in averaged_checkpoints(Path(run_dir), episodes).items():
        rows += [{**r, "strategy": name} for r in
                 evaluate_final(row, days, lambda res: metrics_of(res, start_cost_kj), checkpoint)]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", required=True, help="a study_cs_generator.py --out")
    parser.add_argument("--episodes", type=int, required=True, help="its --episodes")
    parser.add_argument("--refs", default="outputs/bench/real_val",
                        help="a bench_real.py --days validation --out")
    parser.add_argument("--wltp-refs", default="outputs/bench/cs_engine_e30/refs.csv",
                        help="a bench_cs.py --experiment cs_engine call's refs.csv (A-ECMS on "
                             "WLTP-C3, for the gate)")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    from hev_rl.sim.real import split_days

    days = split_days("validation")
    run_dirs = sorted((Path(args.study) / "base" / "runs").glob("*_s*"))
    if not run_dirs:
        raise SystemExit(f"error: no runs under {args.study}/base/runs: run "
                         "scripts/study_cs_generator.py --variants base first")
    with worker_pool(args.jobs) as pool:
        futures = [pool.submit(_scored, str(d), d.name.rsplit("_s", 1)[0],
                               int(d.name.rsplit("_s", 1)[1]), days, args.episodes)
                   for d in run_dirs]
        cells = pd.DataFrame([r for f in futures for r in f.result()])
    refs = pd.read_csv(Path(args.refs) / "refs.csv")
    dp = refs[refs.strategy == "dp"].set_index(["vehicle", "cycle"])[FUEL].rename("dp_fuel")
    aecms = refs[refs.strategy == "aecms_wltp"].merge(cells[["vehicle", "seed"]].drop_duplicates(),
                                                      on="vehicle")
    both = pd.concat([cells, aecms, gated(cells, aecms, Path(args.study), args.wltp_refs)],
                     ignore_index=True).join(dp, on=["vehicle", "cycle"])
    both["share_of_dp_pct"] = 100 * both.dp_fuel / both[FUEL]
    wide = both.pivot_table(index=["vehicle", "seed", "cycle"], columns="strategy",
                            values="share_of_dp_pct")
    print(f"share of DP's scored fuel, %, on the {len(days)} validation days, "
          f"{args.episodes} episodes, mean over seeds:")
    with pd.option_context("display.float_format", "{:.3f}".format, "display.width", 200):
        print(wide.groupby("vehicle").mean().to_string())
    for actor in ("final", "target", *AVERAGED_EPISODES, "gated"):
        for baseline in ("aecms_wltp", "final"):
            if actor == baseline:
                continue
            diff = (wide[actor] - wide[baseline]).to_numpy()
            low, high = paired_bootstrap(diff)
            print(f"{actor} - {baseline}: {diff.mean():+.3f} [{low:+.3f}, {high:+.3f}] over "
                  f"{len(diff)} cells, above in {int((diff > 0).sum())}")
    soc = (both.final_soc - both.init_soc).abs() > 0.02
    print("|end SOC - start| > 0.02: " + ", ".join(
        f"{s} {int(soc[both.strategy == s].sum())}/{int((both.strategy == s).sum())}"
        for s in wide.columns))


if __name__ == "__main__":
    main()
