"""DDPG (Lillicrap et al., 2016) with target networks, Polyak averaging and importance-weighted
critic loss. The learner knows nothing of priorities: `update` takes a batch with weights and
returns the TD errors.

Options beyond the paper (conf/agent/ddpg.yaml; all off by default). Ways of learning tried and
removed are in docs/tried.md, with their measurements and the commit where their code last lived.
  twin_critics         two critics, the TD target from the smaller target estimate (TD3's
                       clipped double Q, Fujimoto et al. 2018); the actor climbs the first.
  target_dropout       the target critic runs with MC dropout as the fitted critic does, so
                       that both sides of the TD error are the same estimator.
  switch_action        a number in [-1, 1] (null: off): where the critic's mean estimate rates
                       this action above the actor's, the policy takes it (in training and in
                       evaluation). With the engine_kw map, -1 is engine off. Engine on and off
                       are two regions of u with a jump in Q between them; the actor is a
                       smooth function of the state, and where neighbouring states want the
                       engine it can end a little on the wrong side of the switch, which its
                       gradient cannot cross (docs/trips.md); the switch compares the two
                       sides on the critic directly. On in experiment=trip (30/30 cells, 25
                       without on the same machine); on experiment=cs it moved the Prius's test cycles by -0.45 to
                       +0.43 points of DP (docs/trips.md), so it is off there.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
import torch

from hev_rl.agent.adam import Adam, flatten_parameters_
from hev_rl.agent.networks import Actor, Critic, mc_dropout_q
from hev_rl.agent.nstep import NStepReturns
from hev_rl.agent.replay import Batch
from hev_rl.agent.settings import DDPGSettings
from hev_rl.agent.subnormals import flushed_subnormals


class BatchTensors(NamedTuple):
    """A replay batch as the update's tensors, the reward scaled to the critic's units."""
    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    not_done: torch.Tensor
    weight: torch.Tensor
    discount: torch.Tensor | float  # gamma^m of an m-step return (gamma where not stored)


def batch_tensors(batch: Batch, reward_scale: float, gamma: float) -> BatchTensors:
    return BatchTensors(
        torch.as_tensor(batch.obs), torch.as_tensor(batch.action),
        torch.as_tensor(batch.reward) * reward_scale, torch.as_tensor(batch.next_obs),
        1.0 - torch.as_tensor(batch.terminated), torch.as_tensor(batch.weight),
        gamma if batch.discount is None else torch.as_tensor(batch.discount))


def weighted_critic_loss(critics: list[Critic], obs: torch.Tensor, action: torch.Tensor,
                         target_q: torch.Tensor, weight: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
    """(the first critic's TD error, which the priorities follow; the importance-weighted
    mean square error summed over the critics), each critic under its MC-dropout noise."""
    td_error = None
    critic_loss = 0.0
    for critic in critics:
        critic.set_dropout(True)  # the critic learns under its MC-dropout noise
        error = target_q - critic(obs, action)
        critic_loss = critic_loss + (weight * error.pow(2)).mean()
        if td_error is None:
            td_error = error
    return td_error, critic_loss


def clip_norm_(grads: list[torch.Tensor], max_norm: float | None) -> list[torch.Tensor]:
    """The gradients scaled in place to a total norm of `max_norm` at most (None: as they are)."""
    if max_norm:
        norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))
        scale = min(1.0, max_norm / (float(norm) + 1e-6))
        if scale < 1.0:
            torch._foreach_mul_(grads, scale)
    return grads


def q_in_reward_units(critic: Critic, obs: np.ndarray, action: np.ndarray, samples: int,
                      reward_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """A critic's MC-dropout mean and spread of Q for (obs, u) pairs, in reward units (the
    critic learns reward x reward_scale)."""
    mean, std = mc_dropout_q(critic, torch.as_tensor(obs, dtype=torch.float32),
                             torch.as_tensor(action, dtype=torch.float32), samples)
    return mean.numpy() / reward_scale, std.numpy() / reward_scale


@torch.no_grad()
def polyak_update(online: list[torch.Tensor], target: list[torch.Tensor], tau: float) -> None:
    """target <- tau * online + (1 - tau) * target, for every parameter (one fused op)."""
    torch._foreach_lerp_(target, online, tau)


class DDPG:
    def __init__(self, obs_dim: int, act_dim: int, settings: DDPGSettings | Mapping[str, Any],
                 explicit_gradients: bool = True):
        """`settings`: conf/agent/ddpg.yaml's, checked (`DDPGSettings`; a config mapping is
        checked here). The agent holds the discount: gamma is read here and nowhere else, and
        the n-step returns it hands the loop (`n_step_returns`) carry each transition's.
        `explicit_gradients`: one critic (every preset) takes its gradients from the
        networks' explicit backward (hev_rl/agent/networks.py), autograd's up to float32
        rounding and ~25 % faster (scripts/results/bench_update.txt). False or twin critics use
        autograd (the reference the explicit path is tested against)."""
        cfg = settings if isinstance(settings, DDPGSettings) else DDPGSettings.from_config(settings)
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
        self.actor = Actor(obs_dim, act_dim, list(cfg.actor_hidden))

        def critic() -> Critic:
            return Critic(obs_dim, act_dim, list(cfg.critic_hidden), float(cfg.critic_dropout),
                          bool(cfg.critic_dropout_input))

        # One critic, or two (twin_critics); the second is created after the first so that the
        # one-critic agent draws exactly the initial weights it always did.
        self.critics = [critic() for _ in range(2 if cfg.twin_critics else 1)]
        self.critic = self.critics[0]
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_targets = [copy.deepcopy(c) for c in self.critics]
        self.critic_target = self.critic_targets[0]
        for target in self.critic_targets:
            # By default the targets are the critic's mean estimate (dropout off).
            target.set_dropout(self.target_dropout)
        for net in (self.actor_target, *self.critic_targets):
            net.requires_grad_(False)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = [p for c in self.critics for p in c.parameters()]
        # Each optimiser moves its parameters into one flat tensor (hev_rl/agent/adam.py), and
        # the targets are laid out alike, so that Polyak averaging is one op per network.
        self.actor_opt = Adam(self._actor_params, lr=float(cfg.actor_lr))
        self.critic_opt = Adam(self._critic_params, lr=float(cfg.critic_lr))
        targets = [p for net in (self.actor_target, *self.critic_targets) for p in net.parameters()]
        self._polyak_online = [self.actor_opt.flat, self.critic_opt.flat]
        n_actor = self.actor_opt.flat.numel()
        target_flat = flatten_parameters_(targets)
        self._polyak_target = [target_flat[:n_actor], target_flat[n_actor:]]
        # numpy views of the live (flattened) actor weights: taken after the flattening.
        self._act_numpy = self.actor.numpy_policy()
        self.switch_action = cfg.switch_action
        self._q_numpy = self.critic.numpy_q()
        self.act_dim = int(act_dim)
        self.explicit_gradients = bool(explicit_gradients) and len(self.critics) == 1
        # Subnormals flushed to zero in the update (hev_rl/agent/subnormals.py): faster, and
        # where measured the weights equal to the bit.
        self.flush_subnormals = cfg.flush_subnormals
        self.updates = 0

    def n_step_returns(self) -> NStepReturns:
        """What turns the loop's steps into the buffer's transitions: n-step returns with this
        agent's gamma and n (agent.n_step; n = 1: each step as it is, discount gamma)."""
        return NStepReturns(self.n_step, self.gamma)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action u for a batch (or one) of observations (the actor has no
        dropout or normalisation, so it needs no eval mode); with agent.switch_action, that
        action wherever the critic's mean estimate rates it above the actor's."""
        obs = np.atleast_2d(obs)
        u = self._act_numpy(obs)
        if self.switch_action is None:
            return u
        alt = np.full_like(u, self.switch_action)
        better = self._q_numpy(obs, alt) > self._q_numpy(obs, u)
        return np.where(better[:, None], alt, u)

    def explore(self, obs: np.ndarray, noise, rng: np.random.Generator) -> np.ndarray:
        """The training action: the policy's plus the exploration noise, clipped (`rng` is
        SAC's; the noise holds its own)."""
        return np.clip(self.act(obs)[0] + noise(), -1.0, 1.0)

    def update(self, batch: Batch) -> dict[str, Any]:
        """One gradient step of critic and actor on `batch`; returns TD errors and losses.
        With agent.flush_subnormals, subnormal floats are 0 in the step (hev_rl/agent/
        subnormals.py)."""
        with flushed_subnormals(self.flush_subnormals):
            return self._update(batch)

    def _update(self, batch: Batch) -> dict[str, Any]:
        obs, action, reward, next_obs, not_done, weight, discount = batch_tensors(
            batch, self.reward_scale, self.gamma)

        if self.gamma == 0.0:
            # A one-step critic (experiment=cs) bootstraps nothing: skipping the target networks'
            # passes gives the same target, reward + 0 x (a finite Q), to the bit.
            target_q = reward
        else:
            with torch.inference_mode():
                next_u = self.actor_target(next_obs)
                next_q = self.critic_targets[0](next_obs, next_u)
                for target in self.critic_targets[1:]:
                    next_q = torch.minimum(next_q, target(next_obs, next_u))
                target_q = reward + discount * not_done * next_q
        if self.explicit_gradients:
            td_error, critic_loss, actor_loss = self._explicit_steps(obs, action, target_q, weight)
            polyak_update(self._polyak_online, self._polyak_target, self.tau)
            self.updates += 1
            return {"td_error": td_error.numpy(), "critic_loss": float(critic_loss),
                    "actor_loss": float(actor_loss)}
        td_error, critic_loss = weighted_critic_loss(self.critics, obs, action, target_q, weight)
        self.critic_opt.step(self._gradients(critic_loss, self._critic_params))

        # The actor climbs the critic's mean estimate (dropout off). autograd.grad asks for the
        # actor's gradients only: the critic's weights are not trained here.
        for critic in self.critics:
            critic.set_dropout(False)
        policy_u = self.actor(obs)
        # TD3's actor: it climbs the first critic; the second acts in the TD target only.
        actor_loss = -self.critic(obs, policy_u).mean()
        if self.action_prior_weight:
            # a tie-breaker toward the prior action (engine off), see conf/agent/ddpg.yaml
            actor_loss = actor_loss + self.action_prior_weight * (
                policy_u - self.action_prior).pow(2).mean()
        self.actor_opt.step(self._gradients(actor_loss, self._actor_params))

        polyak_update(self._polyak_online, self._polyak_target, self.tau)
        self.updates += 1
        return {"td_error": td_error.detach().numpy(), "critic_loss": float(critic_loss.detach()),
                "actor_loss": float(actor_loss.detach())}

    @torch.no_grad()
    def _explicit_steps(self, obs: torch.Tensor, action: torch.Tensor, target_q: torch.Tensor,
                        weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The critic's and the actor's steps of `update` (one critic, plain DDPG actor loss
        with the optional prior), with the losses' gradients written out. Each line is the op
        autograd's backward of the same loss runs, in its order, so that the result is the
        autograd path's up to the BLAS kernels' summation order (to the bit where they agree):
        the mean's 1/n, then the weight, then pow's 2 x error."""
        n = obs.shape[0]
        self.critic.set_dropout(True)  # the critic learns under its MC-dropout noise
        q, tape = self.critic.forward_tape(obs, action)
        error = target_q - q
        critic_loss = (weight * error.pow(2)).mean()
        grad_q = -((torch.ones(()).expand(n) / n * weight) * (2.0 * error))
        self.critic_opt.step(self._clipped(
            self.critic.param_grads(tape, grad_q, out=self.critic_opt.grad_views)))

        # The actor climbs the critic's mean estimate (dropout off): loss -mean(Q(s, pi(s))).
        self.critic.set_dropout(False)
        policy_u, actor_tape = self.actor.forward_tape(obs)
        q_pi, critic_tape = self.critic.forward_tape(obs, policy_u)
        actor_loss = -q_pi.mean()
        grad_u = self.critic.action_grad(critic_tape, torch.full((), -1.0).expand(n) / n,
                                         self.act_dim)
        if self.action_prior_weight:
            # a tie-breaker toward the prior action (engine off), see conf/agent/ddpg.yaml
            offset = policy_u - self.action_prior
            actor_loss = actor_loss + self.action_prior_weight * offset.pow(2).mean()
            scale = torch.full((), self.action_prior_weight).expand(policy_u.shape)
            grad_u = grad_u + (scale / policy_u.numel()) * (2.0 * offset)
        self.actor_opt.step(self._clipped(
            self.actor.param_grads(actor_tape, grad_u, out=self.actor_opt.grad_views)))
        return error, critic_loss, actor_loss

    def _gradients(self, loss: torch.Tensor, params: list[torch.Tensor]) -> list[torch.Tensor]:
        return self._clipped(list(torch.autograd.grad(loss, params)))

    def _clipped(self, grads: list[torch.Tensor]) -> list[torch.Tensor]:
        """The gradients scaled to norm grad_clip at most (if set)."""
        return clip_norm_(grads, self.grad_clip)

    def q_estimate(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MC-dropout mean and spread of Q (in reward units) for (obs, u) pairs."""
        return q_in_reward_units(self.critic, obs, action, self.mc_samples, self.reward_scale)

    def state_dict(self) -> dict[str, Any]:
        extra = {}
        if len(self.critics) > 1:
            extra = {"critic_2": self.critics[1].state_dict(),
                     "critic_target_2": self.critic_targets[1].state_dict()}
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(),
                "critic_target": self.critic_target.state_dict(), **extra,
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        if len(self.critics) > 1:
            self.critics[1].load_state_dict(state["critic_2"])
            self.critic_targets[1].load_state_dict(state["critic_target_2"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.updates = int(state["updates"])
