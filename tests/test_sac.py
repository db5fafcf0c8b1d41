"""SAC (hev_rl/agent/sac.py) against hand computations and references: the squashed Gaussian's
density against torch.distributions, the TD target by hand in numpy, the entropy coefficient's
direction, a bandit it must solve, the state round trip, and a training run resumed."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest
import torch
from test_learner import (  # noqa: I001
    OBS_DIM,
    make_batch,
    np_critic,
    pattern_dropout_mask,
    serialised,
    weights_of,
)

from hev_rl.agent import networks
from hev_rl.agent.factory import make_agent
from hev_rl.agent.networks import GaussianActor
from hev_rl.agent.replay import PrioritizedReplayBuffer
from hev_rl.agent.sac import SAC
from hev_rl.agent.settings import DDPGSettings
from hev_rl.config import compose
from hev_rl.errors import HevRlError


def sac_settings(*extra: str) -> DDPGSettings:
    """Small networks, a gamma and a reward scale that are not 1 (so that dropping either shows)."""
    return DDPGSettings.from_config(compose("train", [
        "agent=sac", "agent.actor_hidden=[6]", "agent.critic_hidden=[7,5]", "agent.gamma=0.9",
        "agent.reward_scale=0.5", "agent.critic_dropout=0.5", "agent.sac.init_alpha=0.7",
        *extra]).agent)


def np_gaussian(net: GaussianActor, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, log_std) of the pre-tanh action by hand."""
    *hidden, (w, b) = weights_of(net)
    x = obs.astype(np.float64)
    for hw, hb in hidden:
        x = np.maximum(x @ hw.T + hb, 0.0)
    out = x @ w.T + b
    return out[:, :1], np.clip(out[:, 1:], net.log_std_min, net.log_std_max)


def test_the_squashed_density_is_torch_distributions():
    torch.manual_seed(0)
    actor = GaussianActor(OBS_DIM, 1, [8], -20.0, 2.0)
    with torch.no_grad():
        actor.layers[-1].bias.copy_(torch.tensor([0.8, 0.3]))  # a wide draw: tanh saturates
    obs = torch.randn(256, OBS_DIM)
    torch.manual_seed(1)
    u, log_prob, mean_u = actor.sample(obs)
    mean, log_std = actor(obs)
    squashed = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()),
        [torch.distributions.TanhTransform(cache_size=1)])
    torch.manual_seed(1)
    reference_u = squashed.rsample()
    torch.testing.assert_close(u, reference_u)
    torch.testing.assert_close(log_prob, squashed.log_prob(reference_u).sum(-1), rtol=1e-4,
                               atol=1e-4)
    torch.testing.assert_close(mean_u, torch.tanh(mean))
    assert u.detach().abs().max() > 0.95  # the saturated end was exercised


def test_acting_is_the_mean_and_exploring_a_draw_from_the_given_generator():
    torch.manual_seed(2)
    agent = SAC(OBS_DIM, 1, sac_settings())
    obs = np.random.default_rng(2).normal(size=(5, OBS_DIM)).astype(np.float32)
    mean, log_std = np_gaussian(agent.actor, obs)
    np.testing.assert_allclose(agent.act(obs), np.tanh(mean), rtol=1e-5, atol=1e-6)
    draws = np.array([agent.explore(obs[:1], None, np.random.default_rng(k)) for k in range(3)])
    eps = np.array([np.random.default_rng(k).standard_normal((1, 1)) for k in range(3)])
    np.testing.assert_allclose(draws, np.tanh(mean[:1] + np.exp(log_std[:1]) * eps)[:, 0],
                               rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("twin", [False, True])
def test_one_update_is_the_soft_targets_and_losses_by_hand(monkeypatch, twin):
    """TD error: scale r + discount (1 - done) (min_i Q'_i(s', u') - alpha scale log pi(u'|s')),
    u' drawn from the current actor, each transition's own discount (an n-step return's);
    critic loss: the importance-weighted mean square; actor loss: mean(alpha scale log pi(u|s)
    - min_i Q_i(s, u)) on the critics just stepped, plus the pull of tanh(mean) to the prior.
    The draws are pinned to a pattern, the dropout masks too."""
    monkeypatch.setattr(networks, "dropout_mask", pattern_dropout_mask)
    pattern = torch.linspace(-1.5, 1.5, 8).reshape(8, 1)
    monkeypatch.setattr(torch, "randn_like", lambda x: pattern.clone().to(x.dtype))
    torch.manual_seed(3)
    agent = SAC(OBS_DIM, 1, sac_settings(f"agent.twin_critics={str(twin).lower()}",
                                         "agent.action_prior_weight=0.3"))
    with torch.no_grad():  # the targets and the twins apart, so that a mix-up shows
        for net in [*agent.critic_targets, *agent.critics[1:]]:
            for param in net.parameters():
                param.add_(0.3 * torch.randn(param.shape))
        for net in agent.critics[1:]:  # the twin below the first: the minimum is the twin's
            net.layers[-1].bias.sub_(2.0)
    rng = np.random.default_rng(3)
    batch = make_batch(rng, 8, done=np.array([0, 1] * 4),
                       weight=rng.uniform(0.2, 1.0, 8))._replace(
        discount=(0.9 ** np.array([1, 3, 10, 2, 1, 5, 7, 1])).astype(np.float32))
    eps = pattern.numpy().astype(np.float64)

    def draw(actor, obs):
        mean, log_std = np_gaussian(actor, obs)
        u = np.tanh(mean + np.exp(log_std) * eps)
        log_prob = (-0.5 * eps ** 2 - log_std - 0.5 * np.log(2 * np.pi) - np.log(1.0 - u ** 2))
        return u, log_prob[:, 0], np.tanh(mean)

    next_u, next_log_prob, _ = draw(agent.actor, batch.next_obs)
    next_q = np.min([np_critic(t, batch.next_obs, next_u, False, 0.5)
                     for t in agent.critic_targets], axis=0)
    alpha = 0.7 * 0.5
    target = 0.5 * batch.reward + batch.discount * (1.0 - batch.terminated) * (
        next_q - alpha * next_log_prob)
    errors = [target - np_critic(c, batch.obs, batch.action, True, 0.5) for c in agent.critics]
    assert np.abs(0.9 * alpha * next_log_prob[::2]).min() > 1e-3  # the entropy term shows
    actor_before = copy.deepcopy(agent.actor)
    out = agent.update(batch)
    np.testing.assert_allclose(out["td_error"], errors[0], rtol=1e-4, atol=1e-4)
    critic_loss = sum(np.mean(batch.weight * e ** 2) for e in errors)
    assert out["critic_loss"] == pytest.approx(critic_loss, rel=1e-4)
    u, log_prob, mean_u = draw(actor_before, batch.obs)
    q = np.min([np_critic(c, batch.obs, u, False, 0.5) for c in agent.critics], axis=0)
    actor_loss = np.mean(alpha * log_prob - q) + 0.3 * np.mean((mean_u + 1.0) ** 2)
    assert out["actor_loss"] == pytest.approx(actor_loss, rel=1e-4, abs=1e-5)


@pytest.mark.parametrize("target_entropy, direction", [(-8.0, -1), (3.0, +1)])
def test_alpha_moves_toward_the_target_entropy(target_entropy, direction):
    """Above the target entropy alpha falls (less bonus), below it alpha rises."""
    torch.manual_seed(4)
    agent = SAC(OBS_DIM, 1, sac_settings(f"agent.sac.target_entropy={target_entropy}"))
    before = agent.alpha
    rng = np.random.default_rng(4)
    for _ in range(20):
        agent.update(make_batch(rng, 16))
    assert direction * (agent.alpha - before) > 0.004 * before
    fixed = SAC(OBS_DIM, 1, sac_settings("agent.sac.autotune=false"))
    fixed.update(make_batch(rng, 16))
    assert fixed.alpha == pytest.approx(0.7)


def test_sac_solves_a_one_state_bandit():
    """r(u) = -4 (u - 0.4)^2, one step per episode: exploring with its own draws, storing in
    PER and learning must bring the mean action to 0.4."""
    cfg = DDPGSettings.from_config(compose("train", [
        "agent=sac", "agent.actor_hidden=[16]", "agent.critic_hidden=[32,32]",
        "agent.critic_dropout=0.0", "agent.reward_scale=1.0", "agent.actor_lr=3e-3",
        "agent.critic_lr=3e-3", "agent.action_prior_weight=0", "agent.sac.init_alpha=0.05",
        "agent.sac.alpha_lr=3e-3"]).agent)
    torch.manual_seed(4)
    agent = SAC(1, 1, cfg)
    buffer = PrioritizedReplayBuffer(1000, 1, 1, seed=4, alpha=0.6, beta0=0.4, eps=1e-6)
    rng = np.random.default_rng(4)
    obs = np.ones(1, dtype=np.float32)
    for step in range(400):
        u = agent.explore(obs, None, rng)
        buffer.add(obs, u, -4.0 * float(u[0] - 0.4) ** 2, obs, 1.0, 0.99)
        if step >= 32:
            batch = buffer.sample(32, progress=step / 400)
            buffer.update_priorities(batch.index, agent.update(batch)["td_error"])
    assert abs(float(agent.act(obs)[0, 0]) - 0.4) < 0.1


def test_state_round_trip_continues_the_next_update_bit_identically():
    torch.manual_seed(6)
    cfg = sac_settings()
    agent = SAC(OBS_DIM, 1, cfg)
    rng = np.random.default_rng(6)
    batches = [make_batch(rng, 32) for _ in range(4)]
    for batch in batches[:2]:
        agent.update(batch)
    torch.manual_seed(99)  # the clone starts from other weights: anything not restored shows
    clone = SAC(OBS_DIM, 1, cfg)
    clone.load_state_dict(serialised(copy.deepcopy(agent.state_dict())))
    for batch in batches[2:]:
        rng_state = torch.get_rng_state()
        a = agent.update(batch)
        torch.set_rng_state(rng_state)
        b = clone.update(batch)
        np.testing.assert_array_equal(a["td_error"], b["td_error"])
        assert (a["actor_loss"], a["alpha"]) == (b["actor_loss"], b["alpha"])
        for ours, theirs in ((agent.actor, clone.actor),
                             *zip(agent.critic_targets, clone.critic_targets, strict=True)):
            for p, q in zip(ours.parameters(), theirs.parameters(), strict=True):
                assert torch.equal(p, q)


def test_the_settings_pick_the_algorithm_and_refuse_ddpgs_switch():
    assert isinstance(make_agent(OBS_DIM, 1, compose("train", ["agent=sac"]).agent), SAC)
    assert type(make_agent(OBS_DIM, 1, compose("train", []).agent)).__name__ == "DDPG"
    with pytest.raises(HevRlError, match="switch_action"):
        DDPGSettings.from_config(compose("train", ["agent=sac", "agent.switch_action=-1"]).agent)
    with pytest.raises(HevRlError, match="agent.algorithm='td3'"):
        DDPGSettings.from_config(compose("train", ["agent.algorithm=td3"]).agent)


def test_a_sac_training_resumed_after_its_first_episode_ends_as_the_uninterrupted(
        tmp_path, cycle_head, monkeypatch):
    import hev_rl.train as train_module
    from hev_rl.train import TrainingInterrupted, train

    monkeypatch.setattr(train_module, "_write_figures", lambda *args, **kwargs: None)
    cycle = cycle_head(tmp_path, "udds", 61)
    common = [f"cycle={cycle}", "agent=sac", "agent.learning_starts=20", "agent.batch_size=16",
              "train.progress=false", "agent.noise.epsilon=0.2"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    train(compose("train", [*common, f"run_dir={whole}", "train.episodes=3"]))
    with pytest.raises(TrainingInterrupted):  # mid-episode 2, after learning began
        train(compose("train", [*common, f"run_dir={part}", "train.episodes=3",
                                "train.interrupt_at_step=90"]))
    resume = [f"train.resume={part}", "train.progress=false"]
    train(compose("train", resume), resume)
    columns = lambda run: pd.read_csv(run / "metrics.csv").drop(columns="wall_s")  # noqa: E731
    pd.testing.assert_frame_equal(columns(part), columns(whole), check_exact=True)
    ours, theirs = (torch.load(run / "checkpoints" / "final.pt", weights_only=True)["agent"]
                    for run in (part, whole))
    assert torch.equal(ours["log_alpha"], theirs["log_alpha"]) and ours["updates"] > 0
    for name, value in theirs["actor"].items():
        assert torch.equal(ours["actor"][name], value), name
