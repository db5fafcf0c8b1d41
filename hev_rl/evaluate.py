"""Deterministic evaluation of a policy: no exploration noise, critic dropout off, one pass."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hev_rl.agent.ddpg import DDPG
from hev_rl.env import PowerSplitEnv
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.run import Result, result_from_traces
from hev_rl.sim.vehicle import Vehicle

# The MC-dropout passes at evaluation draw from their own generator, so evaluating never moves
# the training RNG (a run with evaluations trains exactly as one without).
_MC_SEED = 12345


@dataclass
class Evaluation:
    result: Result
    episode_return: float
    q_mean: float   # mean over the episode of the MC-dropout mean of Q(s, pi(s))
    q_std: float    # mean over the episode of its spread


def evaluate_policy(agent: DDPG, veh: Vehicle, cyc: Cycle, env_cfg: Mapping[str, Any],
                    reward_cfg: Mapping[str, Any], label: str = "rl") -> Evaluation:
    env = PowerSplitEnv(veh, cyc, env_cfg, reward_cfg)
    obs, _ = env.reset(seed=0)
    observations, actions = [], []
    episode_return = 0.0
    done = False
    while not done:
        u = agent.act(obs)[0]
        observations.append(obs)
        actions.append(u)
        obs, reward, terminated, truncated, _ = env.step(u)
        episode_return += reward
        done = terminated or truncated
    with torch.random.fork_rng():
        torch.manual_seed(_MC_SEED)
        q_mean, q_std = agent.q_estimate(np.asarray(observations), np.asarray(actions))
    result = result_from_traces(veh, cyc, label, env.traces[None].copy())
    return Evaluation(result, float(episode_return), float(q_mean.mean()), float(q_std.mean()))
