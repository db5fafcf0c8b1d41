"""agent.tie_break_weight: among actions the env applies alike (the engine_kw map caps the engine
at the step's demand, so every u above demand / fc_max_kw gives the same engine power) the actor
is pulled down to the least. Checked against the env (the cap it reports is where actions stop
mattering), by hand (the excess), as an invariant (below the cap it changes nothing, to the
bit), for its effect (above the cap the actor comes down) and for bad input. Measured on trips
and not kept (docs/trips.md, fifth round)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from hev_rl.agent.ddpg import DDPG, tie_break_excess
from hev_rl.agent.replay import Batch
from hev_rl.config import compose
from hev_rl.env import PowerSplitEnv
from hev_rl.errors import HevRlError
from hev_rl.sim import physics as P
from hev_rl.train import check_train_config


def _env(*overrides: str) -> PowerSplitEnv:
    cfg = compose("train", ["experiment=trip", "vehicle=prius", *overrides])
    return PowerSplitEnv("prius", "udds", OmegaConf.to_container(cfg.env, resolve=True),
                         OmegaConf.to_container(cfg.reward, resolve=True))


def test_every_action_above_the_reported_cap_drives_alike_and_below_it_does_not():
    """Probed from states along a UDDS drive (each probe on a copy of the env): u just above the
    cap, 0.25 above it and 1 give the same engine output; 0.03 below it less, wherever the
    engine's ramp limit does not hold it anyway."""
    env = _env()
    index, factor = env.action_cap
    veh = env.vehicle
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    same = lower = 0
    for step in range(1369):
        cap_u = factor * float(obs[index])
        if step % 9 == 4 and 0.05 < cap_u < 0.7 and same < 12:  # a step the engine could cover
            out_kw = {}
            for name, u in (("cap", cap_u + 1e-6), ("above", cap_u + 0.25), ("max", 1.0),
                            ("below", cap_u - 0.03)):
                probe = copy.deepcopy(env)
                probe.step(np.array([u]))
                out_kw[name] = float(probe.traces[-1][P.FC_KW_OUT])
            assert out_kw["above"] == pytest.approx(out_kw["cap"], rel=1e-6, abs=1e-9)
            assert out_kw["max"] == pytest.approx(out_kw["cap"], rel=1e-6, abs=1e-9)
            same += 1
            if out_kw["below"] < out_kw["cap"] - 0.02 * veh.fc_max_kw * 0.9:
                lower += 1
        obs, _, _, trunc, _ = env.step(np.array([rng.uniform(-1, 1)]))
        if trunc:
            break
    assert same >= 8 and lower >= 3, (same, lower)


def test_the_excess_by_hand():
    obs = torch.tensor([[0.0, 0.2], [0.0, -0.1], [0.0, 0.5]])
    u = torch.tensor([[0.9], [0.3], [0.2]])
    got = tie_break_excess(u, obs, (1, 2.0))
    torch.testing.assert_close(got, torch.tensor([[0.5], [0.5], [0.0]]))


def _train(weight: float, cap: float, updates: int) -> DDPG:
    """A one-step agent on random rewards, every state's cap at `cap` (feature 2); the trip
    preset's switch off, so that `act` is the actor's."""
    cfg = OmegaConf.merge(compose("train", ["experiment=trip"]).agent,
                          OmegaConf.from_dotlist([f"tie_break_weight={weight}",
                                                  "switch_action=null"]))
    torch.manual_seed(0)
    agent = DDPG(3, 1, cfg, action_cap=(2, 1.0))
    rng = np.random.default_rng(0)
    n = 64
    for _ in range(updates):
        obs = np.column_stack([rng.normal(size=(n, 2)), np.full(n, cap)]).astype(np.float32)
        agent.update(Batch(obs, rng.uniform(-1, 1, (n, 1)).astype(np.float32),
                           rng.normal(size=n).astype(np.float32), obs, np.zeros(n, np.float32),
                           np.ones(n, np.float32), np.arange(n)))
    return agent


def test_at_or_below_the_cap_the_tie_breaker_changes_nothing_to_the_bit():
    """Every action below its cap (cap 5 > 1): the agent learns exactly as without it."""
    a, b = _train(0.0, 5.0, 30), _train(1.0, 5.0, 30)
    for name, tensor in a.state_dict()["actor"].items():
        assert torch.equal(tensor, b.state_dict()["actor"][name]), name


def test_above_the_cap_it_pulls_the_actor_down():
    """Every action above its cap (cap -5): the actor ends lower than without it."""
    probe = np.column_stack([np.random.default_rng(5).normal(size=(100, 2)),
                             np.full(100, -5.0)]).astype(np.float32)
    plain = _train(0.0, -5.0, 200).act(probe)[:, 0]
    tied = _train(1.0, -5.0, 200).act(probe)[:, 0]
    assert np.mean(tied) < np.mean(plain) - 0.3, (np.mean(tied), np.mean(plain))


def test_bad_input():
    cfg = compose("train", ["experiment=trip", "agent.tie_break_weight=-1"])
    with pytest.raises(HevRlError, match="tie_break_weight=-1: must be a number >= 0"):
        check_train_config(cfg)
    agent_cfg = compose("train", ["agent.tie_break_weight=1.0"]).agent
    agent = DDPG(4, 1, agent_cfg, action_cap=None)  # loads and acts (evaluation) ...
    agent.act(np.zeros(4, np.float32))
    n = 8
    batch = Batch(np.zeros((n, 4), np.float32), np.zeros((n, 1), np.float32),
                  np.zeros(n, np.float32), np.zeros((n, 4), np.float32), np.zeros(n, np.float32),
                  np.ones(n, np.float32), np.arange(n))
    with pytest.raises(HevRlError, match="needs env.action_map=engine_kw and env.observe_demand"):
        agent.update(batch)  # ... but cannot learn without the cap
    # The paper's env (the deadband map, no demand feature) has no cap to read.
    assert _env("env.action_map=deadband", "env.engine_min_eff_share=0",
                "env.observe_demand=false").action_cap is None
