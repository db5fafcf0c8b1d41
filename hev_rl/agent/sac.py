"""Soft actor-critic (Haarnoja et al., 2018, with the entropy coefficient tuned to a target
entropy, "Soft Actor-Critic Algorithms and Applications") on this package's critics, replay and
n-step returns. `agent=sac` (conf/agent/sac.yaml); the interface is DDPG's (hev_rl/agent/ddpg.py).

Why it is here: with env.policy=aecms_engine the action biases a jump, the engine on or off. A
deterministic actor climbs Q's slope at its own action, which is flat on either side of the
switch; a stochastic one climbs Q averaged over its own spread of actions, in which the jump is
a slope. Stable-Baselines3's SAC was the one learner above A-ECMS on that policy (docs/peers.md).

What is the same as DDPG here: the critics (MC dropout while they fit, the mean estimate when
the actor climbs them), prioritized replay with importance weights, n-step returns (the
entropy bonus enters at the bootstrap step only), reward_scale, Polyak targets, the action
prior (on the mean action, tanh(mean)). What differs:
  - the actor is a tanh-squashed Gaussian (networks.GaussianActor); training acts with a draw
    from it (numpy, from the loop's exploration generator), evaluation with tanh(mean);
  - the TD target is min over the twin target critics of Q'(s', u') - alpha log pi(u'|s'),
    u' drawn from the current actor (SAC keeps no actor target);
  - the actor minimises alpha log pi(u|s) - min_i Q_i(s, u) over reparameterised draws;
  - alpha is tuned by gradient steps on -log(alpha) (log pi + target_entropy), or fixed.
alpha is in reward units (agent.sac.init_alpha); the critics learn reward x reward_scale, so
their entropy coefficient is alpha x reward_scale.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from hev_rl.agent.adam import Adam, flatten_parameters_
from hev_rl.agent.ddpg import (
    batch_tensors,
    clip_norm_,
    polyak_update,
    q_in_reward_units,
    weighted_critic_loss,
)
from hev_rl.agent.networks import Critic, GaussianActor
from hev_rl.agent.nstep import NStepReturns
from hev_rl.agent.replay import Batch
from hev_rl.agent.settings import DDPGSettings
from hev_rl.agent.subnormals import flushed_subnormals


class SAC:
    def __init__(self, obs_dim: int, act_dim: int, settings: DDPGSettings | Mapping[str, Any]):
        """`settings`: conf/agent/sac.yaml's, checked (`DDPGSettings`; a config mapping is
        checked here)."""
        cfg = settings if isinstance(settings, DDPGSettings) else DDPGSettings.from_config(settings)
        if cfg.sac is None:
            raise ValueError("SAC needs agent.algorithm=sac settings (compose agent=sac)")
        sac = cfg.sac
        self.settings = cfg
        self.gamma = float(cfg.gamma)
        self.n_step = int(cfg.n_step)
        self.tau = float(cfg.tau)
        self.reward_scale = float(cfg.reward_scale)
        self.grad_clip = float(cfg.grad_clip) if cfg.grad_clip else None
        self.mc_samples = int(cfg.mc_samples)
        self.action_prior_weight = float(cfg.action_prior_weight)
        self.action_prior = float(cfg.action_prior)
        self.target_dropout = bool(cfg.target_dropout)
        self.act_dim = int(act_dim)
        self.actor = GaussianActor(obs_dim, act_dim, list(cfg.actor_hidden), sac.log_std_min,
                                   sac.log_std_max)

        def critic() -> Critic:
            return Critic(obs_dim, act_dim, list(cfg.critic_hidden), float(cfg.critic_dropout),
                          bool(cfg.critic_dropout_input))

        self.critics = [critic() for _ in range(2 if cfg.twin_critics else 1)]
        self.critic = self.critics[0]
        self.critic_targets = [copy.deepcopy(c) for c in self.critics]
        for target in self.critic_targets:
            target.set_dropout(self.target_dropout)
            target.requires_grad_(False)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = [p for c in self.critics for p in c.parameters()]
        self.actor_opt = Adam(self._actor_params, lr=float(cfg.actor_lr))
        self.critic_opt = Adam(self._critic_params, lr=float(cfg.critic_lr))
        self._polyak_online = [self.critic_opt.flat]
        self._polyak_target = [flatten_parameters_(
            [p for net in self.critic_targets for p in net.parameters()])]
        # log(alpha) in the critic's units (alpha x reward_scale), learned or fixed
        self.autotune = bool(sac.autotune)
        self.target_entropy = float(sac.target_entropy) * self.act_dim
        self.log_alpha = torch.tensor([math.log(sac.init_alpha * self.reward_scale)],
                                      requires_grad=True)
        self.alpha_opt = Adam([self.log_alpha], lr=float(sac.alpha_lr))
        # numpy views of the live (flattened) actor weights: taken after the flattening.
        self._act_numpy = self.actor.numpy_policy()
        self._sample_numpy = self.actor.numpy_sampler()
        self.flush_subnormals = cfg.flush_subnormals
        self.updates = 0

    @property
    def alpha(self) -> float:
        """The entropy coefficient in reward units."""
        return float(self.log_alpha.detach().exp()) / self.reward_scale

    def n_step_returns(self) -> NStepReturns:
        return NStepReturns(self.n_step, self.gamma)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action tanh(mean) for a batch (or one) of observations."""
        return self._act_numpy(np.atleast_2d(obs))

    def explore(self, obs: np.ndarray, noise, rng: np.random.Generator) -> np.ndarray:
        """The training action: a draw from the actor's distribution, from `rng` (agent.noise
        is DDPG's and not used)."""
        return self._sample_numpy(np.atleast_2d(obs), rng)[0]

    def update(self, batch: Batch) -> dict[str, Any]:
        with flushed_subnormals(self.flush_subnormals):
            return self._update(batch)

    def _update(self, batch: Batch) -> dict[str, Any]:
        obs, action, reward, next_obs, not_done, weight, discount = batch_tensors(
            batch, self.reward_scale, self.gamma)
        alpha = self.log_alpha.detach().exp()

        if self.gamma == 0.0:
            target_q = reward  # nothing is bootstrapped (as DDPG's one-step critic)
        else:
            with torch.inference_mode():
                next_u, next_log_prob, _ = self.actor.sample(next_obs)
                next_q = self.critic_targets[0](next_obs, next_u)
                for target in self.critic_targets[1:]:
                    next_q = torch.minimum(next_q, target(next_obs, next_u))
                target_q = reward + discount * not_done * (next_q - alpha * next_log_prob)

        td_error, critic_loss = weighted_critic_loss(self.critics, obs, action, target_q, weight)
        self.critic_opt.step(self._gradients(critic_loss, self._critic_params))

        # The actor: reparameterised draws against the critics' mean estimate (dropout off).
        for critic in self.critics:
            critic.set_dropout(False)
        u, log_prob, mean_u = self.actor.sample(obs)
        q = self.critics[0](obs, u)
        for critic in self.critics[1:]:
            q = torch.minimum(q, critic(obs, u))
        actor_loss = (alpha * log_prob - q).mean()
        if self.action_prior_weight:
            # the experiment's pull of the (mean) action toward its prior, as DDPG's
            actor_loss = actor_loss + self.action_prior_weight * (
                mean_u - self.action_prior).pow(2).mean()
        self.actor_opt.step(self._gradients(actor_loss, self._actor_params))

        if self.autotune:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self.alpha_opt.step(list(torch.autograd.grad(alpha_loss, [self.log_alpha])))

        polyak_update(self._polyak_online, self._polyak_target, self.tau)
        self.updates += 1
        return {"td_error": td_error.detach().numpy(), "critic_loss": float(critic_loss.detach()),
                "actor_loss": float(actor_loss.detach()), "alpha": self.alpha,
                "entropy": float(-log_prob.detach().mean())}

    def _gradients(self, loss: torch.Tensor, params: list[torch.Tensor]) -> list[torch.Tensor]:
        return clip_norm_(list(torch.autograd.grad(loss, params)), self.grad_clip)

    def q_estimate(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MC-dropout mean and spread of the first critic's Q (reward units)."""
        return q_in_reward_units(self.critic, obs, action, self.mc_samples, self.reward_scale)

    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(),
                "critics": [c.state_dict() for c in self.critics],
                "critic_targets": [c.state_dict() for c in self.critic_targets],
                "log_alpha": self.log_alpha.detach().clone(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "alpha_opt": self.alpha_opt.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        for net, saved in zip(self.critics, state["critics"], strict=True):
            net.load_state_dict(saved)
        for net, saved in zip(self.critic_targets, state["critic_targets"], strict=True):
            net.load_state_dict(saved)
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        self.updates = int(state["updates"])
