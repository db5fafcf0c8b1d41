"""Reproduce the paper's experiments: train on WLTP-C3 for the five vehicles, transfer-test on
UDDS, HWFET, NEDC and US06, and write Table II beside the paper's numbers.

    python scripts/reproduce_paper.py [--out outputs/paper] [--jobs 2] [override ...]

Writes into --out: table2.csv (long format: vehicle, cycle, strategy, energies, end SOC, speed
miss, SOC-corrected fuel, RL's share of the DP optimum), table2.md (the paper's layout, ours
beside theirs, and a detail table), cycles.png (the five cycles), transfer_<vehicle>.png (the
paper's transfer figure: episode-1 and final policy, cumulative energy RL vs rule-based and DP,
speed difference), runs/<vehicle>/ (the training runs; not committed), timing.txt.
Trainings run `--jobs` at a time (each uses one core).
"""

from __future__ import annotations

import argparse
import multiprocessing
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd


def train_one(vehicle: str, run_dir: str, overrides: list[str]) -> float:
    from hev_rl.config import compose
    from hev_rl.train import train

    began = time.perf_counter()
    shutil.rmtree(run_dir, ignore_errors=True)
    train(compose("train", [f"vehicle={vehicle}", "train.progress=false", f"run_dir={run_dir}",
                            *overrides]))
    return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/paper")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every training")
    args = parser.parse_args()

    from hev_rl import runs
    from hev_rl.config import PAPER_TRANSFER_CYCLES
    from hev_rl.paper import VEHICLES, plot_cycles, table2_markdown
    from hev_rl.transfer import transfer

    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    began = time.perf_counter()
    # spawn, not fork: a child forked from a parent that has loaded torch and numba trained
    # 4-5x slower here (its first run: 260 s against 55 s).
    with ProcessPoolExecutor(max_workers=args.jobs,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {v: pool.submit(train_one, v, str(out / "runs" / v), args.overrides)
                   for v in VEHICLES}
        train_s = {v: f.result() for v, f in futures.items()}
    trained_s = time.perf_counter() - began
    print("trained: " + ", ".join(f"{v} {s:.0f} s" for v, s in train_s.items()), flush=True)

    frames = []
    for vehicle in VEHICLES:
        run_dir = out / "runs" / vehicle
        frame, _ = transfer(run_dir, PAPER_TRANSFER_CYCLES, optimal=True)
        frames.append(frame.assign(vehicle=vehicle))
        shutil.copyfile(run_dir / "transfer.png", out / f"transfer_{vehicle}.png")
        print(f"transfer {vehicle}: done", flush=True)
    table = pd.concat(frames, ignore_index=True)
    table = table[["vehicle", *[c for c in table.columns if c != "vehicle"]]]
    runs.write_frame(out / "table2.csv", table)
    markdown = table2_markdown(table)
    runs.write_atomic(out / "table2.md", markdown)
    runs.save_figure(plot_cycles(), out / "cycles.png")
    total_s = time.perf_counter() - began
    timing = (f"full reproduction: {total_s:.0f} s ({total_s / 60:.1f} min) on this machine; "
              f"trainings {trained_s:.0f} s ({args.jobs} at a time: "
              + ", ".join(f"{v} {s:.0f} s" for v, s in train_s.items())
              + f"); transfer tests with DP and ECMS {total_s - trained_s:.0f} s\n")
    runs.write_atomic(out / "timing.txt", timing)
    print(markdown)
    print(timing)


if __name__ == "__main__":
    main()
