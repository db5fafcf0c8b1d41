"""The learner with subnormals flushed to zero (agent.flush_subnormals, the default) against IEEE
arithmetic, side by side: training time and whether the weights differ.

    python scripts/bench_subnormals.py [--experiment cs|trip|default] [--vehicle prius]
                                       [--seeds 0,1,2] [override ...]

Per seed, the two trainings (`hev-rl train experiment=E vehicle=V seed=S` with
agent.flush_subnormals=true and =false) run at the same time, one process on each of the two
cores, so that whatever else loads the machine loads both alike; run it with nothing else
running. Prints per seed each one's wall and CPU time, the ratio flushed / IEEE, whether the
final actor's and critic's weights are equal to the bit, and how many of the IEEE run's Adam
first moments ended subnormal (what the flush makes 0; hev_rl/agent/subnormals.py says why they
are slow), and for the critic's alone the time of Adam's first op over them, IEEE and flushed.
The last line: the median ratio over the seeds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from _bench import preset, train_timed

FLOAT32_LEAST_NORMAL = float(np.finfo(np.float32).tiny)


def _final_state(run_dir: str) -> dict:
    from hev_rl.checkpoint import load_checkpoint

    return load_checkpoint(Path(run_dir) / "checkpoints" / "final.pt")["agent"]


def _same_weights(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[net][key].numpy(), b[net][key].numpy())
               for net in ("actor", "critic") for key in a[net])


def _first_moments(state: dict, optimisers: tuple[str, ...]):
    """The optimisers' Adam first moments in a checkpoint's agent state, as one flat tensor."""
    import torch

    return torch.cat([m.reshape(-1) for opt in optimisers for m in state[opt]["exp_avg"]])


def _subnormals(moments) -> int:
    size = moments.abs()
    return int(((size > 0) & (size < FLOAT32_LEAST_NORMAL)).sum())


def _lerp_us(moments, flush: bool, repeats: int = 200) -> float:
    """The best time of Adam's first op on `moments` (exp_avg.lerp_(grad, 1 - beta1), a zero
    gradient) in microseconds, the clone's time taken off."""
    import timeit

    import torch

    from hev_rl.agent.subnormals import flushed_subnormals

    torch.set_num_threads(1)
    zero = torch.zeros_like(moments)
    with flushed_subnormals(flush):
        best = min(timeit.repeat(lambda: moments.clone().lerp_(zero, 0.1), number=repeats,
                                 repeat=5)) / repeats
        best_clone = min(timeit.repeat(lambda: moments.clone(), number=repeats,
                                       repeat=5)) / repeats
    return 1e6 * (best - best_clone)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="cs",
                        help="conf/experiment/<name>.yaml, or default (the paper's set-up)")
    parser.add_argument("--vehicle", default="prius")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    from hev_rl.config import compose
    from hev_rl.errors import HevRlError

    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        raise SystemExit(f"error: --seeds {args.seeds}: integers separated by commas, e.g. "
                         "0,1,2") from None
    try:
        # a bad experiment, vehicle or override fails here, before any training starts
        compose("train", [*preset(args.experiment), f"vehicle={args.vehicle}", *args.overrides])
    except HevRlError as exc:
        raise SystemExit(f"error: {exc}") from None
    ratios = []
    with tempfile.TemporaryDirectory() as scratch, ProcessPoolExecutor(max_workers=2) as pool:
        for seed in seeds:
            futures = {flush: pool.submit(train_timed, args.experiment, args.vehicle, seed,
                                          Path(scratch) / f"flush_{flush}",
                                          [f"agent.flush_subnormals={flush}", *args.overrides])
                       for flush in ("true", "false")}
            rows = {flush: f.result() for flush, f in futures.items()}
            states = {flush: _final_state(row["run_dir"]) for flush, row in rows.items()}
            ieee = states["false"]
            every = _first_moments(ieee, ("actor_opt", "critic_opt"))
            subnormal, moments = _subnormals(every), every.numel()
            ratio = rows["true"]["wall_s"] / rows["false"]["wall_s"]
            ratios.append(ratio)
            print(f"{args.experiment} {args.vehicle} s{seed}: flushed"
                  f" {rows['true']['wall_s']:.1f} s"
                  f" (CPU {rows['true']['cpu_s']:.1f}), IEEE {rows['false']['wall_s']:.1f} s"
                  f" (CPU {rows['false']['cpu_s']:.1f}), ratio {ratio:.3f}; final weights equal"
                  f" to the bit: {_same_weights(states['true'], states['false'])}; IEEE run's"
                  f" subnormal first moments: {subnormal} of {moments}", flush=True)
            critic = _first_moments(ieee, ("critic_opt",))
            critic_sub, critic_all = _subnormals(critic), critic.numel()
            ieee_us, flushed_us = _lerp_us(critic, flush=False), _lerp_us(critic, flush=True)
            print(f"  the IEEE run's critic: {critic_sub} of {critic_all} first moments"
                  f" subnormal; Adam's lerp_ over them {ieee_us:.1f} us, {flushed_us:.1f} us"
                  " flushed (best of 5 x 200, less the clone's time)", flush=True)
    print(f"median wall-time ratio flushed / IEEE over seeds {args.seeds}: "
          f"{statistics.median(ratios):.3f}")


if __name__ == "__main__":
    sys.exit(main())
