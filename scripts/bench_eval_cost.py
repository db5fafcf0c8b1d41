"""What the per-episode evaluation costs a training, and that leaving it out changes nothing else:
one preset trained twice side by side (one process per core, the same seed), evaluated after
every episode (the default) and after the last one only (`train.eval_every_episodes` = the
episode count, as scripts/bench_real.py trains).

    python scripts/bench_eval_cost.py [--experiment cs_real] [--vehicle prius] [--seed 0]
                                      [--out outputs/bench/eval_cost] [override ...]

Prints each training's CPU and wall time and their ratio, and whether the two final
checkpoints hold the same state to the bit (weights, optimiser moments, replay, generators: the
evaluation forks the torch generator and runs on its own episode batch, so it must move
nothing; tests/test_train_loop.py checks the same on a minute-long cycle). Exits non-zero if
they differ.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def _same_weights(a: dict, b: dict) -> list[str]:
    """The keys of two nested state dicts whose tensors are not equal to the bit."""
    import torch

    differ = []
    for key in a:
        if isinstance(a[key], dict):
            differ += [f"{key}.{k}" for k in _same_weights(a[key], b[key])]
        elif isinstance(a[key], torch.Tensor):
            if not torch.equal(a[key], b[key]):
                differ.append(key)
        elif isinstance(a[key], list | tuple):
            for i, (x, y) in enumerate(zip(a[key], b[key], strict=True)):
                if isinstance(x, torch.Tensor) and not torch.equal(x, y):
                    differ.append(f"{key}[{i}]")
        elif a[key] != b[key]:
            differ.append(key)
    return differ


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="cs_real")
    parser.add_argument("--vehicle", default="prius")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="outputs/bench/eval_cost")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    from _bench import train_timed, worker_pool

    from hev_rl.checkpoint import load_checkpoint
    from hev_rl.config import compose

    out = Path(args.out)
    episodes = int(compose("train", [f"experiment={args.experiment}", *args.overrides])
                   .train.episodes)
    variants = {"every episode": [], "last only": [f"train.eval_every_episodes={episodes}"]}
    for name in variants:
        shutil.rmtree(out / name.replace(" ", "_"), ignore_errors=True)
    with worker_pool(2) as pool:
        futures = {name: pool.submit(train_timed, args.experiment, args.vehicle, args.seed,
                                     out / name.replace(" ", "_"), [*args.overrides, *extra])
                   for name, extra in variants.items()}
        rows = {name: f.result() for name, f in futures.items()}
    for name, row in rows.items():
        print(f"{args.experiment} {args.vehicle} s{args.seed}, {episodes} episodes, evaluated "
              f"{name}: {row['cpu_s']:.1f} s of CPU, {row['wall_s']:.1f} s wall")
    full, last = rows["every episode"], rows["last only"]
    print(f"last only / every episode: CPU {last['cpu_s'] / full['cpu_s']:.3f}, wall "
          f"{last['wall_s'] / full['wall_s']:.3f}")
    states = [load_checkpoint(Path(r["run_dir"]) / "checkpoints" / "final.pt")
              for r in (full, last)]
    # everything the training carries on with; not the config (its eval_every_episodes
    # differs by design) nor the loop's wall clock
    kept = [k for k in states[0] if k not in ("config", "loop", "format", "version")]
    differ = _same_weights({k: states[0][k] for k in kept}, {k: states[1][k] for k in kept})
    print(f"final checkpoint ({', '.join(kept)}): "
          + ("equal to the bit" if not differ else "DIFFERS in " + ", ".join(differ)))
    if differ:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
