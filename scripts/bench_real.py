"""Real-driving benchmark (issue 38): agents trained on real days and on WLTP-C3, against DP, ECMS,
A-ECMS calibrated each way and the rule, on the GPS days of a split.

    python scripts/bench_real.py [--vehicles prius,...,rav4] [--seeds 0,1,2] [--days test]
                                 [--jobs 2] [--out outputs/bench/real]
                                 [--wltp-out outputs/bench/cs_engine2] [override ...]

The problem is bench_cs's as hybrids pose it (load-point shifting, 30 kJ a start, from the
charge-sustaining start, ending balanced), on the days of `--days` (conf/real_split.yaml;
docs/real.md). Per (vehicle, seed): `experiment=cs_real` trained on windows of the training
days (with A-ECMS, whose split it biases, calibrated on training days) into --out/runs, and
`experiment=cs_engine` trained on WLTP-C3: the runs under --wltp-out are reused where they have
a final checkpoint (bench_cs's), else trained there. Per (vehicle, day): DP, ECMS (s bisected on
the day it drives), A-ECMS calibrated on WLTP-C3 (`aecms_wltp`) and on the training days
(`aecms_real`, as cs_real's reward calibrates it: `real_aecms_settings`), and the rule; kept in
--out/refs.csv as each vehicle's references end, and reused by a later call with the same
--out. The references are queued first (the longest jobs), then the trainings, which are
evaluated after their last episode only (the benchmark scores the final policies itself; the
same training to the bit, scripts/bench_eval_cost.py), then the scoring of each final policy.

Scored as bench_cs scores: the scored fuel (SOC-corrected fuel + starts at their price) as a
share of DP's. Prints one line per (day, strategy): the mean share over vehicles and seeds; the
mean share of DP over the cells of RL on real days against A-ECMS calibrated on the same days,
with a 95 % paired bootstrap interval of the difference (and the same for the WLTP-C3-trained
pair: how far certification training carries); the cells beyond 1.03 x DP's scored fuel or
|end SOC - start| > 0.02 (or from DP's end, where DP's own run ends further: bench_cs's
fallback); the wall time. Writes bench_real.csv (cells, wide) and
bench_real.png (share of DP per day against the day's mean speed) under --out.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _bench import evaluate_final, kept_references, train_timed, worker_pool
from bench_cs import (
    FUEL,
    SOC_TOLERANCE,
    VEHICLES,
    _references,
    metrics_of,
    paired_bootstrap,
    problem_of,
    soc_target,
)

DAY_LIMIT = 1.03          # x DP's scored fuel, every day
STRATEGIES = ("rl_real", "aecms_real", "rl_wltp", "aecms_wltp", "ecms", "rule")


def _evaluate(row: dict, days: list[str], start_cost_kj: float, label: str) -> list[dict]:
    rows = evaluate_final(row, days, lambda res: metrics_of(res, start_cost_kj))
    return [{**r, "strategy": label} for r in rows]


def real_aecms_settings(overrides: list[str]) -> dict:
    """The A-ECMS settings experiment=cs_real calibrates on (its reward's aecms_fit_cycle, the
    training days, and aecms_variants, windows of training days, over conf/optimal.yaml's)."""
    from omegaconf import OmegaConf

    from hev_rl.config import compose
    from hev_rl.resolve import reward_aecms_settings

    reward = compose("train", ["experiment=cs_real", *overrides]).reward
    return reward_aecms_settings(OmegaConf.to_container(reward, resolve=True))


def _refs(vehicle: str, days: list[str], problem: dict, real_settings: dict) -> list[dict]:
    """bench_cs's references (its A-ECMS calibrated on WLTP-C3) and A-ECMS calibrated on the
    training days, in one process."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.resolve import aecms_controller, resolve_cycle

    # calibrated (or read from the cache) before the references' DP: from an empty cache, the
    # vehicle's cs_real trainings, queued behind this job, then read it instead of calibrating
    # it again beside it
    aecms = aecms_controller(vehicle, False, real_settings,
                             overrides=problem["aecms_overrides"])
    rows = [{**r, "strategy": "aecms_wltp" if r["strategy"] == "aecms" else r["strategy"]}
            for r in _references(vehicle, days, problem)]
    for day in days:
        res = aecms.drive(resolve_cycle(day), problem["init_soc"])
        rows.append({"vehicle": vehicle, "cycle": day, "strategy": "aecms_real",
                     **metrics_of(res, problem["start_cost_kj"])})
    return rows


def judge(cells: pd.DataFrame, refs: pd.DataFrame) -> pd.DataFrame:
    """One row per (vehicle, seed, day, strategy) with its share of DP and its checks; the
    references repeated for every seed, so that each pair below is paired cell by cell."""
    dp = (refs[refs.strategy == "dp"].set_index(["vehicle", "cycle"])[[FUEL, "final_soc"]]
          .rename(columns={FUEL: "dp_fuel", "final_soc": "dp_final_soc"}))
    seeds = cells[["vehicle", "seed"]].drop_duplicates()
    others = refs[refs.strategy != "dp"].merge(seeds, on="vehicle")
    out = pd.concat([cells, others], ignore_index=True).join(dp, on=["vehicle", "cycle"])
    out["share_of_dp_pct"] = 100 * out.dp_fuel / out[FUEL]
    out["ok_fuel"] = out[FUEL] <= DAY_LIMIT * out.dp_fuel
    out["ok_soc"] = (out.final_soc - soc_target(out.init_soc, out.dp_final_soc)).abs() <= SOC_TOLERANCE
    return out


def compare(result: pd.DataFrame, learned: str, baseline: str) -> str:
    wide = result.pivot_table(index=["vehicle", "seed", "cycle"], columns="strategy",
                              values="share_of_dp_pct")
    diff = (wide[learned] - wide[baseline]).to_numpy()
    low, high = paired_bootstrap(diff)
    return (f"{learned} {wide[learned].mean():.2f} against {baseline} {wide[baseline].mean():.2f} "
            f"% of DP over {len(diff)} cells: {diff.mean():+.3f} points, 95 % paired bootstrap "
            f"[{low:+.3f}, {high:+.3f}]; above in {int((diff > 0).sum())}")


def figure(result: pd.DataFrame, speeds: pd.Series, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    means = result.groupby(["cycle", "strategy"]).share_of_dp_pct.mean().unstack()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for strategy, marker in zip(STRATEGIES, "o^sv*x", strict=True):
        if strategy in means:
            ax.scatter(speeds[means.index], means[strategy], marker=marker, label=strategy)
    ax.set_xlabel("the day's mean speed, stops included (km/h)")
    ax.set_ylabel("share of DP's scored fuel (%), mean over vehicles and seeds")
    ax.set_title("Real driving: test days")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default=VEHICLES)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--days", default="test", help="a split of conf/real_split.yaml")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="outputs/bench/real")
    parser.add_argument("--wltp-out", default="outputs/bench/cs_engine2",
                        help="bench_cs's --out: its cs_engine runs are reused")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    from hev_rl import runs
    from hev_rl.resolve import resolve_cycle
    from hev_rl.sim.real import split_days

    out, wltp_out = Path(args.out), Path(args.wltp_out)
    out.mkdir(parents=True, exist_ok=True)
    vehicles, seeds = args.vehicles.split(","), [int(s) for s in args.seeds.split(",")]
    days = split_days(args.days)
    real_settings = real_aecms_settings(args.overrides)

    began = time.perf_counter()
    problems = {v: problem_of("cs_real", v, args.overrides) for v in vehicles}
    with worker_pool(args.jobs) as pool:
        refs_path = out / "refs.csv"
        done = pd.read_csv(refs_path) if refs_path.is_file() else pd.DataFrame(
            columns=["vehicle", "cycle"])
        have = set(zip(done.vehicle, done.cycle, strict=True))
        # The references first: a vehicle's are one job of up to ~10 min of CPU (DP on every
        # day), the longest in the queue, so that none is left running alone at the end; the
        # evaluations, queued last, take ~20 s each.
        references = [pool.submit(_refs, v, [d for d in days if (v, d) not in have],
                                  problems[v], real_settings)
                      for v in vehicles if any((v, d) not in have for d in days)]
        # the benchmark scores each final policy itself: no learning curve (the same training
        # to the bit, 0.85 x its CPU)
        jobs = [(label, v, pool.submit(train_timed, experiment, v, s, folder, args.overrides,
                                       eval_last_only=True))
                for s in seeds for v in vehicles
                for label, experiment, folder in (("rl_real", "cs_real", out),
                                                  ("rl_wltp", "cs_engine", wltp_out))]
        # kept for a later call as each vehicle's end (the trainings run meanwhile)
        refs = kept_references(refs_path, done, references)
        evaluations = [pool.submit(_evaluate, f.result(), days, problems[v]["start_cost_kj"],
                                   label) for label, v, f in jobs]
        refs = refs[refs.vehicle.isin(vehicles) & refs.cycle.isin(days)]
        cells = pd.DataFrame([r for f in evaluations for r in f.result()])
    result = judge(cells, refs)
    runs.write_atomic(out / "bench_real.csv", result.to_csv(index=False))

    cycles = {d: resolve_cycle(d) for d in days}
    speeds = pd.Series({d: c.distance_km / (c.duration_s / 3600) for d, c in cycles.items()})
    table = result.groupby(["cycle", "strategy"]).share_of_dp_pct.mean().unstack()
    table = table[[s for s in STRATEGIES if s in table]]
    table.insert(0, "km/h", speeds[table.index].round(1))
    with pd.option_context("display.width", 200, "display.float_format", "{:.2f}".format):
        print(f"share of DP's scored fuel, %, mean over {len(vehicles)} vehicles (RL: and "
              f"{len(seeds)} seeds), on the {args.days} days:")
        print(table.to_string())
        print("mean " + "  ".join(f"{s} {result[result.strategy == s].share_of_dp_pct.mean():.2f}"
                                  for s in table.columns[1:]))
    print("\n" + compare(result, "rl_real", "aecms_real"))
    print(compare(result, "rl_wltp", "aecms_wltp"))
    print(compare(result, "rl_real", "rl_wltp"))
    for check, label in (("ok_fuel", f"beyond {DAY_LIMIT} x DP"),
                         ("ok_soc", f"|end SOC - start| > {SOC_TOLERANCE}")):
        bad = result[~result[check]]
        print(f"cells {label}: " + ", ".join(
            f"{s} {int((bad.strategy == s).sum())}/{int((result.strategy == s).sum())}"
            for s in STRATEGIES))
    dp = refs[refs.strategy == "dp"]
    print(f"DP's |end SOC - start|: at most {np.abs(dp.final_soc - dp.init_soc).max():.4f}")
    figure(result, speeds, out / "bench_real.png")
    print(f"benchmark wall {time.perf_counter() - began:.0f} s with {args.jobs} jobs")
    print(out / "bench_real.csv")


if __name__ == "__main__":
    main()
