"""The drivability shield (env.shield): what it changes in the agent's split, and what it leaves.

References: the unshielded loop (ACTION mode) on the same action sequences, the powertrain's own
limits in each row, and FASTSim's rule-based control on US06.
"""

from __future__ import annotations

import numpy as np
import pytest

from hev_rl import simulate
from hev_rl.env import PowerSplitEnv
from hev_rl.errors import HevRlError
from hev_rl.sim import physics as P
from hev_rl.simulate import resolve_cycle, resolve_vehicle

VEHICLES = ["prius", "volt", "cmax", "i3", "sonata"]


def _random_actions(n_steps: int, seed: int) -> np.ndarray:
    """Engine shares with long all-electric stretches: the shield has something to do."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(0.0, 1.0, n_steps)
    actions[rng.uniform(size=n_steps) < 0.6] = 0.0
    return actions


def _first_miss(res) -> int:
    """Index (into rows 1..) of the first step that falls behind the trace; len if none."""
    behind = res.traces[1:, P.MPS_ACH] < res.cycle.speed_mps[1:] - 1e-9
    return int(np.argmax(behind)) if behind.any() else int(behind.size)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("shield", ["fill", "hold"])
def test_shield_leaves_every_step_alone_until_the_split_would_fall_behind(vehicle, shield):
    cyc = resolve_cycle("us06")
    actions = _random_actions(len(cyc) - 1, seed=VEHICLES.index(vehicle))
    raw = simulate(vehicle, cyc, actions, shield="none")
    shielded = simulate(vehicle, cyc, actions, shield=shield)
    k = _first_miss(raw)
    assert k < len(cyc) - 1, "the unshielded split never falls behind: nothing is tested"
    # Rows 0..k (the initial row and the steps before the first miss) are the same to the bit.
    np.testing.assert_array_equal(shielded.traces[: k + 1], raw.traces[: k + 1])
    # At the miss the shield adds engine power unless the engine is at its limit already, and
    # the vehicle gets no further behind.
    got, asked = shielded.traces[k + 1], raw.traces[k + 1]
    if asked[P.FC_KW_OUT] < asked[P.CUR_MAX_FC_KW_OUT] - 1e-9:
        assert got[P.FC_KW_OUT] > asked[P.FC_KW_OUT]
        assert got[P.MPS_ACH] > asked[P.MPS_ACH]
    else:  # the same row, but for the shield's flag (it tried)
        keep = np.arange(P.N_SIGNALS) != P.FC_FORCED_ON
        np.testing.assert_array_equal(got[keep], asked[keep])


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("shield", ["fill", "hold"])
def test_shielded_run_falls_behind_only_with_engine_and_motor_at_their_limits(vehicle, shield):
    for cycle, seed in (("us06", 1), ("wltp_c3", 2)):
        veh = resolve_vehicle(vehicle)
        cyc = resolve_cycle(cycle)
        for init_soc in (veh.max_soc, veh.min_soc + 0.01):
            res = simulate(veh, cyc, _random_actions(len(cyc) - 1, seed), init_soc=init_soc,
                           shield=shield)
            t = res.traces[1:]
            # behind, and at their limits, to the reachable-speed solver's tolerance
            behind = t[:, P.MPS_ACH] < cyc.speed_mps[1:] - 1e-6
            engine_at_limit = t[:, P.FC_KW_OUT] >= t[:, P.CUR_MAX_FC_KW_OUT] - 1e-9
            motor_at_limit = t[:, P.MC_MECH_KW_OUT] >= t[:, P.CUR_MAX_MC_KW_OUT] - 1e-3
            assert behind.any() or cycle == "wltp_c3"
            assert np.all(engine_at_limit[behind] & motor_at_limit[behind]), (cycle, init_soc)
            assert abs(res.energy_audit_error) < 1e-6


def test_hold_keeps_a_shield_started_engine_at_its_efficient_power_for_the_min_on_time():
    """The hold's bookkeeping, re-derived step by step from each row's own limits (a naive
    reference): flag = the shield raised the engine, or a hold goes on; a hold goes on while the
    engine has been on for less than min_fc_time_on - dt, as FASTSim's forced-on engine."""
    veh = resolve_vehicle("prius")
    res = simulate(veh, "us06", 0.0, shield="hold")
    t, dt = res.traces, np.diff(res.cycle.time_s)
    flag, time_on, held_steps, starts = False, 0.0, 0, 0
    for j in range(1, len(t)):
        row = t[j]
        hold = flag and time_on < veh.min_fc_time_on - dt[j - 1]
        raised = (row[P.TRANS_KW_IN_REQ] - row[P.CUR_MAX_MC_KW_OUT] > 0) and row[P.FC_KW_OUT] > 0
        if hold and row[P.TRANS_KW_IN] > 0:
            floor = min(row[P.TRANS_KW_IN_REQ], veh.max_fc_eff_kw, row[P.CUR_MAX_FC_KW_OUT])
            assert row[P.FC_KW_OUT] >= floor - 1e-9, j
            held_steps += 1
        elif not hold and not raised:
            assert row[P.FC_KW_OUT] == 0.0, j  # the agent asked for nothing, nor did the shield
        starts += raised and not flag
        time_on = time_on + dt[j - 1] if row[P.FC_KW_OUT] > 0 or hold else 0.0
        flag = raised or hold
        assert (row[P.FC_FORCED_ON] > 0.5) == flag, j
        assert row[P.FC_TIME_ON_S] == time_on, j
    assert starts >= 2 and held_steps > 2 * (veh.min_fc_time_on - 1) - 10


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_all_electric_split_with_the_hold_follows_us06_like_fastsim_rule(vehicle):
    """FASTSim's rule-based control is the reference for how closely US06 can be followed."""
    rule = simulate(vehicle, "us06", "rule")
    held = simulate(vehicle, "us06", 0.0, shield="hold")
    assert held.max_speed_miss_mps <= rule.max_speed_miss_mps + 0.1
    filled = simulate(vehicle, "us06", 0.0, shield="fill")
    raw = simulate(vehicle, "us06", 0.0, shield="none")
    assert held.max_speed_miss_mps <= filled.max_speed_miss_mps <= raw.max_speed_miss_mps


def test_env_applies_its_shield_and_rejects_unknown_ones():
    cyc = resolve_cycle("us06")
    for shield in ("none", "fill", "hold"):
        env = PowerSplitEnv("prius", cyc, env_cfg={"shield": shield})
        env.reset(seed=0)
        truncated = False
        while not truncated:
            *_, truncated, _ = env.step(np.array([-1.0]))  # engine share 0
        np.testing.assert_array_equal(env.traces, simulate("prius", cyc, 0.0,
                                                           shield=shield).traces)
    with pytest.raises(HevRlError, match="env.shield='always': allowed none, fill, hold"):
        PowerSplitEnv("prius", cyc, env_cfg={"shield": "always"})
    assert PowerSplitEnv("prius", cyc, env_cfg={"shield": False}).runs.mode == P.ACTION
