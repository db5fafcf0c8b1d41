"""Charge-sustaining set-ups side by side: train each variant of `experiment=cs`, score it
against DP from the charge-sustaining start (issue 11's criteria), print one row per run.

    python scripts/studies/cs_variants.py --variants base,gamma0 --vehicles prius --seeds 0,1 --jobs 2
    python scripts/studies/cs_variants.py --list

Each variant is a list of overrides on top of `experiment=cs` (VARIANTS below). A run passes
when, on every cycle scored, its SOC-corrected fuel is within the bound of DP's (1.03 x on the
training cycle, 1.05 x elsewhere) and at or below the rule's, its speed miss within the rule's
+ 0.1 m/s, and its final SOC within 0.02 of its start. The log goes to stdout; runs to --out.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

VARIANTS: dict[str, list[str]] = {
    "base": [],
    # (sm3d7, the actor smoothing annealed to 0 at 70 % of training, was measured here; the
    # option is gone: docs/tried.md)
}
CYCLES = ("wltp_c3", "udds", "hwfet", "nedc", "us06")
BOUND_TRAIN, BOUND_OTHER, SOC_TOL, MISS_SLACK = 1.03, 1.05, 0.02, 0.1


def _reference(vehicle: str, cycle: str, init_soc: float, cache_dir: Path) -> dict:
    """Rule and DP metrics from the CS start, cached on disk (DP takes ~1.5 s)."""
    from hev_rl.optimal import optimal
    from hev_rl.simulate import simulate

    path = cache_dir / f"{vehicle}__{cycle}__{init_soc:.4f}.json"
    if path.is_file():
        return json.loads(path.read_text())
    rule = simulate(vehicle, cycle, "rule", init_soc=init_soc)
    dp = optimal(vehicle, cycle, "dp", init_soc=init_soc)
    ref = {"rule_fuel": rule.soc_corrected_fuel_kwh, "rule_miss": rule.max_speed_miss_mps,
           "dp_fuel": dp.soc_corrected_fuel_kwh, "dp_miss": dp.max_speed_miss_mps}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(ref))
    tmp.replace(path)
    return ref


def run_one(variant: str, overrides: list[str], vehicle: str, seed: int, cycles: list[str],
            out: Path) -> dict:
    from hev_rl.config import compose
    from hev_rl.evaluate import evaluate_policy
    from hev_rl.simulate import resolve_cycle
    from hev_rl.train import train
    from hev_rl.transfer import open_run

    run_dir = out / variant / f"{vehicle}__s{seed}"
    if not (run_dir / "checkpoints" / "final.pt").is_file():
        if run_dir.exists():
            import shutil
            shutil.rmtree(run_dir)
        cfg = compose("train", ["experiment=cs", f"vehicle={vehicle}", f"seed={seed}",
                                f"run_dir={run_dir}", "train.progress=false", *overrides])
        start = time.perf_counter()
        train(cfg)
        wall_s = time.perf_counter() - start
    else:
        wall_s = float("nan")
    run = open_run(run_dir)
    agent = run.policy("final.pt")
    row = {"variant": variant, "vehicle": vehicle, "seed": seed, "wall_s": wall_s, "cells": {}}
    for k, name in enumerate(cycles):
        cyc = resolve_cycle(name)
        init_soc = run.init_soc(cyc)
        ref = _reference(vehicle, name, init_soc, out / "_reference")
        res = evaluate_policy(agent, run.vehicle, cyc, run.env_cfg, run.reward_cfg).result
        fuel = res.soc_corrected_fuel_kwh
        bound = BOUND_TRAIN if k == 0 else BOUND_OTHER
        ok = (fuel <= bound * ref["dp_fuel"] and fuel <= ref["rule_fuel"]
              and res.max_speed_miss_mps <= ref["rule_miss"] + MISS_SLACK
              and abs(res.final_soc - init_soc) <= SOC_TOL)
        row["cells"][name] = {"share": 100 * ref["dp_fuel"] / fuel, "dsoc": res.final_soc - init_soc,
                              "miss": res.max_speed_miss_mps, "rule_miss": ref["rule_miss"],
                              "ok": bool(ok)}
    return row


def format_row(row: dict) -> str:
    cells = " | ".join(
        f"{name} {c['share']:5.1f}% {c['dsoc']:+.3f} {c['miss']:.2f}{'' if c['ok'] else '*'}"
        for name, c in row["cells"].items())
    passed = sum(c["ok"] for c in row["cells"].values())
    return (f"{row['variant']:14s} {row['vehicle']:7s} s{row['seed']} {row['wall_s']:6.1f}s "
            f"{passed}/{len(row['cells'])} | {cells}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default="base")
    parser.add_argument("--vehicles", default="prius")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--cycles", default=",".join(CYCLES))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("/tmp/cs_variants"))
    parser.add_argument("--set", action="append", default=[],
                        help="extra variant NAME:override,override (repeatable)")
    parser.add_argument("--list", action="store_true")
    args = parser.parse_args(argv)
    variants = dict(VARIANTS)
    for spec in args.set:
        name, _, overrides = spec.partition(":")
        variants[name] = [o for o in overrides.split(",") if o]
    if args.list:
        for name, overrides in variants.items():
            print(f"{name}: {' '.join(overrides) or '(experiment=cs as it is)'}")
        return 0
    names = args.variants.split(",")
    unknown = [n for n in names if n not in variants]
    if unknown:
        print(f"error: unknown variant(s) {unknown}; allowed: {', '.join(variants)}",
              file=sys.stderr)
        return 2
    jobs = [(n, variants[n], v, int(s), args.cycles.split(","), args.out)
            for n in names for v in args.vehicles.split(",") for s in args.seeds.split(",")]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(run_one, *zip(*jobs, strict=True)):
            print(format_row(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
