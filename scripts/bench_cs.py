"""Charge-sustaining benchmark (issues 11, 25, 37): trainings against DP, ECMS, A-ECMS and the rule.

    python scripts/bench_cs.py [--experiment cs] [--vehicles prius,...,rav4] [--seeds 0,1,2]
                               [--cycles wltp_c3,udds,hwfet,nedc,us06] [--jobs 2]
                               [--out outputs/bench/cs] [--evaluate-only] [override ...]

The problem is `experiment=cs` as hybrids pose it (issue 37): the engine may charge the battery
(env.load_shifting) and every start costs reward.start_cost_kj (30 kJ; 0 with the override
reward.start_cost_kj=0: load-point shifting alone). Ten vehicles by default: FASTSim's five
plug-in hybrids of the paper and five HEVs (DB rows 9, 35, 36, 55, 63), each from its
charge-sustaining start.

Each (vehicle, seed) is trained with `--experiment` (cs; cs_engine: A-ECMS's split with a learned
bias on running the engine) on WLTP-C3 (plus any Hydra overrides), in its own process (`--jobs`
at a time, one torch thread each); its final actor is evaluated deterministically, through the
shield, from the charge-sustaining start on every cycle. DP (the optimum of the scored fuel, over
SOC and the engine's state), ECMS (its s bisected on the very cycle it drives) and A-ECMS
(causal adaptive ECMS with its start hysteresis, calibrated on WLTP-C3 and crops of it: the best
control that needs no learning) run once per (vehicle, cycle) on the same problem from the same
start; the rule-based strategy too. Every figure is FASTSim's: the scored fuel is the
SOC-corrected fuel (kWh) plus the starts at their price (scored_fuel_kwh), beside the starts per
km, the maximum speed miss and the end SOC.

A cell passes when RL's scored fuel is at most 1.03 x DP's on WLTP-C3 and 1.05 x DP's on the
others, at most the rule's, its maximum speed miss within the rule's + 0.1 m/s and
|end SOC - start SOC| <= 0.02; where DP itself cannot end so (its run, the optimum with the end
priced within cs_fallback_tol and held by a steep penalty beyond, ends further: on US06, where
no strategy holds the trace and DP's cost prices the miss beside the fuel), the stated fallback: |end SOC - DP's end SOC| <= 0.02, the
same tolerance about the end the optimum reaches. Against A-ECMS: per cycle, the median over the runs of RL's scored
fuel and starts per km against A-ECMS's; the mean share of DP over the cells, RL's and A-ECMS's,
with a 95 % paired bootstrap interval of the difference; each one's worst cell. And DP's own
check: no strategy's scored fuel below DP's by more than its stated grid error on the problem
(hev_rl/optimal/dp.py stated_error), and every reference's |end SOC - start|. Prints one line per
cell, medians over seeds, training wall and CPU time; writes bench_cs.csv (cells),
bench_cs_refs.csv (rule, DP, ECMS, A-ECMS) and bench_cs_train.csv (trainings) under --out; its
last line is the CSV's path. A second call with the same --out scores the runs the first one
finished as they are and reuses its refs.csv, which is rewritten as each vehicle's references
end (delete them after changing the code or overrides).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _bench import (
    evaluate_final,
    kept_references,
    preset,
    train_timed,
    trained_earlier,
    worker_pool,
)

FUEL_LIMIT = {"wltp_c3": 1.03}   # x DP's SOC-corrected fuel; other cycles 1.05
OTHER_LIMIT = 1.05
MISS_SLACK_MPS = 0.1
SOC_TOLERANCE = 0.02


FUEL = "scored_fuel_kwh"
# the bench's ten vehicles: the paper's five PHEVs and FASTSim's five HEVs
VEHICLES = "prius,volt,cmax,i3,sonata,cmax_hev,yaris,prius_two,corolla_cross,rav4"


def _train(experiment: str, vehicle: str, seed: int, out: Path, overrides: list[str]) -> dict:
    return train_timed(experiment, vehicle, seed, out, overrides)


def _earlier(experiment: str, vehicle: str, seed: int, out: Path, overrides: list[str]) -> dict:
    return trained_earlier(vehicle, seed, out)


def problem_of(experiment: str, vehicle: str, overrides: list[str]) -> dict:
    """The problem a training of `experiment` with `overrides` poses, as the references take
    it: the start SOC, load-point shifting, the start's price, and the overrides A-ECMS's preset
    needs to pose the same."""
    from omegaconf import OmegaConf

    from hev_rl.config import compose
    from hev_rl.powersplit.setup import start_soc
    from hev_rl.resolve import env_settings, resolve_cycle, resolve_vehicle

    cfg = compose("train", [*preset(experiment), f"vehicle={vehicle}", *overrides])
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    reward_cfg = OmegaConf.to_container(cfg.reward, resolve=True)
    start_cost_kj = float(reward_cfg.get("start_cost_kj", 0.0))
    shifting = bool(env_cfg.get("load_shifting", False))
    # the start SOC alone (not resolve_env, which would calibrate A-ECMS here, one vehicle after
    # another, before the pool starts: the trainings calibrate it in parallel and cache it)
    start = start_soc(resolve_vehicle(vehicle), resolve_cycle("wltp_c3"), env_settings(env_cfg))
    return {"init_soc": start,
            "load_shifting": shifting, "start_cost_kj": start_cost_kj,
            "aecms_overrides": [f"reward.start_cost_kj={start_cost_kj}",
                                f"env.load_shifting={shifting}"]}


def _references(vehicle: str, cycles: list[str], problem: dict) -> list[dict]:
    """Rule, DP, ECMS and A-ECMS on the cycles of one vehicle, in one process (A-ECMS is
    calibrated once per vehicle and problem, and cached)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.benchmarks import optimal
    from hev_rl.resolve import aecms_controller, resolve_cycle
    from hev_rl.simulate import simulate

    init_soc, price = problem["init_soc"], problem["start_cost_kj"]
    settings = {"load_shifting": problem["load_shifting"], "start_cost_kj": price}
    aecms = aecms_controller(vehicle, False, overrides=problem["aecms_overrides"])
    rows = []
    for cycle in cycles:
        results = {"rule": simulate(vehicle, cycle, "rule", init_soc=init_soc)}
        for method in ("dp", "ecms"):
            results[method] = optimal(vehicle, cycle, method, init_soc, **settings)
        results["aecms"] = aecms.drive(resolve_cycle(cycle), init_soc)
        for strategy, res in results.items():
            rows.append({"vehicle": vehicle, "cycle": cycle, "strategy": strategy,
                         **metrics_of(res, price)})
    return rows


def metrics_of(res, start_cost_kj: float) -> dict:
    from hev_rl.sim.drive import scored_fuel_kwh

    m = res.metrics
    return {FUEL: scored_fuel_kwh(res, start_cost_kj),
            "soc_corrected_fuel_kwh": m["soc_corrected_fuel_kwh"],
            "engine_starts": m["engine_starts"], "starts_per_km": m["starts_per_km"],
            "max_speed_miss_mps": m["max_speed_miss_mps"], "init_soc": m["init_soc"],
            "final_soc": m["final_soc"]}


def _evaluate(train_row: dict, cycles: list[str], start_cost_kj: float) -> list[dict]:
    return evaluate_final(train_row, cycles, lambda res: metrics_of(res, start_cost_kj))


def judge(cells: pd.DataFrame, refs: pd.DataFrame) -> pd.DataFrame:
    """One row per (vehicle, seed, cycle): RL beside rule, DP and ECMS, and the pass checks."""
    wide = refs.pivot_table(index=["vehicle", "cycle"], columns="strategy",
                            values=[FUEL, "max_speed_miss_mps", "final_soc", "starts_per_km"])
    wide.columns = [f"{strategy}_{metric}" for metric, strategy in wide.columns]
    out = cells.merge(wide.reset_index(), on=["vehicle", "cycle"])
    fuel = FUEL
    out["rl_fuel_kwh"] = out[fuel]
    out["share_of_dp_pct"] = 100 * out[f"dp_{fuel}"] / out[fuel]
    out["ecms_share_of_dp_pct"] = 100 * out[f"dp_{fuel}"] / out[f"ecms_{fuel}"]
    out["aecms_share_of_dp_pct"] = 100 * out[f"dp_{fuel}"] / out[f"aecms_{fuel}"]
    limit = out.cycle.map(FUEL_LIMIT).fillna(OTHER_LIMIT)
    out["ok_vs_dp"] = out[fuel] <= limit * out[f"dp_{fuel}"]
    out["ok_vs_rule"] = out[fuel] <= out[f"rule_{fuel}"]
    out["ok_miss"] = out.max_speed_miss_mps <= out.rule_max_speed_miss_mps + MISS_SLACK_MPS
    out["soc_target"] = soc_target(out.init_soc, out.dp_final_soc)
    out["ok_soc"] = (out.final_soc - out.soc_target).abs() <= SOC_TOLERANCE
    out["passed"] = out[["ok_vs_dp", "ok_vs_rule", "ok_miss", "ok_soc"]].all(axis=1)
    return out


def soc_target(init_soc: pd.Series, dp_final_soc: pd.Series) -> pd.Series:
    """The end SOC a run is checked against: its start, or where DP's own run ends beyond
    SOC_TOLERANCE of it (DP cannot balance the cell), DP's end."""
    return init_soc.where((dp_final_soc - init_soc).abs() <= SOC_TOLERANCE, dp_final_soc)


def soc_summary(result: pd.DataFrame) -> str:
    """The SOC check in counts: beyond the tolerance of the start, and of the target (the
    check), with the cells where DP itself cannot balance."""
    strict = int(((result.final_soc - result.init_soc).abs() > SOC_TOLERANCE).sum())
    fallback = result[result.soc_target != result.init_soc]
    cells = sorted({(r.vehicle, r.cycle, r.dp_final_soc - r.init_soc)
                    for _, r in fallback.iterrows()})
    return (f"SOC: {strict} of {len(result)} runs end beyond {SOC_TOLERANCE} of their start; "
            f"{int((~result.ok_soc).sum())} fail the check (within {SOC_TOLERANCE} of the start, "
            f"or of DP's end where DP itself ends beyond it: "
            + (", ".join(f"{v} {c} {d:+.4f}" for v, c, d in cells) or "none") + ")")


def paired_bootstrap(diff: np.ndarray, reps: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """95 % interval of the mean of paired differences, resampling the cells (seeded)."""
    rng = np.random.default_rng(seed)
    means = diff[rng.integers(0, diff.size, (reps, diff.size))].mean(axis=1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def against_aecms(result: pd.DataFrame) -> str:
    """Issue 25's comparison of RL with causal adaptive ECMS, cell by cell."""
    lines = ["RL against A-ECMS (causal adaptive ECMS with its start hysteresis; scored fuel, "
             "share of DP %, starts per km):"]
    fuel = FUEL
    for cycle, group in result.groupby("cycle", sort=False):
        rl, aecms = group[fuel].median(), group[f"aecms_{fuel}"].median()
        rl_starts, aecms_starts = (group.starts_per_km.median(),
                                   group.aecms_starts_per_km.median())
        lines.append(f"  {cycle:8s} median fuel RL {rl:.4f} kWh, A-ECMS {aecms:.4f} "
                     f"({'RL at most A-ECMS' if rl <= aecms else 'RL above'}); median share RL "
                     f"{group.share_of_dp_pct.median():.2f}, A-ECMS "
                     f"{group.aecms_share_of_dp_pct.median():.2f}, ECMS "
                     f"{group.ecms_share_of_dp_pct.median():.2f}; starts/km RL {rl_starts:.2f}, "
                     f"A-ECMS {aecms_starts:.2f}, DP {group.dp_starts_per_km.median():.2f} "
                     f"({'RL at most A-ECMS' if rl_starts <= aecms_starts else 'RL above'})")
    diff = (result.share_of_dp_pct - result.aecms_share_of_dp_pct).to_numpy()
    low, high = paired_bootstrap(diff)
    lines.append(f"  mean share over {len(result)} cells: RL {result.share_of_dp_pct.mean():.2f}, "
                 f"A-ECMS {result.aecms_share_of_dp_pct.mean():.2f}, ECMS "
                 f"{result.ecms_share_of_dp_pct.mean():.2f}; RL - A-ECMS {diff.mean():+.3f} "
                 f"points, 95 % paired bootstrap interval [{low:+.3f}, {high:+.3f}]")
    lines.append(f"  worst cell: RL {result.share_of_dp_pct.min():.2f}, A-ECMS "
                 f"{result.aecms_share_of_dp_pct.min():.2f}; RL above A-ECMS in "
                 f"{int((diff > 0).sum())} of {len(result)} cells")
    return "\n".join(lines)


def dp_check(result: pd.DataFrame, refs: pd.DataFrame, problem: dict) -> str:
    """No strategy's scored fuel below DP's by more than DP's stated grid error on the problem
    (`stated_error`; where none is stated, every cell below DP is listed); and how far each
    reference ends from its start."""
    from hev_rl.optimal.dp import stated_error

    error = stated_error(problem["load_shifting"], problem["start_cost_kj"])
    fuel = FUEL
    rows = [(f"rl s{r.seed}", r.vehicle, r.cycle, r[fuel], r[f"dp_{fuel}"])
            for _, r in result.iterrows()]
    dp = refs[refs.strategy == "dp"].set_index(["vehicle", "cycle"])[fuel]
    rows += [(r.strategy, r.vehicle, r.cycle, r[fuel], dp[(r.vehicle, r.cycle)])
             for _, r in refs[refs.strategy != "dp"].iterrows()]
    below = [(name, v, c, 100 * (f / d - 1)) for name, v, c, f, d in rows
             if f < d * (1 - (error or 0.0))]
    best = min(100 * (f / d - 1) for *_, f, d in rows)
    if error is None:
        text = ("DP's check: no grid error is stated for this problem (scripts/dp_accuracy.py "
                f"measures it); strategies below DP: {len(below)}")
    else:
        text = (f"DP's check: no strategy below DP by more than its stated grid error on this "
                f"problem ({100 * error:.2f} %): {'holds' if not below else 'FAILS'}")
    text += f"; the closest any strategy comes, {best:+.3f} % of DP's fuel"
    text += "".join(f"\n  {n} {v} {c}: {d:+.3f} %" for n, v, c, d in below)
    d_soc = (refs.final_soc - refs.init_soc).abs()
    worst = refs.assign(d_soc=d_soc).groupby("strategy").d_soc.max()
    off = refs[(d_soc > SOC_TOLERANCE) & (refs.strategy != "rule")]
    text += ("\nreferences' largest |end SOC - start|: "
             + ", ".join(f"{k} {v:.4f}" for k, v in worst.items())
             + "".join(f"\n  beyond {SOC_TOLERANCE}: {r.strategy} {r.vehicle} {r.cycle} "
                       f"{r.final_soc - r.init_soc:+.4f}" for _, r in off.iterrows()))
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="cs")
    parser.add_argument("--vehicles", default=VEHICLES)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--cycles", default="wltp_c3,udds,hwfet,nedc,us06")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="outputs/bench/cs")
    parser.add_argument("--evaluate-only", action="store_true",
                        help="score the runs already under --out/runs (no training)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    vehicles = args.vehicles.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    cycles = args.cycles.split(",")

    began = time.perf_counter()
    problems = {v: problem_of(args.experiment, v, args.overrides) for v in vehicles}
    with worker_pool(args.jobs) as pool:
        # Seed-major, so that a benchmark cut short still has every vehicle's first seeds.
        trainings = [pool.submit(_earlier if args.evaluate_only else _train, args.experiment,
                                 v, s, out, args.overrides) for s in seeds for v in vehicles]
        # The references do not depend on the seed: kept in refs.csv and reused by later calls
        # with the same --out (delete it after changing the DP or the rule).
        refs_path = out / "refs.csv"
        done = pd.read_csv(refs_path) if refs_path.is_file() else pd.DataFrame(
            columns=["vehicle", "cycle"])
        have = set(zip(done.vehicle, done.cycle, strict=True))
        references = []
        for v in vehicles:
            missing = [c for c in cycles if (v, c) not in have]
            if missing:
                references.append(pool.submit(_references, v, missing, problems[v]))
        train_rows = [f.result() for f in trainings]
        evaluations = [pool.submit(_evaluate, row, cycles,
                                   problems[row["vehicle"]]["start_cost_kj"])
                       for row in train_rows]
        refs = kept_references(refs_path, done, references)  # re-read by a later call
        refs = refs[refs.vehicle.isin(vehicles) & refs.cycle.isin(cycles)]
        cells = pd.DataFrame([r for f in evaluations for r in f.result()])
    trains = pd.DataFrame(train_rows)
    result = judge(cells, refs)

    cols = ["vehicle", "seed", "cycle", "rl_fuel_kwh", "share_of_dp_pct", "aecms_share_of_dp_pct",
            "starts_per_km", "aecms_starts_per_km", "max_speed_miss_mps",
            "rule_max_speed_miss_mps", "init_soc", "final_soc", "passed"]
    with pd.option_context("display.width", 200, "display.max_rows", 500,
                           "display.float_format", "{:.3f}".format):
        print(result[cols].to_string(index=False))
        print("\nmedian share of DP over seeds (RL | A-ECMS), %:")
        print(result.groupby(["vehicle", "cycle"])[["share_of_dp_pct", "aecms_share_of_dp_pct"]]
              .median().unstack("cycle").round(1).to_string())
        print("\nfailed checks:")
        failed = result[~result.passed]
        checks = ["ok_vs_dp", "ok_vs_rule", "ok_miss", "ok_soc"]
        for _, row in failed.iterrows():
            why = [c[3:] for c in checks if not row[c]]
            print(f"  {row.vehicle} s{row.seed} {row.cycle}: {', '.join(why)} (share "
                  f"{row.share_of_dp_pct:.1f} %, miss {row.max_speed_miss_mps:.2f} m/s, "
                  f"dSOC {row.final_soc - row.init_soc:+.3f})")
        print(f"\ncells passed: {int(result.passed.sum())} / {len(result)}")
        print(soc_summary(result))
        print("\n" + against_aecms(result))
        print("\n" + dp_check(result, refs, problems[vehicles[0]]))
        print("\ntraining (one process per run, one torch thread):")
        print(trains[["vehicle", "seed", "wall_s", "cpu_s", "env_steps_per_s", "updates_per_s",
                      "kept_episode"]]
              .round(1).to_string(index=False))
        print(f"median training wall {trains.wall_s.median():.0f} s (max {trains.wall_s.max():.0f}"
              f" s), CPU {trains.cpu_s.median():.0f} s (max {trains.cpu_s.max():.0f} s), "
              f"{trains.env_steps_per_s.median():.0f} env steps/s, "
              f"{trains.updates_per_s.median():.0f} updates/s; benchmark wall "
              f"{time.perf_counter() - began:.0f} s with {args.jobs} jobs")
    result.to_csv(out / "bench_cs.csv", index=False)
    refs.to_csv(out / "bench_cs_refs.csv", index=False)
    trains.to_csv(out / "bench_cs_train.csv", index=False)
    print(out / "bench_cs.csv")


if __name__ == "__main__":
    sys.exit(main())
