"""Speed of one learner update, explicit gradients against autograd, side by side in one process.

    python scripts/bench_update.py [--experiment cs] [--repeats 7] [--updates 300]

DDPG.update with the networks' hand-written backward (hev_rl/agent/networks.py, the default)
and with torch's autograd on the same losses (DDPG(..., explicit_gradients=False), the
reference the explicit path is tested against). Both agents start from the same weights and
generator state and take the same batches, drawn here at the composed experiment's batch size
and observation width; the script checks that their weights end equal to the bit and prints
the time per update (best of --repeats, interleaved so that machine load hits both alike) and
the ratio. One core (train.torch_threads).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="cs",
                        help="conf/experiment/<name>.yaml, or default (the paper's set-up)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--updates", type=int, default=300)
    args = parser.parse_args()

    import torch
    from omegaconf import OmegaConf

    from hev_rl.agent.ddpg import DDPG
    from hev_rl.agent.replay import Batch
    from hev_rl.config import compose, vehicle_from_config
    from hev_rl.env import PowerSplitEnv
    from hev_rl.sim.cycle import cycle_from_config

    overrides = [] if args.experiment == "default" else [f"experiment={args.experiment}"]
    cfg = compose("train", overrides)
    torch.set_num_threads(int(cfg.train.torch_threads))
    env = PowerSplitEnv(vehicle_from_config(cfg.vehicle), cycle_from_config(cfg.cycle),
                        OmegaConf.to_container(cfg.env, resolve=True),
                        OmegaConf.to_container(cfg.reward, resolve=True))
    obs_dim, n = env.observation_space.shape[0], int(cfg.agent.batch_size)
    rng = np.random.default_rng(0)

    def batch() -> Batch:
        f32 = np.float32
        return Batch(rng.normal(size=(n, obs_dim)).astype(f32), rng.uniform(-1, 1, (n, 1)).astype(f32),
                     rng.normal(size=n).astype(f32), rng.normal(size=(n, obs_dim)).astype(f32),
                     (rng.random(n) < 0.01).astype(f32), rng.uniform(0.2, 1, n).astype(f32),
                     np.arange(n))

    batches = [batch() for _ in range(args.updates)]
    agents, rng_states = {}, {}
    for explicit in (True, False):
        torch.manual_seed(0)
        agents[explicit] = DDPG(obs_dim, 1, cfg.agent, explicit_gradients=explicit)
        rng_states[explicit] = torch.get_rng_state()
    times: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(args.repeats):
        for explicit, agent in agents.items():
            # each agent draws its dropout masks from its own continuation of the generator
            torch.set_rng_state(rng_states[explicit])
            start = time.perf_counter()
            for b in batches:
                agent.update(b)
            times[explicit].append((time.perf_counter() - start) / len(batches))
            rng_states[explicit] = torch.get_rng_state()
    same = all(torch.equal(getattr(agents[True], opt).flat, getattr(agents[False], opt).flat)
               for opt in ("actor_opt", "critic_opt"))
    explicit_ms, autograd_ms = min(times[True]) * 1e3, min(times[False]) * 1e3
    print(f"experiment={args.experiment} (obs {obs_dim}, batch {n}, gamma {cfg.agent.gamma}, "
          f"input dropout {cfg.agent.critic_dropout_input}, prior {cfg.agent.action_prior_weight}):"
          f" explicit {explicit_ms:.3f} ms/update, autograd {autograd_ms:.3f} ms/update, "
          f"ratio {explicit_ms / autograd_ms:.2f}; weights after "
          f"{args.repeats * args.updates} updates equal to the bit: {same}")


if __name__ == "__main__":
    main()
