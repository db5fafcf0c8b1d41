"""The agent's settings (conf/agent/ddpg.yaml), one documented field each, checked once
(`DDPGSettings.from_config`): the networks, the learner, exploration and replay. The agent, the
replay buffer and the noise are built from them (`make_buffer`, `make_noise`); gamma is the
agent's alone (the buffer stores each transition's discount as the agent's n-step returns give
it)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError

ALGORITHMS = ("ddpg", "sac")
REPLAY_TYPES = ("prioritized", "uniform")
NOISE_TYPES = ("gaussian", "ou")


def _positive(name: str, value: Any, integer: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    if not ok or (integer and int(value) != value):
        kind = "a positive integer" if integer else "a number > 0"
        raise HevRlError(f"{name}={value!r}: must be {kind}")


def _in_range(name: str, value: Any, low: float, high: float, what: str) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and low <= value <= high
    if not ok:
        raise HevRlError(f"{name}={value!r}: must be {what}")


@dataclass(frozen=True)
class NoiseSettings:
    type: str           # gaussian | ou (Ornstein-Uhlenbeck)
    sigma: float        # the noise's standard deviation, in u
    ou_theta: float     # OU's mean reversion per step
    epsilon: float      # probability of a uniform random action instead of actor + noise


@dataclass(frozen=True)
class ReplaySettings:
    type: str           # prioritized | uniform
    alpha: float        # priority exponent
    beta0: float        # importance-weight exponent at the start, annealed to 1
    eps: float          # added to |TD error|


@dataclass(frozen=True)
class SACSettings:
    """conf/agent/sac.yaml's `sac` block: the stochastic actor and its entropy coefficient."""
    init_alpha: float    # entropy coefficient at the start, in reward units
    autotune: bool       # alpha tuned toward target_entropy (false: fixed at init_alpha)
    alpha_lr: float
    target_entropy: float  # per action dimension, nats
    log_std_min: float
    log_std_max: float


@dataclass(frozen=True)
class DDPGSettings:
    """conf/agent/ddpg.yaml, checked (its comments say why each default)."""

    actor_hidden: tuple[int, ...]      # actor layer widths
    critic_hidden: tuple[int, ...]     # critic layer widths
    critic_dropout: float              # dropout rate of the MC-dropout critic
    critic_dropout_input: bool         # also dropout on the critic's inputs (the paper)
    target_dropout: bool               # the target critic with MC dropout on
    twin_critics: bool                 # TD3's clipped double Q
    switch_action: float | None        # an action the critic may take instead of the actor's
    flush_subnormals: bool             # subnormal floats flushed to zero in the update
    mc_samples: int                    # critic passes for the MC-dropout mean and spread
    gamma: float                       # discount per step
    n_step: int                        # steps per return in the critic's target
    tau: float                         # Polyak averaging of the target networks
    actor_lr: float
    critic_lr: float
    batch_size: int
    buffer_size: int
    learning_starts: int               # steps of uniform random actions before learning
    updates_per_step: int
    reward_scale: float                # the critic learns scaled rewards
    grad_clip: float | None            # max gradient norm, or None
    action_prior_weight: float         # weight of the actor's pull toward action_prior
    action_prior: float
    noise: NoiseSettings
    replay: ReplaySettings
    # ddpg | sac (conf/agent/sac.yaml); a run saved before the choice existed is DDPG.
    algorithm: str = "ddpg"
    sac: SACSettings | None = None

    @classmethod
    def from_config(cls, a: Mapping[str, Any]) -> DDPGSettings:
        """The agent group's values checked, each error naming agent.<key>."""
        for key in ("actor_hidden", "critic_hidden"):
            sizes = list(a[key])
            if not sizes or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1
                                    for n in sizes):
                raise HevRlError(f"agent.{key}={sizes!r}: must be a non-empty list of layer "
                                 "widths >= 1, e.g. [100,100]")
        if a["grad_clip"] is not None:
            _positive("agent.grad_clip", a["grad_clip"])
        for key in ("batch_size", "buffer_size", "updates_per_step", "mc_samples", "n_step"):
            _positive(f"agent.{key}", a[key], integer=True)
        for key in ("actor_lr", "critic_lr", "reward_scale"):
            _positive(f"agent.{key}", a[key])
        if a["mc_samples"] < 2:
            raise HevRlError(f"agent.mc_samples={a['mc_samples']}: must be an integer >= 2 (the "
                             "MC-dropout spread is a standard deviation over these passes)")
        _in_range("agent.action_prior_weight", a["action_prior_weight"], 0, float("inf"),
                  "a number >= 0 (0 = off)")
        _in_range("agent.action_prior", a["action_prior"], -1, 1, "an action in [-1, 1]")
        noise, replay = a["noise"], a["replay"]
        _in_range("agent.noise.ou_theta", noise["ou_theta"], 0, float("inf"), "a number >= 0")
        if not (isinstance(a["learning_starts"], int) and a["learning_starts"] >= 0):
            raise HevRlError(f"agent.learning_starts={a['learning_starts']!r}: must be an "
                             "integer >= 0")
        if not 0 <= a["gamma"] <= 1:
            # 0 is a one-step (bandit) critic: right when the reward already prices the future
            # (the equivalent-fuel reward's battery term).
            raise HevRlError(f"agent.gamma={a['gamma']}: must be in [0, 1]")
        if not 0 < a["tau"] <= 1:
            raise HevRlError(f"agent.tau={a['tau']}: must be in (0, 1]")
        if not 0 <= a["critic_dropout"] < 1:
            raise HevRlError(f"agent.critic_dropout={a['critic_dropout']}: must be in [0, 1)")
        if noise["sigma"] < 0:
            raise HevRlError(f"agent.noise.sigma={noise['sigma']}: must be >= 0")
        if not 0 <= noise["epsilon"] <= 1:
            raise HevRlError(f"agent.noise.epsilon={noise['epsilon']}: must be in [0, 1]")
        if noise["type"] not in NOISE_TYPES:
            raise HevRlError(f"agent.noise.type={noise['type']!r}: allowed "
                             f"{', '.join(NOISE_TYPES)}")
        switch = a.get("switch_action")
        if switch is not None and not (isinstance(switch, (int, float))
                                       and not isinstance(switch, bool) and -1 <= switch <= 1):
            raise HevRlError(f"agent.switch_action={switch!r}: must be null (off) or an action "
                             "in [-1, 1] (-1: engine off)")
        algorithm = a.get("algorithm", "ddpg")
        if algorithm not in ALGORITHMS:
            raise HevRlError(f"agent.algorithm={algorithm!r}: allowed {', '.join(ALGORITHMS)} "
                             "(agent=ddpg or agent=sac)")
        sac = _sac_settings(a) if algorithm == "sac" else None
        if sac is not None and switch is not None:
            raise HevRlError("agent.switch_action is DDPG's: with agent=sac set it to null")
        if replay["type"] not in REPLAY_TYPES:
            raise HevRlError(f"agent.replay.type={replay['type']!r}: allowed "
                             f"{', '.join(REPLAY_TYPES)}")
        if replay["type"] == "prioritized":
            if replay["alpha"] < 0 or not 0 <= replay["beta0"] <= 1 or replay["eps"] <= 0:
                raise HevRlError("agent.replay: need alpha >= 0, 0 <= beta0 <= 1, eps > 0")
        return cls(
            tuple(a["actor_hidden"]), tuple(a["critic_hidden"]), float(a["critic_dropout"]),
            bool(a["critic_dropout_input"]), bool(a["target_dropout"]), bool(a["twin_critics"]),
            None if switch is None else float(switch), bool(a.get("flush_subnormals", True)),
            int(a["mc_samples"]), float(a["gamma"]), int(a["n_step"]), float(a["tau"]),
            float(a["actor_lr"]), float(a["critic_lr"]), int(a["batch_size"]),
            int(a["buffer_size"]), int(a["learning_starts"]), int(a["updates_per_step"]),
            float(a["reward_scale"]), float(a["grad_clip"]) if a["grad_clip"] else None,
            float(a["action_prior_weight"]), float(a["action_prior"]),
            NoiseSettings(noise["type"], float(noise["sigma"]), float(noise["ou_theta"]),
                          float(noise["epsilon"])),
            ReplaySettings(replay["type"], float(replay["alpha"]), float(replay["beta0"]),
                           float(replay["eps"])), algorithm, sac)


def _sac_settings(a: Mapping[str, Any]) -> SACSettings:
    if "sac" not in a:
        raise HevRlError("agent.algorithm=sac needs an agent.sac block: compose agent=sac "
                         "(conf/agent/sac.yaml)")
    s = a["sac"]
    _positive("agent.sac.init_alpha", s["init_alpha"])
    _positive("agent.sac.alpha_lr", s["alpha_lr"])
    _in_range("agent.sac.target_entropy", s["target_entropy"], -float("inf"), float("inf"),
              "a number (nats per action dimension)")
    if not s["log_std_min"] < s["log_std_max"]:
        raise HevRlError(f"agent.sac: log_std_min={s['log_std_min']} must be below "
                         f"log_std_max={s['log_std_max']}")
    return SACSettings(float(s["init_alpha"]), bool(s["autotune"]), float(s["alpha_lr"]),
                       float(s["target_entropy"]), float(s["log_std_min"]),
                       float(s["log_std_max"]))


def make_buffer(settings: DDPGSettings, obs_dim: int, act_dim: int,
                seed: np.random.SeedSequence):
    from hev_rl.agent.replay import PrioritizedReplayBuffer, ReplayBuffer

    replay = settings.replay
    if replay.type == "uniform":
        return ReplayBuffer(settings.buffer_size, obs_dim, act_dim, seed)
    return PrioritizedReplayBuffer(settings.buffer_size, obs_dim, act_dim, seed, replay.alpha,
                                   replay.beta0, replay.eps)


def make_noise(settings: DDPGSettings, act_dim: int, rng: np.random.Generator):
    from hev_rl.agent.noise import GaussianNoise, OrnsteinUhlenbeckNoise

    noise = settings.noise
    if noise.type == "gaussian":
        return GaussianNoise(noise.sigma, act_dim, rng)
    return OrnsteinUhlenbeckNoise(noise.sigma, noise.ou_theta, act_dim, rng)
