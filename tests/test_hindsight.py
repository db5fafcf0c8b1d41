"""experiment=cs_hindsight's parts: the drive-history features (against a direct sum, and
causal), the hindsight price (only the reward reads it; the residual's best constant
correction is the cycle's own shift), its oracle's rule by hand, and an actor that reads some
of the observation's columns only."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from hev_rl.agent.ddpg import DDPG
from hev_rl.batch import Runs, drive_history, observation_columns
from hev_rl.config import compose
from hev_rl.errors import HevRlError
from hev_rl.optimal import aecms
from hev_rl.optimal.argmin import candidate_actions
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.run import batch_metrics
from hev_rl.simulate import resolve_cycle, resolve_vehicle

HORIZON_S = 50.0
CALIB = aecms.Calibration(False, 2.4, 20.0, 0.2, "mean", "wltp_c3", 0.0, 0.0, 41)


def _configs(*overrides: str) -> tuple[dict, dict]:
    cfg = compose("train", ["experiment=cs_hindsight", *overrides])
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    reward_cfg = {**OmegaConf.to_container(cfg.reward, resolve=True),
                  "equivalence_factor": CALIB.equivalence_factor,
                  "soc_feedback": CALIB.soc_feedback, "soc_ref_kinetic": CALIB.soc_ref_kinetic}
    return env_cfg, reward_cfg


@pytest.fixture(scope="module")
def head() -> Cycle:
    """WLTP-C3's first 300 s."""
    cyc = resolve_cycle("wltp_c3")
    return Cycle("wltp_c3_head", cyc.time_s[:301], cyc.speed_mps[:301], cyc.grade[:301])


def test_drive_history_is_the_weighted_mean_of_the_steps_driven_and_reads_no_later_sample():
    rng = np.random.default_rng(3)
    time_s = np.cumsum(np.r_[0.0, rng.uniform(0.5, 2.0, 120)])
    speed = rng.uniform(0, 30, time_s.size)
    power = rng.normal(5, 10, time_s.size)
    rows = drive_history(time_s, speed, power, HORIZON_S)
    assert np.all(rows[0] == 0)
    for i in range(1, time_s.size):
        j = np.arange(1, i + 1)
        w = (time_s[j] - time_s[j - 1]) * np.exp(-(time_s[i] - time_s[j]) / HORIZON_S)
        expected = [np.sum(w * np.maximum(power[j], 0)) / w.sum(), np.sum(w * speed[j]) / w.sum(),
                    w.sum() / HORIZON_S]
        np.testing.assert_allclose(rows[i], expected, rtol=1e-12)
    # what the cycle does after sample 60 changes no row up to it
    later = speed.copy()
    later[61:] = 0.0
    power_later = power.copy()
    power_later[61:] = 99.0
    np.testing.assert_array_equal(drive_history(time_s, later, power_later, HORIZON_S)[:61],
                                  rows[:61])


def test_the_env_observes_the_history_scaled_and_the_actor_columns_name_it(head):
    env_cfg, reward_cfg = _configs()
    veh = resolve_vehicle("prius")
    runs = Runs(veh, head, env_cfg, reward_cfg, 1, None)
    runs.reset_run(0, np.random.default_rng(0))
    demand = np.empty(len(head))
    P.cycle_demand_kw(veh.kernel, head.time_s, head.speed_mps, head.sin_slope, head.cos_slope,
                      demand)
    expected = drive_history(head.time_s, head.speed_mps, demand, env_cfg["drive_history_s"])
    scale = [env_cfg["drive_history_power_kw"], env_cfg["drive_history_speed_mps"], 1.0]
    columns = observation_columns(env_cfg, ["history_power", "history_speed", "history_weight"])
    assert columns == [runs.obs.dim - 3, runs.obs.dim - 2, runs.obs.dim - 1]
    for i in range(1, 120):
        runs.step(np.zeros(1))
        np.testing.assert_allclose(runs.observe(0)[columns], expected[i] / scale, rtol=1e-6)
    with pytest.raises(HevRlError, match="trip_left not observed"):
        observation_columns(env_cfg, ["soc", "trip_left"])


def test_the_hindsight_price_is_in_the_reward_only(head):
    """The same actions drive the same run with and without the oracle; each step's reward
    then differs by exactly -a1 x shift x battery output x dt (the price of charge shifted),
    and the residual's s (what the policy's split is the argmin of) not at all."""
    env_cfg, reward_cfg = _configs()
    veh = resolve_vehicle("prius")
    shift = 0.3
    plain = Runs(veh, head, env_cfg, reward_cfg, 1, None)
    priced = Runs(veh, head, env_cfg, reward_cfg, 1, None, price_oracle=lambda cyc: shift)
    for runs in (plain, priced):
        runs.reset_run(0, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    charged = 0
    for _ in range(len(head) - 1):
        u = rng.uniform(-1, 1, 1)
        assert priced.equivalence()[0] == plain.equivalence()[0]
        r_plain, r_priced = plain.step(u)[0][0], priced.step(u)[0][0]
        np.testing.assert_array_equal(priced.traces[0][priced.index[0]],
                                      plain.traces[0][plain.index[0]])
        row = plain.traces[0][plain.index[0]]
        dt = head.time_s[plain.index[0]] - head.time_s[plain.index[0] - 1]
        a1 = plain.reward.coeffs["a1"]
        assert r_priced - r_plain == pytest.approx(-a1 * shift * row[P.ESS_KW_OUT] * dt,
                                                   abs=1e-9)
        charged += abs(row[P.ESS_KW_OUT]) > 1
    assert charged > 50
    assert priced.state(0)["price_offset"] == shift


def test_the_constant_correction_of_a_shift_is_aecms_at_that_shift(head):
    """u = shift / residual_s_range at every step drives A-ECMS with s0 + shift: with gamma 0
    the hindsight reward's best constant correction is the cycle's own shift."""
    env_cfg, reward_cfg = _configs()
    veh = resolve_vehicle("prius")
    shift = 0.2
    runs = Runs(veh, head, env_cfg, reward_cfg, 1, None)
    runs.reset_run(0, np.random.default_rng(0))
    for _ in range(len(head) - 1):
        runs.step(np.array([shift / env_cfg["residual_s_range"]]))
    direct = {**env_cfg, "policy": "direct"}
    alone = aecms.run_greedy(veh, head, direct, [reward_cfg], [np.array([shift])],
                             candidate_actions(41))[0]
    np.testing.assert_array_equal(runs.traces[0], alone)


def test_hindsight_offset_takes_the_mean_shift_near_the_least_fuel_by_hand(head):
    veh = resolve_vehicle("prius")
    settings = {**aecms.aecms_settings(),
                "hindsight": {"low": -0.4, "high": 0.4, "points": 5, "near_share": 0.002}}
    env_cfg, reward_cfg = aecms.preset_configs(False)
    shifts = np.linspace(-0.4, 0.4, 5)
    fuel, d_soc = [], []
    for shift in shifts:  # one run at a time
        traces = aecms.run_greedy(veh, head, env_cfg, [aecms.aecms_reward(CALIB, reward_cfg)],
                                  [np.array([shift])], candidate_actions(41))
        metrics = batch_metrics(veh, head, traces)
        fuel.append(float(metrics["soc_corrected_fuel_kwh"][0]))
        d_soc.append(float(abs(metrics["final_soc"][0] - metrics["init_soc"][0])))
    fuel, d_soc = np.array(fuel), np.array(d_soc)
    assert len(set(np.round(fuel, 6))) > 2  # the shifts drive differently
    ok = d_soc <= settings["soc_tolerance"]
    assert ok.any()
    near = ok & (fuel <= fuel[ok].min() * 1.002)
    assert aecms.hindsight_offset(veh, head, CALIB, settings) == pytest.approx(
        shifts[near].mean(), abs=1e-12)


def test_the_hindsight_price_needs_aecms_own_reward():
    env_cfg, reward_cfg = _configs()
    veh = resolve_vehicle("prius")
    from hev_rl.env import price_oracle

    with pytest.raises(HevRlError, match="needs reward.equivalence_factor=aecms"):
        price_oracle(veh, {**reward_cfg, "equivalence_factor": "fit"})
    with pytest.raises(HevRlError, match="allowed true, false"):
        price_oracle(veh, {**reward_cfg, "hindsight_price": "yes"})
    assert price_oracle(veh, {**reward_cfg, "hindsight_price": False}) is None


def test_an_actor_on_some_columns_reads_only_those():
    """With every column in order it is the plain agent to the bit (same weights, same
    actions, same update); with some, the others do not move its action."""
    cfg = compose("train", ["experiment=cs"]).agent
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 6)).astype(np.float32)
    import torch

    torch.manual_seed(0)
    plain = DDPG(6, 1, cfg)
    torch.manual_seed(0)
    every = DDPG(6, 1, cfg, actor_columns=range(6))
    np.testing.assert_array_equal(plain.act(obs), every.act(obs))
    torch.manual_seed(0)
    some = DDPG(6, 1, cfg, actor_columns=[4, 5])
    moved = obs.copy()
    moved[:, :4] = rng.normal(size=(64, 4))
    np.testing.assert_array_equal(some.act(obs), some.act(moved))
    assert not np.array_equal(some.act(obs), some.act(obs[:, [0, 1, 2, 3, 5, 4]]))

    from hev_rl.agent.replay import Batch

    batch = Batch(obs, rng.uniform(-1, 1, (64, 1)).astype(np.float32),
                  rng.normal(size=64).astype(np.float32), obs, np.zeros(64, dtype=np.float32),
                  np.ones(64, dtype=np.float32), None, None)
    for agent in (plain, every, some):
        torch.manual_seed(1)  # the same dropout masks
        agent.update(batch)
    np.testing.assert_array_equal(plain.act(obs), every.act(obs))
    np.testing.assert_array_equal(some.act(obs), some.act(moved))


def test_the_residual_advantage_is_the_reward_less_aecms_own_splits(head):
    """env.residual_advantage: each step's reward is the plain reward of the step taken less
    that of u = 0 (A-ECMS's own split) from the same state; 0 where u = 0."""
    env_cfg, reward_cfg = _configs("env.residual_advantage=true")
    veh = resolve_vehicle("prius")
    plain_cfg = {**env_cfg, "residual_advantage": False}
    advantage = Runs(veh, head, env_cfg, reward_cfg, 1, None, price_oracle=lambda cyc: 0.2)
    plain = Runs(veh, head, plain_cfg, reward_cfg, 1, None, price_oracle=lambda cyc: 0.2)
    rng = np.random.default_rng(2)
    for runs in (advantage, plain):
        runs.reset_run(0, np.random.default_rng(0))
    nonzero = 0
    for _ in range(len(head) - 1):
        u = rng.uniform(-1, 1, 1)
        state = plain.state(0)
        own = plain.step(np.zeros(1))[0][0]
        plain.restore(0, state)
        taken = plain.step(u)[0][0]
        gained = advantage.step(u)[0][0]
        assert gained == pytest.approx(taken - own, abs=1e-9)
        nonzero += abs(gained) > 1e-6
    assert nonzero > 10
    advantage.reset_run(0, np.random.default_rng(0))
    assert all(advantage.step(np.zeros(1))[0][0] == 0.0 for _ in range(100))
