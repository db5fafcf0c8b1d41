"""The agent a config names (agent.algorithm, conf/agent/): DDPG or SAC, one interface (act,
explore, update, n_step_returns, q_estimate, state_dict), built here for the training loop,
transfer and the policy controller."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hev_rl.agent.ddpg import DDPG
from hev_rl.agent.sac import SAC
from hev_rl.agent.settings import DDPGSettings

Agent = DDPG | SAC


def make_agent(obs_dim: int, act_dim: int, settings: DDPGSettings | Mapping[str, Any]) -> Agent:
    """The agent the settings name, on the same networks' sizes, replay and n-step returns."""
    cfg = settings if isinstance(settings, DDPGSettings) else DDPGSettings.from_config(settings)
    return (SAC if cfg.algorithm == "sac" else DDPG)(obs_dim, act_dim, cfg)
