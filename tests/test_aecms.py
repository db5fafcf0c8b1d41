"""Causal adaptive ECMS (hev_rl/controllers/aecms.py): each step's argmin against a hand
computation, its causality, and a calibration that reads training data only."""

from __future__ import annotations

import numpy as np
import pytest

from hev_rl.controllers.aecms import (
    _with,
    aecms_reward,
    calibrate_cs,
    calibration_cycles,
    run_greedy,
)
from hev_rl.env import PowerSplitEnv
from hev_rl.powersplit.actions import candidate_actions
from hev_rl.resolve import aecms_preset, resolve_cycle, resolve_vehicle
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle

S0, K, KINETIC = 2.4, 20.0, 0.2


def _head(samples: int, name: str = "wltp_head") -> Cycle:
    wltp = resolve_cycle("wltp_c3")
    return Cycle(name, wltp.time_s[:samples], wltp.speed_mps[:samples], wltp.grade[:samples])


def _cs_reward():
    """experiment=cs's environment (checked settings) and its reward at S0, K, KINETIC."""
    preset = aecms_preset(trip=False)
    return preset.env, _with(preset.reward, equivalence_factor=S0, soc_feedback=K,
                             soc_ref_kinetic=KINETIC, equivalence_factor_scale=1.0)


def _hand_s(veh):
    """s at a step by hand, from the row of the state it starts in: s0 + k (target - share x
    kinetic energy in SOC - SOC) / window, the target min_soc + 0.05."""
    target, window = veh.min_soc + 0.05, veh.max_soc - veh.min_soc

    def s_of(row):
        kinetic_soc = (KINETIC * 0.5 * veh.veh_kg * row[P.MPS_ACH] ** 2 / 3.6e6
                       / veh.ess_max_kwh)
        return S0 + K * (target - kinetic_soc - row[P.SOC]) / window

    return s_of


def _hand_argmin(env, veh, cyc, candidates, s_of, charges_of, runs_policy=None):
    """Step the environment `env` along its run, at each step every candidate (the fixed
    engine powers and the shares of the step's demand) stepped on its own from a copy of the
    state, scored by hand as (fc_kw_in + s ess_kw_out) dt + 1e5 x miss + charges_of(row, was_on)
    (the hysteresis's kJ); yields (step, the rows tried, their costs, their costs without the
    charges) and steps on with the least (ties to the first). `runs_policy(u)`: the action the
    environment takes for candidate u (default u itself)."""
    from hev_rl.powersplit.actions import DEMAND_SHARES

    for i in range(1, len(cyc)):
        start = env.get_state()
        row0 = env.traces[-1]
        s = s_of(row0)
        was_on = row0[P.FC_KW_OUT] > 0
        demand = max(env.episodes.next_demand_kw()[0], 0.0)
        tried = [*candidates, *np.minimum(demand * DEMAND_SHARES / veh.fc_max_kw, 1.0)]
        costs, plain, applied = [], [], []
        for u in tried:
            env.set_state(start)
            env.episodes.step(np.array([u]) if runs_policy is None else runs_policy(u))
            row = env.traces[-1]
            dt = cyc.time_s[i] - cyc.time_s[i - 1]
            miss = max(cyc.speed_mps[i] - row[P.MPS_ACH], 0.0)
            base = (row[P.FC_KW_IN] + s * row[P.ESS_KW_OUT]) * dt + 1e5 * miss
            plain.append(base)
            costs.append(base + charges_of(row, was_on))
            applied.append(row.copy())
        yield i, applied, np.array(costs), np.array(plain)
        env.set_state(start)
        env.episodes.step(np.array([tried[int(np.argmin(costs))]]) if runs_policy is None
                          else runs_policy(tried[int(np.argmin(costs))]))


@pytest.mark.parametrize(("start_weight", "stop_weight"), [(1.0, 0.0), (3.0, 0.0), (0.1, 0.3)],
                         ids=["start cost", "start hysteresis", "stop hysteresis"])
def test_each_step_is_the_argmin_of_fuel_plus_s_battery_by_hand(start_weight, stop_weight):
    """On WLTP-C3's first 240 s from below the charge-sustaining start (experiment=cs: load
    shifting, starts priced): at every step, every candidate stepped on its own through a copy
    of the environment (its map and shield), scored as (fc_kw_in + s ess_kw_out) dt,
    s = s0 + k (target - share x kinetic SOC - SOC) / window, plus the hysteresis written out
    here: start_weight x the start's price where it starts the engine, stop_weight x it where it
    stops the engine while the road asks for power; A-ECMS's action is the least of them (ties
    to the first). Each case meets steps whose choice the hysteresis changes."""
    veh = resolve_vehicle("prius")
    cyc = _head(241)
    env, reward_cfg = _cs_reward()
    price = reward_cfg["start_cost_kj"]
    assert price > 0 and env.load_shifting
    candidates = candidate_actions(11)
    low = veh.min_soc + 0.02  # below the target: the engine starts and stops, and charges
    reward_cfg = {**reward_cfg, "start_weight": start_weight, "stop_weight": stop_weight}
    traces = run_greedy(veh, cyc, env, [reward_cfg], [np.zeros(1)], candidates, low)[0]
    env = PowerSplitEnv(veh, cyc, env.config, reward_cfg)
    env.reset(seed=0, options={"init_soc": low})
    s_of = _hand_s(veh)

    def charges_of(row, was_on):
        on = row[P.FC_KW_OUT] > 0
        if on and not was_on:
            return start_weight * price
        if was_on and not on and row[P.TRANS_KW_IN_REQ] > 0:
            return stop_weight * price
        return 0.0

    engine_on = switches = changed = idle = 0
    for i, applied, costs, plain in _hand_argmin(env, veh, cyc, candidates, s_of, charges_of):
        np.testing.assert_array_equal(traces[i], applied[int(np.argmin(costs))],
                                      err_msg=f"step {i}")
        idle += traces[i, P.TRANS_KW_IN_REQ] <= 0  # where the kernel steps one candidate only
        was_on = traces[i - 1, P.FC_KW_OUT] > 0
        engine_on += traces[i, P.FC_KW_OUT] > 0
        switches += (traces[i, P.FC_KW_OUT] > 0) != was_on
        changed += int(np.argmin(costs)) != int(np.argmin(plain))
    assert engine_on > 5 and switches >= 2  # the test meets both sides of the engine's switch
    assert changed >= 1  # and steps where the hysteresis decides
    assert idle >= 10  # and steps where the road asks no power


def test_the_engine_policy_biases_a_ecms_for_or_against_the_engine_by_hand():
    """env.policy=aecms_engine: u = 0 is A-ECMS itself, step for step; a constant u charges
    every candidate that runs the engine u x residual_engine_kj more, on top of A-ECMS's own
    cost (by hand, as above), and u > 0 keeps the engine off in more steps than u < 0."""
    veh = resolve_vehicle("prius")
    cyc = _head(241)
    env_settings, reward_cfg = _cs_reward()
    low = veh.min_soc + 0.02
    config = {**env_settings.config, "policy": "aecms_engine", "residual_engine_kj": 8.0}
    candidates = candidate_actions(int(aecms_preset(False).settings["candidates"]))
    a_ecms = run_greedy(veh, cyc, env_settings, [reward_cfg], [np.zeros(1)], candidates, low)[0]
    on_steps = {}
    for u in (0.0, 0.5, -0.5):
        env = PowerSplitEnv(veh, cyc, config, reward_cfg)
        env.reset(seed=0, options={"init_soc": low})
        for _ in range(1, len(cyc)):
            env.step(np.array([u]))
        traces = np.array(env.traces)
        if u == 0.0:
            np.testing.assert_array_equal(traces, a_ecms)
        on_steps[u] = int((traces[:, P.FC_KW_OUT] > 0).sum())
    assert on_steps[0.5] < on_steps[0.0] < on_steps[-0.5]

    # by hand: u = 0.5 is A-ECMS's argmin with 4 kJ on every engine-on candidate
    from hev_rl.powersplit.reward import switch_charges_kj

    start_kj, stop_kj = switch_charges_kj(reward_cfg)
    direct = {**env_settings.config, "policy": "direct"}
    env = PowerSplitEnv(veh, cyc, direct, reward_cfg)
    env.reset(seed=0, options={"init_soc": low})
    s_of = _hand_s(veh)

    def charges_of(row, was_on):
        on = row[P.FC_KW_OUT] > 0
        kj = 0.5 * 8.0 if on else 0.0
        if on and not was_on:
            kj += start_kj
        elif was_on and not on and row[P.TRANS_KW_IN_REQ] > 0:
            kj += stop_kj
        return kj

    biased = PowerSplitEnv(veh, cyc, config, reward_cfg)
    biased.reset(seed=0, options={"init_soc": low})
    for _, applied, costs, _ in _hand_argmin(env, veh, cyc, candidates, s_of, charges_of):
        biased.step(np.array([0.5]))
        np.testing.assert_array_equal(biased.traces[-1], applied[int(np.argmin(costs))])


def test_the_engine_policys_soc_band_lets_u_only_push_the_charge_back():
    """env.residual_soc_band: beyond the band around A-ECMS's reference (by hand: min_soc + 0.05
    less the kinetic share, as `_hand_s`), u < 0 (the engine pulled on) counts as 0 above it and
    u > 0 (held off) below it; inside it, or pushing back, u is taken as it is. The banded run
    equals, step for step, an unbanded one given that u by hand."""
    veh = resolve_vehicle("prius")
    cyc = _head(241)
    env_settings, reward_cfg = _cs_reward()
    band, target = 0.01, veh.min_soc + 0.05
    free = {**env_settings.config, "policy": "aecms_engine", "residual_engine_kj": 8.0}
    banded = {**free, "residual_soc_band": band}

    def shortfall(row):
        kinetic_soc = KINETIC * 0.5 * veh.veh_kg * row[P.MPS_ACH] ** 2 / 3.6e6 / veh.ess_max_kwh
        return target - kinetic_soc - row[P.SOC]

    held = taken = 0
    for init_soc, u in ((target + 0.015, -0.5), (target - 0.015, 0.5), (target + 0.015, 0.5)):
        guarded, by_hand, unguarded = (PowerSplitEnv(veh, cyc, c, reward_cfg)
                                       for c in (banded, free, free))
        for env in (guarded, by_hand, unguarded):
            env.reset(seed=0, options={"init_soc": init_soc})
        for _ in range(1, len(cyc)):
            gap = shortfall(by_hand.traces[-1])
            pushes_away = (gap < -band and u < 0) or (gap > band and u > 0)
            held += pushes_away
            taken += not pushes_away
            guarded.step(np.array([u]))
            by_hand.step(np.array([0.0 if pushes_away else u]))
            unguarded.step(np.array([u]))
        np.testing.assert_array_equal(np.array(guarded.traces), np.array(by_hand.traces))
        if u < 0:  # held back, the pull on the engine charges the battery less
            assert guarded.traces[-1][P.SOC] < unguarded.traces[-1][P.SOC]
    assert held > 20 and taken > 20  # the test meets both sides of the band's edge


def test_it_never_reads_the_trace_beyond_the_shields_look_ahead():
    """Two cycles equal for their first 300 samples and apart after: the same actions until the
    shield's look-ahead (6 s) first sees the difference."""
    veh = resolve_vehicle("prius")
    env, reward_cfg = _cs_reward()
    reward_cfg = {**reward_cfg, "start_cost_kj": 0.0}  # the engine runs on both sides of 300 s
    same = _head(500, "a")
    speed = same.speed_mps.copy()
    speed[300:] *= 0.5
    other = Cycle("b", same.time_s, speed, same.grade)
    runs = []
    for cyc in (same, other):
        shares = np.zeros((1, len(cyc)))
        # from below the target, so that the engine runs after 300 s too
        run_greedy(veh, cyc, env, [reward_cfg], [np.zeros(1)], candidate_actions(41),
                   veh.min_soc + 0.02, shares)
        runs.append(shares[0])
    ahead = int(env.shield_ahead_s)
    np.testing.assert_array_equal(runs[0][:300 - ahead - 1], runs[1][:300 - ahead - 1])
    assert not np.array_equal(runs[0][300:], runs[1][300:])


def test_the_calibrations_crops_are_windows_of_the_training_cycle_that_end_at_a_stop():
    """Every benchmark cycle ends at a standstill; a crop that ends at speed would read the
    kinetic reference's low SOC there as a deficit (docs/hybrids.md, "Results"). The crops are
    windows of WLTP-C3 (training data), each ending at its last stop."""
    from hev_rl.resolve import aecms_settings

    wltp = resolve_cycle("wltp_c3")
    cycles = calibration_cycles(wltp, aecms_settings())
    assert len(cycles) == 1 + aecms_settings()["variants"]["count"]
    for crop in cycles[1:]:
        assert crop.speed_mps[-1] == 0.0 and crop.speed_mps.max() > 0.0, crop.name
        n = len(crop)
        assert any(np.array_equal(wltp.speed_mps[k:k + n], crop.speed_mps)
                   for k in range(len(wltp) - n + 1)), crop.name


@pytest.mark.slow  # 8-11 s: kept out of the 4-minute default run (two cores, another job beside)
def test_the_calibration_reads_the_training_cycle_and_crops_of_it_only(quick_aecms, capsys):
    """The calibration's cycles are WLTP-C3 and windows of it; the setting kept ends within the
    tolerance on each, and its s0 is the one its fit rule gives on WLTP-C3. It shows its
    progress (a minute or more at the defaults) over all its steps."""
    wltp = resolve_cycle("wltp_c3")
    cycles = calibration_cycles(wltp, quick_aecms)
    assert cycles[0] is not None and np.array_equal(cycles[0].speed_mps, wltp.speed_mps)
    for crop in cycles[1:]:
        starts = [k for k in range(len(wltp) - len(crop) + 1)
                  if np.array_equal(wltp.speed_mps[k:k + len(crop)], crop.speed_mps)]
        assert starts, crop.name  # a window of the training cycle, nothing else
    veh = resolve_vehicle("prius")
    capsys.readouterr()
    preset = aecms_preset(False, quick_aecms)
    calib = calibrate_cs(veh, preset, wltp)
    stages = 2 if preset.reward["start_cost_kj"] else 1
    steps = stages * (2 * (len(wltp) - 1) + sum(len(c) - 1 for c in cycles))
    shown = capsys.readouterr().err
    assert "calibrating A-ECMS for 2017 Prius Prime" in shown and f" 0/{steps} " in shown
    assert calib.variants_worst_d_soc <= quick_aecms["soc_tolerance"]
    assert abs(calib.fit_d_soc) <= quick_aecms["soc_tolerance"]
    # its reward (s0, k, kinetic share and the hysteresis's weights) rerun on WLTP-C3
    traces = run_greedy(veh, wltp, preset.env, [aecms_reward(calib, preset.reward)],
                        [np.zeros(1)], candidate_actions(41))[0]
    assert traces[-1, P.SOC] - traces[0, P.SOC] == pytest.approx(calib.fit_d_soc, abs=1e-12)


def test_the_residual_presets_reward_is_a_ecms_calibrated_cost(quick_aecms, short_cycle,
                                                                tmp_path, monkeypatch):
    """`reward.equivalence_factor=aecms` (experiment=cs_residual) reaches the env's core as the
    calibration's numbers, for the env and its vector form alike; the core given it unresolved
    says so in one line."""
    from omegaconf import OmegaConf

    from hev_rl import resolve
    from hev_rl.config import compose
    from hev_rl.env import PowerSplitVectorEnv
    from hev_rl.errors import HevRlError
    from hev_rl.powersplit.setup import Setup

    monkeypatch.setenv("HEV_RL_CACHE", str(tmp_path))
    cfg = compose("train", ["experiment=cs_residual"])
    env_cfg, reward_cfg = (OmegaConf.to_container(cfg.env), OmegaConf.to_container(cfg.reward))
    assert reward_cfg["equivalence_factor"] == "aecms"
    # a calibration grid off the preset's own k and kinetic share, so that each must be taken
    # (fitted on a 200 s cycle, one crop of it: the plumbing, at a second's cost)
    grid = {**quick_aecms, "soc_feedback_grid": [reward_cfg["soc_feedback"] + 7.0],
            "soc_ref_kinetic_grid": [reward_cfg["soc_ref_kinetic"] + 0.1],
            "fit_cycle": str(short_cycle), "variants": {**quick_aecms["variants"], "count": 1}}
    monkeypatch.setattr(resolve, "aecms_settings", lambda: grid)
    veh, head = resolve_vehicle("prius"), _head(120)
    calib = resolve.aecms_calibration(veh, trip=False)
    assert calib.soc_feedback != reward_cfg["soc_feedback"]
    assert calib.soc_ref_kinetic != reward_cfg["soc_ref_kinetic"]
    for env in (PowerSplitEnv(veh, head, env_cfg, reward_cfg),
                PowerSplitVectorEnv(2, veh, head, env_cfg, reward_cfg)):
        coeffs = env.episodes.reward.coeffs
        assert coeffs["equivalence_factor"] == calib.equivalence_factor
        assert coeffs["soc_feedback"] == calib.soc_feedback
        assert coeffs["soc_ref_kinetic"] == calib.soc_ref_kinetic
        assert coeffs["equivalence_factor_scale"] == 1.0
    with pytest.raises(HevRlError, match="resolve the reward with hev_rl.resolve.resolve_env"):
        Setup.build(veh, head, resolve.env_settings(env_cfg),
                    resolve.group_defaults("reward", reward_cfg), 2)


def test_a_cached_calibration_is_keyed_on_the_presets_environment():
    """The calibration runs in experiment=cs's (or trip's) environment: a change of the preset
    (its shield, say), of its reward, of the settings or of the fit cycle must not reuse a
    calibration made with another."""
    from dataclasses import replace

    from hev_rl.controllers.aecms import cache_key
    from hev_rl.resolve import env_settings

    veh = resolve_vehicle("prius")
    preset = aecms_preset(False)
    wltp = resolve_cycle("wltp_c3")
    key = cache_key(veh, preset, wltp)
    assert cache_key(veh, aecms_preset(False), wltp) == key
    assert cache_key(veh, replace(preset, trip=True), wltp) != key
    other_shield = "hold" if preset.env.shield != "hold" else "fill"
    moved = replace(preset, env=env_settings({**preset.env.config, "shield": other_shield}))
    assert cache_key(veh, moved, wltp) != key
    assert cache_key(veh, replace(preset, reward={**preset.reward, "soc_feedback": 7.0}),
                     wltp) != key
    assert cache_key(veh, replace(preset, settings={**preset.settings, "candidates": 21}),
                     wltp) != key
    assert cache_key(veh, preset, _head(600)) != key


def test_the_calibration_shows_its_progress_over_every_step(quick_aecms, short_cycle, capsys):
    """A minute or more per vehicle at the defaults, so it says what it is doing and how far it
    is: a bar over every step it takes (two passes on the fit cycle, one on each variant)."""
    settings = {**quick_aecms, "variants": {**quick_aecms["variants"], "count": 1}}
    fit = resolve_cycle(str(short_cycle))
    cycles = calibration_cycles(fit, settings)
    capsys.readouterr()
    preset = aecms_preset(False, settings)
    calibrate_cs(resolve_vehicle("prius"), preset, fit)
    # two passes on the fit cycle, one on each variant; where starts cost, all that again for
    # the hysteresis (s0 refitted for each pair of weights)
    stages = 2 if preset.reward["start_cost_kj"] else 1
    steps = stages * (2 * (len(cycles[0]) - 1) + sum(len(c) - 1 for c in cycles))
    shown = capsys.readouterr().err
    assert "calibrating A-ECMS for 2017 Prius Prime (once; kept in" in shown
    assert f" 0/{steps} " in shown


@pytest.mark.parametrize("bracket, side", [((4.0, 6.0), "below"), ((0.5, 1.2), "above")])
def test_the_fit_extends_its_s0_bracket_where_the_soc_does_not_cross_its_goal(
        quick_aecms, short_cycle, bracket, side):
    """s0 is fitted inside [s0_low, s0_high] where the fit rule's SOC crosses its goal there;
    where it does not (the Yaris Hybrid on real days needed s0 < 1.5), the grid is extended to
    s0_extended on that side. A bracket that misses the Prius's s0 on UDDS's first 200 s (about
    2.4-2.6) on one side: extended, the s0 kept lies beyond it and its end SOC is closer to the
    start than the best the bracket alone reaches, which sits at its edge."""
    fit = resolve_cycle(str(short_cycle))
    veh = resolve_vehicle("prius")
    base = {**quick_aecms, "variants": {**quick_aecms["variants"], "count": 1},
            "s0_low": bracket[0], "s0_high": bracket[1]}
    extended = calibrate_cs(veh, aecms_preset(False, {**base, "s0_extended": [0.5, 12.0]}), fit)
    alone = calibrate_cs(veh, aecms_preset(False, {**base, "s0_extended": list(bracket)}), fit)
    if side == "below":
        assert alone.equivalence_factor >= bracket[0] > extended.equivalence_factor >= 0.5
    else:
        assert alone.equivalence_factor <= bracket[1] < extended.equivalence_factor <= 12.0
    assert abs(extended.fit_d_soc) < abs(alone.fit_d_soc)
    assert abs(extended.fit_d_soc) <= quick_aecms["soc_tolerance"]


def test_where_no_setting_holds_the_soc_tolerance_it_is_widened_and_fuel_decides():
    """Of the settings ending within the tolerance on every calibration cycle, the least
    relative fuel; where none does, the tolerance is soc_tolerance_widening x the least worst
    miss, and fuel decides within it (not the least miss alone, whatever its fuel)."""
    from hev_rl.controllers.aecms import _least_within_tolerance

    settings = {"soc_tolerance": 0.02, "soc_tolerance_widening": 1.25}
    fuel = np.array([[1.00, 1.10, 1.02, 0.98],    # cycles x settings, kWh
                     [2.00, 2.30, 2.10, 1.90]])
    held = np.array([[0.010, 0.001, -0.015, 0.030],
                     [-0.012, 0.002, 0.019, 0.001]])
    i, relative, worst = _least_within_tolerance(fuel, held, settings)
    assert i == 0  # setting 3 is cheaper but misses by 0.03
    assert relative[1] == pytest.approx((1.10 / 0.98 + 2.30 / 1.90) / 2)
    assert worst.tolist() == pytest.approx([0.012, 0.002, 0.019, 0.030])
    # nothing within 0.02: the least worst miss is 0.024 (setting 1), so fuel decides within
    # 0.03: setting 0 (0.025) first; without it, setting 2 (0.028) before setting 1; setting 3
    # (0.031) is out
    missed = np.array([[0.025, 0.024, -0.028, 0.031],
                       [-0.021, 0.010, 0.005, 0.001]])
    i, _, worst = _least_within_tolerance(fuel, missed, settings)
    assert i == 0 and worst[0] == pytest.approx(0.025)
    i, _, _ = _least_within_tolerance(fuel[:, 1:], missed[:, 1:], settings)
    assert i == 1  # setting 2 of the original columns
    i, _, _ = _least_within_tolerance(fuel, missed, {**settings, "soc_tolerance_widening": 1.0})
    assert i == 1  # no widening: only the least miss itself is within
    # one setting within 0.02 (0.018): no widening, though 1.25 x 0.018 would take in the
    # cheaper setting 3 (0.021)
    near = np.array([[0.018, 0.030, 0.040, 0.021],
                     [0.001, 0.001, 0.001, 0.001]])
    i, _, _ = _least_within_tolerance(fuel, near, settings)
    assert i == 0


def test_configs_stepped_together_are_each_config_stepped_alone():
    """run_greedy prices each config's runs with its own reward (its s0, k, kinetic share):
    three configs in one batch, one of them with no runs (a grid extended for the others only),
    give each config's traces as it gives them run alone."""
    veh, cyc = resolve_vehicle("prius"), _head(300)
    env, reward = _cs_reward()
    cfgs = [reward, _with(reward, soc_feedback=5.0, soc_ref_kinetic=0.6),
            _with(reward, equivalence_factor=1.9)]
    offsets = [np.array([0.0, -0.3]), np.array([]), np.array([0.2, 0.0, 0.4])]
    candidates = candidate_actions(11)
    together = run_greedy(veh, cyc, env, cfgs, offsets, candidates)
    alone = [run_greedy(veh, cyc, env, [c], [o], candidates)
             for c, o in zip(cfgs, offsets, strict=True) if o.size]
    # equal on this machine to the bit; a tolerance far below any slicing error, for other CPUs
    np.testing.assert_allclose(together, np.concatenate(alone), rtol=1e-12, atol=1e-12)
    # the configs differ where it counts: the last one's s0 moves its SOC
    assert np.abs(alone[0][0, -1, P.SOC] - alone[1][1, -1, P.SOC]) > 1e-4
