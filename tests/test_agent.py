"""DDPG pieces: Polyak averaging, MC dropout, Adam, the update, determinism."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from hev_rl.agent.adam import Adam
from hev_rl.agent.ddpg import DDPG, polyak_update
from hev_rl.agent.networks import Actor, Critic
from hev_rl.agent.replay import Batch
from hev_rl.config import compose


@pytest.fixture
def agent_cfg():
    return compose("train", []).agent


def random_batch(rng: np.random.Generator, n: int, reward: float | None = None,
                 done: float = 0.0) -> Batch:
    """n random transitions of the 4-feature state (unit importance weights); the reward is
    random unless given."""
    obs = rng.normal(size=(n, 4)).astype(np.float32)
    action = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    rewards = (rng.normal(size=n) if reward is None else np.full(n, reward)).astype(np.float32)
    next_obs = rng.normal(size=(n, 4)).astype(np.float32)
    return Batch(obs, action, rewards, next_obs, np.full(n, done, dtype=np.float32),
                 np.ones(n, dtype=np.float32), np.arange(n))


def test_polyak_update_is_a_convex_combination():
    torch.manual_seed(0)
    online, target = Actor(4, 1, [8]), Actor(4, 1, [8])
    before = [p.detach().clone() for p in target.parameters()]
    polyak_update(list(online.parameters()), list(target.parameters()), 0.05)
    for old, new, src in zip(before, target.parameters(), online.parameters(), strict=True):
        torch.testing.assert_close(new, 0.05 * src + 0.95 * old)


def test_critic_has_dropout_before_each_hidden_layer_and_mc_passes_vary(agent_cfg):
    agent = DDPG(4, 1, agent_cfg)
    assert [layer.out_features for layer in agent.critic.layers] == [100, 100, 50, 1]
    assert [layer.out_features for layer in agent.actor.layers] == [100, 100, 1]
    obs, act = torch.randn(64, 4), torch.rand(64, 1)
    agent.critic.set_dropout(True)
    assert not torch.equal(agent.critic(obs, act), agent.critic(obs, act))
    agent.critic.set_dropout(False)
    torch.testing.assert_close(agent.critic(obs, act), agent.critic(obs, act), rtol=0, atol=0)
    mean, std = agent.q_estimate(obs.numpy(), act.numpy())
    assert np.all(std > 0)
    assert agent.critic.dropout_active is False  # restored after MC sampling


def test_our_adam_equals_torchs():
    torch.manual_seed(1)
    ours_net = Critic(3, 1, [16, 8], 0.0)
    ref_net = copy.deepcopy(ours_net)
    ours = Adam(list(ours_net.parameters()), lr=1e-2)
    ref = torch.optim.Adam(ref_net.parameters(), lr=1e-2)
    for _ in range(5):
        x, a = torch.randn(32, 3), torch.randn(32, 1)
        loss_ours = ours_net(x, a).pow(2).mean()
        ours.step(list(torch.autograd.grad(loss_ours, list(ours_net.parameters()))))
        ref.zero_grad()
        ref_net(x, a).pow(2).mean().backward()
        ref.step()
    for p, q in zip(ours_net.parameters(), ref_net.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-7)


def test_flattened_parameters_stay_the_modules_own():
    """Adam moves the parameters into one flat tensor: the module's parameters are views of it,
    a step moves what the module computes with, and load_state_dict lands in the flat tensor."""
    torch.manual_seed(4)
    net = Critic(3, 1, [8], 0.0)
    opt = Adam(list(net.parameters()), lr=0.1)
    x, a = torch.randn(5, 3), torch.randn(5, 1)
    before = net(x, a).detach().clone()
    opt.step([torch.ones_like(p) for p in net.parameters()])
    assert not torch.equal(net(x, a), before)
    offsets = np.cumsum([0] + [p.numel() for p in net.parameters()])[:-1]
    assert all(p.data_ptr() == opt.flat[o:].data_ptr()
               for p, o in zip(net.parameters(), offsets, strict=True))
    other = Critic(3, 1, [8], 0.0)
    net.load_state_dict(other.state_dict())
    torch.testing.assert_close(opt.flat, torch.cat([p.reshape(-1) for p in other.parameters()]),
                               rtol=0, atol=0)


@pytest.mark.parametrize("overrides", [
    # experiment=cs's learner: one-step critic, dropout on hidden units only, no prior
    ["gamma=0.0", "critic_dropout_input=false", "action_prior_weight=0"],
    [],  # the paper's: dropout on the inputs too, the prior toward engine-off, gamma 0.95
    ["target_dropout=true", "grad_clip=0.05"],
    # experiment=trip's: the tie-breaker above the cap read from feature 2 (half the batch's
    # actions lie above it)
    ["gamma=0.0", "critic_dropout_input=false", "action_prior_weight=0", "tie_break_weight=0.5"],
])
def test_explicit_gradients_are_autograds_to_the_bit(agent_cfg, overrides):
    """The update's hand-written backward (hev_rl/agent/networks.py) against autograd on the
    same losses: 40 updates from the same weights and torch generator give identical weights,
    optimiser states, TD errors and losses. A flipped sign, a dropped term (the weights, the
    prior, a dropout mask in the backward) or a reordered op breaks the equality."""
    from omegaconf import OmegaConf
    cfg = OmegaConf.merge(agent_cfg, OmegaConf.from_dotlist(overrides))
    runs = []
    for explicit in (True, False):
        torch.manual_seed(7)
        agent = DDPG(4, 1, cfg, explicit_gradients=explicit, action_cap=(2, 0.1))
        assert agent.explicit_gradients is explicit
        rng = np.random.default_rng(7)
        outs = []
        for _ in range(40):
            batch = random_batch(rng, 32, done=0.0)
            batch = batch._replace(weight=rng.uniform(0.2, 1.0, 32).astype(np.float32))
            outs.append(agent.update(batch))
        runs.append((agent.state_dict(), outs))
    (state_a, outs_a), (state_b, outs_b) = runs
    for key in ("actor", "critic", "actor_target", "critic_target"):
        for name, tensor in state_a[key].items():
            assert torch.equal(tensor, state_b[key][name]), (key, name)
    for key in ("actor_opt", "critic_opt"):
        for a, b in zip(state_a[key]["exp_avg_sq"], state_b[key]["exp_avg_sq"], strict=True):
            assert torch.equal(a, b)
    for a, b in zip(outs_a, outs_b, strict=True):
        np.testing.assert_array_equal(a["td_error"], b["td_error"])
        assert (a["critic_loss"], a["actor_loss"]) == (b["critic_loss"], b["actor_loss"])
    assert state_a["updates"] == 40


@pytest.mark.slow  # 10-25 s: kept out of the 4-minute default run
def test_update_fits_the_td_target(agent_cfg):
    """On a fixed batch with terminal transitions, the critic converges to the reward."""
    torch.manual_seed(0)
    agent = DDPG(4, 1, agent_cfg)
    rng = np.random.default_rng(0)
    n = 128
    batch = random_batch(rng, n, reward=-50.0, done=1.0)
    first = agent.update(batch)["td_error"]
    for _ in range(300):
        last = agent.update(batch)["td_error"]
    assert np.abs(last).mean() < 0.1 * np.abs(first).mean()
    agent.critic.set_dropout(False)
    with torch.no_grad():
        q = agent.critic(torch.as_tensor(batch.obs), torch.as_tensor(batch.action))
    assert float(q.mean()) == pytest.approx(-50.0 * agent.reward_scale, rel=0.1)


def test_state_round_trip_continues_identically(agent_cfg):
    torch.manual_seed(0)
    agent = DDPG(4, 1, agent_cfg)
    rng = np.random.default_rng(1)
    n = 32
    batch = random_batch(rng, n)
    agent.update(batch)
    clone = DDPG(4, 1, agent_cfg)
    clone.load_state_dict(copy.deepcopy(agent.state_dict()))
    state = torch.get_rng_state()
    a = agent.update(batch)["td_error"]
    torch.set_rng_state(state)
    b = clone.update(batch)["td_error"]
    np.testing.assert_array_equal(a, b)


def test_numpy_policy_follows_the_live_actor(agent_cfg):
    """Acting in numpy on views of the actor's parameters gives torch's answer, also after
    updates and after loading a state."""
    agent = DDPG(4, 1, agent_cfg)
    obs = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)

    def torch_act():
        with torch.no_grad():
            return agent.actor(torch.as_tensor(obs)).numpy()

    np.testing.assert_allclose(agent.act(obs), torch_act(), rtol=1e-5, atol=1e-6)
    n = 32
    rng = np.random.default_rng(1)
    batch = random_batch(rng, n)
    before = agent.act(obs)
    for _ in range(5):
        agent.update(batch)
    assert not np.allclose(agent.act(obs), before)
    np.testing.assert_allclose(agent.act(obs), torch_act(), rtol=1e-5, atol=1e-6)
    other = DDPG(4, 1, agent_cfg)
    agent.load_state_dict(copy.deepcopy(other.state_dict()))
    np.testing.assert_allclose(agent.act(obs), other.act(obs), rtol=1e-6)
