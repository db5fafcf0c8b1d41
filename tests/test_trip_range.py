"""reward.trip_range_aware and env.observe_trip_range: a trip the battery covers is priced with
s0 = 0, and the agent sees which trips those are. Checked against the simulation (the estimate
overstates what an all-electric drive draws), by hand (the estimate's formula, the reward) and
on the vehicles the benchmark drives (the i3 covers its trips, the Prius does not)."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from hev_rl.config import compose
from hev_rl.env import PowerSplitEnv
from hev_rl.errors import HevRlError
from hev_rl.reward import battery_covers_trip, trip_electric_kwh
from hev_rl.sim import physics as P
from hev_rl.simulate import resolve_vehicle

# The baseline (reward.electric_baseline, tests/test_electric_baseline.py) off, so that the
# rewards by hand are the price of the battery alone.
RANGE = ("reward.trip_range_aware=true", "env.observe_trip_range=true",
         "reward.electric_baseline=false")
NO_RANGE = ("reward.trip_range_aware=false", "env.observe_trip_range=false",
            "reward.electric_baseline=false")


def _env(vehicle: str, cycle: str, *overrides: str) -> PowerSplitEnv:
    cfg = compose("train", ["experiment=trip", f"vehicle={vehicle}", *overrides])
    return PowerSplitEnv(vehicle, cycle, OmegaConf.to_container(cfg.env, resolve=True),
                         OmegaConf.to_container(cfg.reward, resolve=True))


def _drive_engine_off(env: PowerSplitEnv, steps: int | None = None) -> list[float]:
    rewards, done = [], False
    while not done and (steps is None or len(rewards) < steps):
        _, r, term, trunc, _ = env.step(np.array([-1.0]))
        rewards.append(r)
        done = term or trunc
    return rewards


def test_the_estimate_is_the_drive_power_through_the_motor_and_battery_by_hand():
    veh = resolve_vehicle("i3")
    time_s = np.array([0.0, 1.0, 3.0, 4.0])
    demand_kw = np.array([99.0, 10.0, -20.0, 5.0])  # sample 0 is no step; braking draws nothing
    per_s = [(10.0 / veh.mc_peak_eff + veh.aux_in_kw), veh.aux_in_kw,
             (5.0 / veh.mc_peak_eff + veh.aux_in_kw)]
    expected = (per_s[0] * 1 + per_s[1] * 2 + per_s[2] * 1) / veh.kernel.ess_eff_sqrt / 3600
    assert trip_electric_kwh(veh, time_s, demand_kw) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("vehicle", ["i3", "volt"])
def test_the_estimate_lies_above_what_an_all_electric_drive_draws(vehicle):
    """Driven engine-off (the shield never needed: the motor covers UDDS + HWFET), the battery's
    net output is at most the estimate; and the estimate is not a mere bound (within 1.4 x)."""
    env = _env(vehicle, "udds+hwfet", *NO_RANGE)
    env.reset(seed=0)
    _drive_engine_off(env)
    t = env.traces
    assert t[:, P.FC_KW_IN].max() == 0.0
    drawn_kwh = (t[0, P.ESS_KWH] - t[-1, P.ESS_KWH])
    estimate = trip_electric_kwh(env.vehicle, env.current_cycle.time_s, env.runs.demand_kw[0])
    assert drawn_kwh < estimate < 1.4 * drawn_kwh  # 1.19 (i3), 1.25 (Volt)


def test_the_i3_covers_the_benchmark_trips_the_prius_covers_none_and_start_soc_counts():
    for vehicle, trip, covered in [("i3", "wltp_c3*4", True), ("i3", "wltp_c3*5", True),
                                   ("prius", "wltp_c3*4", False), ("prius", "wltp_c3*3", False),
                                   ("volt", "wltp_c3*3", True), ("volt", "wltp_c3*5", False)]:
        env = _env(vehicle, trip, *RANGE)
        obs, _ = env.reset(seed=0)
        assert bool(env.runs.trip_covered[0]) is covered, (vehicle, trip)
        assert obs[-1] == float(covered)  # the feature the agent sees
    # The same trip from a lower start: the charge left no longer covers it.
    env = _env("i3", "wltp_c3*4", *RANGE)
    env.reset(seed=0, options={"init_soc": 0.5})
    assert not env.runs.trip_covered[0]
    veh, cyc = env.vehicle, env.current_cycle
    need = trip_electric_kwh(veh, cyc.time_s, env.runs.demand_kw[0])
    end = env.runs.reward.trip_end_soc
    assert battery_covers_trip(veh, cyc.time_s, env.runs.demand_kw[0],
                               end + need / veh.ess_max_kwh + 1e-9, end)
    assert not battery_covers_trip(veh, cyc.time_s, env.runs.demand_kw[0],
                                   end + need / veh.ess_max_kwh - 1e-6, end)


def test_a_covered_trip_prices_the_battery_with_the_feedback_alone_by_hand():
    """s = 0 + k (reference - SOC) / window on a covered trip; an uncovered one keeps s0: the
    rewards of the same steps differ by exactly a1 s0 x battery output."""
    steps = 400
    env = _env("i3", "udds+hwfet", *RANGE)
    env.reset(seed=0)
    covered = _drive_engine_off(env, steps)
    plain_env = _env("i3", "udds+hwfet", *NO_RANGE)
    plain_env.reset(seed=0)
    plain = _drive_engine_off(plain_env, steps)
    t = env.traces
    np.testing.assert_array_equal(t, plain_env.traces)  # the same drive
    c = compose("train", ["experiment=trip", "vehicle=i3"]).reward
    s0 = c.equivalence_factor_scale / env.vehicle.fc_peak_eff
    i = np.arange(1, steps + 1)
    dt = np.diff(env.current_cycle.time_s)[:steps]
    np.testing.assert_allclose(np.array(plain) - np.array(covered),
                               -c.a1 * s0 * t[i, P.ESS_KW_OUT] * dt, rtol=1e-9, atol=1e-9)
    assert t[i, P.ESS_KW_OUT].max() > 10  # the battery drove
    # The Prius does not cover udds + hwfet + us06 + hwfet: the option changes nothing there.
    a = _env("prius", "udds+hwfet+us06+hwfet", *RANGE)
    b = _env("prius", "udds+hwfet+us06+hwfet", *NO_RANGE)
    a.reset(seed=0)
    b.reset(seed=0)
    assert not a.runs.trip_covered[0]
    assert _drive_engine_off(a, steps) == _drive_engine_off(b, steps)


def test_the_flag_is_restored_with_a_mid_trip_checkpoint():
    env = _env("i3", "udds+hwfet", *RANGE)
    env.reset(seed=0)
    _drive_engine_off(env, 50)
    state = env.runs.state(0)
    other = _env("i3", "udds+hwfet", *RANGE)
    other.reset(seed=0, options={"init_soc": 0.3})
    assert not other.runs.trip_covered[0]
    other.runs.restore(0, state)
    assert other.runs.trip_covered[0]


@pytest.mark.parametrize(("overrides", "message"), [
    (["reward.trip_range_aware=yes"], "reward.trip_range_aware"),
    (["env.observe_trip_range=1"], "env.observe_trip_range"),
])
def test_bad_range_input_is_a_one_line_error(overrides, message):
    with pytest.raises(HevRlError) as err:
        _env("i3", "udds", *overrides)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_options_need_the_trip_reference():
    cs = ["experiment=cs", "vehicle=i3"]
    for option, message in [("reward.trip_range_aware=true", "needs reward.soc_ref=trip"),
                            ("env.observe_trip_range=true", "needs reward.soc_ref=trip")]:
        cfg = compose("train", [*cs, option])
        with pytest.raises(HevRlError, match=message):
            PowerSplitEnv("i3", "udds", OmegaConf.to_container(cfg.env, resolve=True),
                          OmegaConf.to_container(cfg.reward, resolve=True))
