"""What the training benchmarks share (scripts/bench_cs.py, scripts/bench_trips.py): one timed
training of an experiment preset per (vehicle, seed) in its own process, and the same row read
back from a run trained by an earlier call; a pool of worker processes that end with the
benchmark."""

from __future__ import annotations

import os
import shutil
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd


def worker_pool(jobs: int, mp_context=None) -> ProcessPoolExecutor:
    """A ProcessPoolExecutor whose workers end when the benchmark does, however it ends. A
    benchmark stopped by a signal it does not handle (`kill`, `pkill -f`, a CI timeout) takes
    no worker with it: each runs the cell it holds to its end. Measured: two compare_peers
    workers left so ran 14 and 11 min of CPU beside the next grid and doubled its first seed's
    training times. Here each worker asks the kernel for SIGKILL when its parent dies (Linux's
    PR_SET_PDEATHSIG; elsewhere nothing changes). Not SIGTERM: a training notes SIGTERM and
    stops after its step, and the worker then went on to the cells already queued for it (two
    bench_cs trainings ran on for minutes). Nothing is half-written: every file is written to a
    temporary one and renamed, and a run left without its final checkpoint is trained again."""
    return ProcessPoolExecutor(jobs, mp_context=mp_context, initializer=_end_with_parent,
                               initargs=(os.getpid(),))


def _end_with_parent(parent_pid: int) -> None:
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    pr_set_pdeathsig = 1  # <linux/prctl.h>
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL))
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)


def run_dir_of(out: Path, vehicle: str, seed: int) -> Path:
    return out / "runs" / f"{vehicle}_s{seed}"


def _row(vehicle: str, seed: int, run_dir: Path, wall_s: float, cpu_s: float) -> dict:
    from hev_rl import runs

    last = pd.read_csv(run_dir / "metrics.csv").iloc[-1]
    # the episode final.pt holds: train.keep_best's choice, else the last
    kept = (runs.read_record(run_dir) or {}).get("kept_episode", int(last.episode))
    return {"vehicle": vehicle, "seed": seed, "run_dir": str(run_dir), "wall_s": wall_s,
            "cpu_s": cpu_s, "env_steps": int(last.env_steps), "updates": int(last.updates),
            "env_steps_per_s": last.env_steps / wall_s, "updates_per_s": last.updates / wall_s,
            "kept_episode": int(kept)}


def preset(experiment: str) -> list[str]:
    """The override that selects conf/experiment/<experiment>.yaml; none for "default" (the
    paper's set-up, which has no preset)."""
    return [] if experiment == "default" else [f"experiment={experiment}"]


def train_timed(experiment: str, vehicle: str, seed: int, out: Path,
                overrides: list[str], eval_last_only: bool = False) -> dict:
    """`hev-rl train experiment=... vehicle=... seed=...` into out/runs/<vehicle>_s<seed>, with
    its wall time and this process's CPU time: what the training costs on one core, whatever
    else the machine runs meanwhile (wall time on a shared machine is not). `eval_last_only`:
    the learning curve evaluated after the last episode only (train.eval_every_episodes = the
    episode count), for a benchmark that scores the final policy itself: the training is the
    same to the bit, 0.85 x the CPU on experiment=cs_real (scripts/bench_eval_cost.py). Not
    where the preset keeps its best episode (train.keep_best), which needs every evaluation."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.config import compose
    from hev_rl.train import train

    run_dir = run_dir_of(out, vehicle, seed)
    if (run_dir / "checkpoints" / "final.pt").is_file():
        # finished by an earlier call with the same --out (one cut short, or run with other
        # --jobs): scored as it is, its CPU time unknown here
        print(f"{run_dir}: trained by an earlier call, reused", flush=True)
        return trained_earlier(vehicle, seed, out)
    if run_dir.is_dir():
        # A run an earlier call was cut short in: it has no final checkpoint to score, and its
        # episodes would resume on another call's RNG stream; train it again from the start.
        print(f"{run_dir}: unfinished (no final checkpoint), trained again", flush=True)
        shutil.rmtree(run_dir)
    cfg = compose("train", [*preset(experiment), f"vehicle={vehicle}", f"seed={seed}",
                            "train.progress=false", f"run_dir={run_dir}", *overrides])
    if eval_last_only and not cfg.train.keep_best:  # keep_best chooses on every evaluation
        cfg.train.eval_every_episodes = int(cfg.train.episodes)
    began, began_cpu = time.perf_counter(), time.process_time()
    train(cfg)
    return _row(vehicle, seed, run_dir, time.perf_counter() - began,
                time.process_time() - began_cpu)


def kept_references(refs_path: Path, done: pd.DataFrame, references: list) -> pd.DataFrame:
    """The earlier calls' references (`done`) with those of the `references` futures, refs_path
    rewritten (whole or not at all) as each future ends: a benchmark cut short keeps every
    vehicle it finished, and a later call with the same --out computes only the others. Row order
    is the order of completion; every table is keyed by (vehicle, cycle, strategy)."""
    from concurrent.futures import as_completed

    from hev_rl import runs

    refs = done
    for future in as_completed(references):
        refs = pd.concat([refs, pd.DataFrame(future.result())], ignore_index=True)
        runs.write_atomic(refs_path, refs.to_csv(index=False))
    return refs


def trained_earlier(vehicle: str, seed: int, out: Path) -> dict:
    """The same row for a run trained by an earlier call (--evaluate-only): its wall time as the
    run recorded it, no CPU time."""
    run_dir = run_dir_of(out, vehicle, seed)
    if not (run_dir / "checkpoints" / "final.pt").is_file():
        raise SystemExit(f"error: {run_dir} has no final checkpoint: train it first")
    wall_s = float(pd.read_csv(run_dir / "metrics.csv").iloc[-1].wall_s)
    return _row(vehicle, seed, run_dir, wall_s, float("nan"))


def evaluate_final(train_row: dict, cycles: list[str], metrics,
                   checkpoint: str = "final.pt") -> list[dict]:
    """The run's final actor (or another of its `checkpoint`s), deterministically on each cycle
    from the run's own start: one row per cycle, `metrics(result)` giving its figures."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from hev_rl.controllers.policy import evaluate_policy
    from hev_rl.resolve import resolve_cycle
    from hev_rl.transfer import open_run

    run = open_run(Path(train_row["run_dir"]))
    policy = run.policy(checkpoint)
    rows = []
    for name in cycles:
        res = evaluate_policy(policy, run.setup.on(resolve_cycle(name))).result
        rows.append({"vehicle": train_row["vehicle"], "seed": train_row["seed"], "cycle": name,
                     "strategy": "rl", **metrics(res)})
    return rows
