"""A trained agent's policy as a controller: deterministic (no exploration noise, the critic's
dropout off), one pass over the cycle; `evaluate` also gives the episode's return and the
critic's MC-dropout estimate of Q along the trajectory."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hev_rl.agent.factory import Agent
from hev_rl.controllers.base import EpisodeController
from hev_rl.powersplit.episodes import EpisodeBatch
from hev_rl.powersplit.setup import Setup
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.drive import Result, result_from_traces

# The MC-dropout passes at evaluation draw from their own generator, so evaluating never moves
# the training RNG (a run with evaluations trains exactly as one without).
_MC_SEED = 12345


@dataclass
class Evaluation:
    result: Result
    episode_return: float
    q_mean: float   # mean over the episode of the MC-dropout mean of Q(s, pi(s))
    q_std: float    # mean over the episode of its spread


class PolicyController(EpisodeController):
    """The agent's deterministic action from each step's observation, in the environment it was
    trained in (`setup`: its action map, shield and policy form, direct or aecms_residual)."""

    def __init__(self, agent: Agent, setup: Setup, name: str = "rl"):
        super().__init__(setup)
        self.agent, self.name = agent, name

    def act(self, episodes: EpisodeBatch) -> np.ndarray:
        return self.agent.act(episodes.observe(0))[0]

    def evaluate(self, cyc: Cycle) -> Evaluation:
        """The run on `cyc` from the environment's start, its return and the critic's view."""
        episodes = self.episodes(cyc)
        observations, actions = [], []
        episode_return = 0.0
        for _ in range(1, len(cyc)):
            obs = episodes.observe(0)
            u = self.agent.act(obs)[0]
            observations.append(obs)
            actions.append(u)
            episode_return += float(episodes.step(np.asarray(u, dtype=np.float64))[0][0])
        with torch.random.fork_rng():
            torch.manual_seed(_MC_SEED)
            q_mean, q_std = self.agent.q_estimate(np.asarray(observations), np.asarray(actions))
        result = result_from_traces(self.setup.vehicle, cyc, self.name,
                                    episodes.traces[0][None].copy())
        return Evaluation(result, float(episode_return), float(q_mean.mean()),
                          float(q_std.mean()))


def evaluate_policy(agent: Agent, setup: Setup, cyc: Cycle | None = None,
                    label: str = "rl") -> Evaluation:
    """`PolicyController(agent, setup, label).evaluate(cyc)` (default: the setup's cycle)."""
    return PolicyController(agent, setup, label).evaluate(cyc or setup.cycle)
