"""DDPG (Lillicrap et al., 2016) with target networks, Polyak averaging and importance-weighted
critic loss. The learner knows nothing of priorities: `update` takes a batch with weights and
returns the TD errors."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from hev_rl.agent.adam import Adam
from hev_rl.agent.networks import Actor, Critic, mc_dropout_q
from hev_rl.agent.replay import Batch


@torch.no_grad()
def polyak_update(online: list[torch.Tensor], target: list[torch.Tensor], tau: float) -> None:
    """target <- tau * online + (1 - tau) * target, for every parameter (one fused op)."""
    torch._foreach_lerp_(target, online, tau)


class DDPG:
    def __init__(self, obs_dim: int, act_dim: int, cfg: Any):
        self.gamma = float(cfg.gamma)
        self.tau = float(cfg.tau)
        self.reward_scale = float(cfg.reward_scale)
        self.grad_clip = float(cfg.grad_clip) if cfg.grad_clip else None
        self.mc_samples = int(cfg.mc_samples)
        self.action_prior_weight = float(cfg.action_prior_weight)
        self.action_prior = float(cfg.action_prior)
        self.actor = Actor(obs_dim, act_dim, list(cfg.actor_hidden))
        self.critic = Critic(obs_dim, act_dim, list(cfg.critic_hidden), float(cfg.critic_dropout))
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.critic_target.set_dropout(False)  # targets are the critic's mean estimate
        for net in (self.actor_target, self.critic_target):
            net.requires_grad_(False)
        self._actor_params = list(self.actor.parameters())
        self._act_numpy = self.actor.numpy_policy()
        self._critic_params = list(self.critic.parameters())
        self.actor_opt = Adam(self._actor_params, lr=float(cfg.actor_lr))
        self.critic_opt = Adam(self._critic_params, lr=float(cfg.critic_lr))
        # (online, target) parameter lists, gathered once: walking the modules every update
        # costs more than the averaging itself.
        self._polyak_pairs = [
            (list(self.actor.parameters()), list(self.actor_target.parameters())),
            (list(self.critic.parameters()), list(self.critic_target.parameters())),
        ]
        self.updates = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action u for a batch (or one) of observations (the actor has no
        dropout or normalisation, so it needs no eval mode)."""
        return self._act_numpy(np.atleast_2d(obs))

    def update(self, batch: Batch) -> dict[str, Any]:
        """One gradient step of critic and actor on `batch`; returns TD errors and losses."""
        obs = torch.as_tensor(batch.obs)
        action = torch.as_tensor(batch.action)
        reward = torch.as_tensor(batch.reward) * self.reward_scale
        next_obs = torch.as_tensor(batch.next_obs)
        not_done = 1.0 - torch.as_tensor(batch.terminated)
        weight = torch.as_tensor(batch.weight)

        with torch.inference_mode():
            target_q = reward + self.gamma * not_done * self.critic_target(
                next_obs, self.actor_target(next_obs))
        self.critic.set_dropout(True)  # the critic learns under its MC-dropout noise
        q = self.critic(obs, action)
        td_error = target_q - q
        critic_loss = (weight * td_error.pow(2)).mean()
        self.critic_opt.step(self._gradients(critic_loss, self._critic_params))

        # The actor climbs the critic's mean estimate (dropout off). autograd.grad asks for the
        # actor's gradients only: the critic's weights are not trained here.
        self.critic.set_dropout(False)
        policy_u = self.actor(obs)
        actor_loss = -self.critic(obs, policy_u).mean()
        if self.action_prior_weight:
            # a tie-breaker toward the prior action (engine off), see conf/agent/ddpg.yaml
            actor_loss = actor_loss + self.action_prior_weight * (
                policy_u - self.action_prior).pow(2).mean()
        self.actor_opt.step(self._gradients(actor_loss, self._actor_params))

        for online, target in self._polyak_pairs:
            polyak_update(online, target, self.tau)
        self.updates += 1
        return {"td_error": td_error.detach().numpy(), "critic_loss": float(critic_loss.detach()),
                "actor_loss": float(actor_loss.detach())}

    def _gradients(self, loss: torch.Tensor, params: list[torch.Tensor]) -> list[torch.Tensor]:
        grads = list(torch.autograd.grad(loss, params))
        if self.grad_clip:
            norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))
            scale = min(1.0, self.grad_clip / (float(norm) + 1e-6))
            if scale < 1.0:
                torch._foreach_mul_(grads, scale)
        return grads

    def q_estimate(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MC-dropout mean and spread of Q (in reward units) for (obs, u) pairs."""
        mean, std = mc_dropout_q(self.critic, torch.as_tensor(obs, dtype=torch.float32),
                                 torch.as_tensor(action, dtype=torch.float32), self.mc_samples)
        return mean.numpy() / self.reward_scale, std.numpy() / self.reward_scale

    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(),
                "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.updates = int(state["updates"])
