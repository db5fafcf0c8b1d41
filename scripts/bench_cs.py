"""Charge-sustaining benchmark (issue 11): `experiment=cs` trainings against DP, ECMS and the rule.

    python scripts/bench_cs.py [--vehicles prius,volt,cmax,i3,sonata] [--seeds 0,1,2]
                               [--cycles wltp_c3,udds,hwfet,nedc,us06] [--jobs 2]
                               [--out outputs/bench/cs] [--evaluate-only] [override ...]

Each (vehicle, seed) is trained with `experiment=cs` on WLTP-C3 (plus any Hydra overrides), in
its own process (`--jobs` at a time, one torch thread each); its final actor is evaluated
deterministically, through the shield, from the charge-sustaining start on every cycle. DP and
ECMS run once per (vehicle, cycle) from the same start; the rule-based strategy too. Every
figure is FASTSim's: SOC-corrected fuel (kWh), maximum speed miss, end SOC.

A cell passes when RL's SOC-corrected fuel is at most 1.03 x DP's on WLTP-C3 and 1.05 x DP's on
the others, at most the rule's, its maximum speed miss within the rule's + 0.1 m/s and
|end SOC - start SOC| <= 0.02. Prints one line per cell, medians over seeds, training wall time,
environment steps/s and learner updates/s; writes bench_cs.csv (cells) and bench_cs_train.csv
(trainings) under --out; its last line is the CSV's path.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd
from _bench import evaluate_final, train_timed, trained_earlier

FUEL_LIMIT = {"wltp_c3": 1.03}   # x DP's SOC-corrected fuel; other cycles 1.05
OTHER_LIMIT = 1.05
MISS_SLACK_MPS = 0.1
SOC_TOLERANCE = 0.02


def _train(vehicle: str, seed: int, out: Path, overrides: list[str]) -> dict:
    return train_timed("cs", vehicle, seed, out, overrides)


def _earlier(vehicle: str, seed: int, out: Path, overrides: list[str]) -> dict:
    return trained_earlier(vehicle, seed, out)


def _references(vehicle: str, cycle: str, init_soc: float) -> list[dict]:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.optimal import optimal
    from hev_rl.simulate import simulate

    rows = []
    results = {"rule": simulate(vehicle, cycle, "rule", init_soc=init_soc)}
    for method in ("dp", "ecms"):
        results[method] = optimal(vehicle, cycle, method=method, init_soc=init_soc)
    for strategy, res in results.items():
        rows.append({"vehicle": vehicle, "cycle": cycle, "strategy": strategy,
                     **_metrics(res)})
    return rows


def _metrics(res) -> dict:
    m = res.metrics
    return {"soc_corrected_fuel_kwh": m["soc_corrected_fuel_kwh"],
            "max_speed_miss_mps": m["max_speed_miss_mps"], "init_soc": m["init_soc"],
            "final_soc": m["final_soc"]}


def _evaluate(train_row: dict, cycles: list[str]) -> list[dict]:
    return evaluate_final(train_row, cycles, _metrics)


def judge(cells: pd.DataFrame, refs: pd.DataFrame) -> pd.DataFrame:
    """One row per (vehicle, seed, cycle): RL beside rule, DP and ECMS, and the pass checks."""
    wide = refs.pivot_table(index=["vehicle", "cycle"], columns="strategy",
                            values=["soc_corrected_fuel_kwh", "max_speed_miss_mps", "final_soc"])
    wide.columns = [f"{strategy}_{metric}" for metric, strategy in wide.columns]
    out = cells.merge(wide.reset_index(), on=["vehicle", "cycle"])
    fuel = "soc_corrected_fuel_kwh"
    out["rl_fuel_kwh"] = out[fuel]
    out["share_of_dp_pct"] = 100 * out[f"dp_{fuel}"] / out[fuel]
    out["ecms_share_of_dp_pct"] = 100 * out[f"dp_{fuel}"] / out[f"ecms_{fuel}"]
    limit = out.cycle.map(FUEL_LIMIT).fillna(OTHER_LIMIT)
    out["ok_vs_dp"] = out[fuel] <= limit * out[f"dp_{fuel}"]
    out["ok_vs_rule"] = out[fuel] <= out[f"rule_{fuel}"]
    out["ok_miss"] = out.max_speed_miss_mps <= out.rule_max_speed_miss_mps + MISS_SLACK_MPS
    out["ok_soc"] = (out.final_soc - out.init_soc).abs() <= SOC_TOLERANCE
    out["passed"] = out[["ok_vs_dp", "ok_vs_rule", "ok_miss", "ok_soc"]].all(axis=1)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="prius,volt,cmax,i3,sonata")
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

    from hev_rl.config import compose
    from hev_rl.env import PowerSplitEnv

    began = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        # Seed-major, so that a benchmark cut short still has every vehicle's first seeds.
        trainings = [pool.submit(_earlier if args.evaluate_only else _train, v, s, out,
                                 args.overrides) for s in seeds for v in vehicles]
        # The references do not depend on the seed: kept in refs.csv and reused by later calls
        # with the same --out (delete it after changing the DP or the rule).
        refs_path = out / "refs.csv"
        done = pd.read_csv(refs_path) if refs_path.is_file() else pd.DataFrame(
            columns=["vehicle", "cycle"])
        have = set(zip(done.vehicle, done.cycle, strict=True))
        references = []
        for v in vehicles:
            cfg = compose("train", ["experiment=cs", f"vehicle={v}"])
            start = PowerSplitEnv(v, "wltp_c3", dict(cfg.env), dict(cfg.reward)).runs.init_soc
            references += [pool.submit(_references, v, c, start) for c in cycles
                           if (v, c) not in have]
        train_rows = [f.result() for f in trainings]
        evaluations = [pool.submit(_evaluate, row, cycles) for row in train_rows]
        refs = pd.concat([done, pd.DataFrame([r for f in references for r in f.result()])],
                         ignore_index=True)
        refs.to_csv(refs_path, index=False)
        refs = refs[refs.vehicle.isin(vehicles) & refs.cycle.isin(cycles)]
        cells = pd.DataFrame([r for f in evaluations for r in f.result()])
    trains = pd.DataFrame(train_rows)
    result = judge(cells, refs)

    cols = ["vehicle", "seed", "cycle", "rl_fuel_kwh", "share_of_dp_pct", "ecms_share_of_dp_pct",
            "rule_soc_corrected_fuel_kwh", "max_speed_miss_mps", "rule_max_speed_miss_mps",
            "init_soc", "final_soc", "passed"]
    with pd.option_context("display.width", 200, "display.max_rows", 500,
                           "display.float_format", "{:.3f}".format):
        print(result[cols].to_string(index=False))
        print("\nmedian share of DP over seeds (RL | ECMS), %:")
        print(result.groupby(["vehicle", "cycle"])[["share_of_dp_pct", "ecms_share_of_dp_pct"]]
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
        print("\ntraining (one process per run, one torch thread):")
        print(trains[["vehicle", "seed", "wall_s", "cpu_s", "env_steps_per_s", "updates_per_s"]]
              .round(1).to_string(index=False))
        print(f"median training wall {trains.wall_s.median():.0f} s (max {trains.wall_s.max():.0f}"
              f" s), CPU {trains.cpu_s.median():.0f} s (max {trains.cpu_s.max():.0f} s), "
              f"{trains.env_steps_per_s.median():.0f} env steps/s, "
              f"{trains.updates_per_s.median():.0f} updates/s; benchmark wall "
              f"{time.perf_counter() - began:.0f} s with {args.jobs} jobs")
    result.to_csv(out / "bench_cs.csv", index=False)
    trains.to_csv(out / "bench_cs_train.csv", index=False)
    print(out / "bench_cs.csv")


if __name__ == "__main__":
    sys.exit(main())
