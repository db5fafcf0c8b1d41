"""The problem as hybrids pose it: engine starts counted and priced, load-point shifting (the
engine charging the battery), the DP over (SOC, engine on/off) against brute force, and the
engine's state in the observation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hev_rl.benchmarks import optimal
from hev_rl.env import PowerSplitEnv
from hev_rl.optimal import solve
from hev_rl.optimal.problem import make_problem
from hev_rl.resolve import optimal_settings, resolve_cycle, resolve_vehicle
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.drive import (
    batch_metrics,
    drive_cycle,
    energy_audit,
    engine_starts,
    result_from_traces,
    scored_fuel_kwh,
)


def _rows(engine_kw: list[float]) -> np.ndarray:
    rows = np.zeros((len(engine_kw), P.N_SIGNALS))
    rows[:, P.FC_KW_OUT] = engine_kw
    return rows


@pytest.mark.parametrize(("engine_kw", "starts"), [
    ([0, 0, 0, 0], 0),
    ([0, 5, 5, 0], 1),              # on in step 1: the engine was off before the first step
    ([0, 5, 0, 5, 0, 0, 3], 3),     # every off-to-on counts
    ([0, 5, 5, 5, 5], 1),           # a long run is one start
    ([0, 0, 1e-9, 0, 2], 2),        # any power is on
])
def test_starts_are_the_steps_whose_engine_gives_power_after_one_that_gave_none(engine_kw,
                                                                               starts):
    assert int(engine_starts(_rows(engine_kw))) == starts
    assert engine_starts(np.stack([_rows(engine_kw)] * 2)).tolist() == [starts, starts]


def test_a_drive_counts_its_starts_on_time_and_the_starts_price_as_its_own_term():
    """Engine on for steps 3-5 and 8-9 of a gentle trace (engine kW actions): two starts,
    five steps of engine-on time; the start cost adds to the SOC-corrected fuel, and fuel_kwh
    stays FASTSim's."""
    veh = resolve_vehicle("prius")
    cyc = Cycle("steady", np.arange(12.0), np.r_[0.0, 2.0, 4.0, np.full(9, 5.0)], np.zeros(12))
    actions = np.zeros(12)
    actions[[3, 4, 5, 8, 9]] = 20.0
    traces = drive_cycle(veh, cyc, 0.4, P.ACTION | P.ENGINE_KW, actions)
    on = traces[0, :, P.FC_KW_OUT] > 0
    assert on.tolist() == [i in (3, 4, 5, 8, 9) for i in range(12)]
    res = result_from_traces(veh, cyc, "pattern", traces)
    assert res.engine_starts == 2 and res.engine_on_s == 5.0
    assert res.starts_per_km == pytest.approx(2 / res.distance_km)
    assert scored_fuel_kwh(res, 36.0) == pytest.approx(res.soc_corrected_fuel_kwh + 2 * 0.01)
    assert scored_fuel_kwh(res, 0.0) == res.soc_corrected_fuel_kwh
    assert res.fuel_kwh == pytest.approx(float((traces[0, :, P.FC_KW_IN] * cyc.dt_s).sum()) / 3600)


def test_the_engine_charges_the_battery_within_the_motors_and_the_batterys_limits():
    """Load-point shifting: the engine asked for its whole rating at a low road demand gives
    what the wheels and the battery can take, the surplus charging the battery; the energy
    balance closes; with shares the engine never gives more than the road asks."""
    veh = resolve_vehicle("prius")
    cyc = resolve_cycle("udds")
    full = np.full(len(cyc), veh.fc_max_kw)
    traces = drive_cycle(veh, cyc, 0.3, P.SHIELD_FILL | P.ENGINE_KW, full)[0]
    moving = traces[1:, P.TRANS_KW_IN_REQ] > 0
    charging = traces[1:, P.MC_MECH_KW_OUT] < 0
    assert (moving & charging).sum() > 100  # the engine above the road's demand, often
    assert traces[-1, P.SOC] > 0.3 + 0.05
    assert np.all(traces[:, P.FC_KW_OUT] <= traces[:, P.CUR_MAX_FC_KW_OUT] + 1e-9)
    assert np.all(-traces[1:, P.ESS_KW_OUT] <= traces[1:, P.CUR_MAX_ESS_CHG_KW] + 1e-9)
    assert np.all(traces[:, P.SOC] <= veh.max_soc + 1e-12)
    assert abs(float(energy_audit(veh, cyc, traces[None])[0])) < 1e-9
    assert batch_metrics(veh, cyc, traces[None])["max_speed_miss_mps"][0] < 1e-9
    shares = drive_cycle(veh, cyc, 0.3, P.SHIELD_FILL, np.ones(len(cyc)))[0]
    assert np.all(shares[1:, P.FC_KW_OUT] <= np.maximum(shares[1:, P.TRANS_KW_IN], 0) + 1e-9)


def _tiny() -> Cycle:
    """Five steps: a launch, a cruise, a slowdown and a second push: a start is a choice."""
    speed = np.array([0.0, 4.0, 7.0, 7.0, 5.0, 7.0])
    return Cycle("tiny", np.arange(6.0), speed, np.zeros(6))


def _brute_force(problem) -> float:
    """The least DP cost (fuel + starts x price + the end SOC's price and penalty, kJ) over
    every sequence of the problem's actions, each simulated on the loop."""
    veh, cyc = problem.vehicle, problem.cycle
    steps = range(1, len(cyc))
    best = np.inf
    for choice in itertools.product(range(problem.actions.shape[1]), repeat=len(cyc) - 1):
        actions = np.zeros(len(cyc))
        for i, k in zip(steps, choice, strict=True):
            actions[i] = problem.actions[i, k]
        traces = drive_cycle(veh, cyc, problem.init_soc, problem.mode, actions)
        fuel_kj = float((traces[0, :, P.FC_KW_IN] * cyc.dt_s).sum())
        miss = float(np.maximum(cyc.speed_mps - traces[0, :, P.MPS_ACH], 0).sum())
        cost = (fuel_kj + float(engine_starts(traces)[0]) * problem.settings.start_cost_kj
                + problem.settings.speed_miss_kj_per_mps * miss
                + float(problem.terminal_kj(traces[0, -1, P.SOC])))
        best = min(best, cost)
    return best


@pytest.mark.parametrize("start_cost_kj", [0.0, 30.0, 300.0])
def test_the_dp_over_soc_and_engine_state_finds_the_brute_forces_optimum(start_cost_kj):
    """Every sequence of 5 actions over 5 steps (5^5 runs) against the DP with the engine's
    state, on a SOC grid fine enough that interpolation does not matter: the same least cost,
    and a dearer start buys fewer starts."""
    veh = resolve_vehicle("prius")
    settings = optimal_settings(load_shifting=True, start_cost_kj=start_cost_kj,
                                action_points=3, soc_points=4000, lookahead_steps=0,
                                backward_passes=1)
    problem = make_problem(veh, _tiny(), veh.min_soc + 0.05, settings)
    assert problem.engine_state and problem.actions.shape == (6, 5)
    dp = solve(replace_prices(problem), "dp")
    best_kj = _brute_force(replace_prices(problem))
    assert dp.cost_kwh * 3600 == pytest.approx(best_kj, rel=2e-4)
    assert dp.cost_kwh * 3600 >= best_kj - 1e-6


def replace_prices(problem):
    """The problem with its end SOC's prices fixed (the nominal ones), so that DP and brute
    force price the end alike (the DP settles them on its own run otherwise)."""
    from dataclasses import replace

    from hev_rl.sim.drive import nominal_soc_prices

    return replace(problem, soc_prices=nominal_soc_prices(problem.vehicle))


def test_the_dp_refines_while_its_runs_get_cheaper_and_keeps_the_cheapest():
    """Refining passes fix the ramps where the last run had them, so their runs need not get
    cheaper in turn: on this crop the second pass's run is the cheapest and the third's dearer.
    The DP stops there, keeps the second, and its actions, re-simulated, cost what that pass's
    forward run did. Refining also stops once the cheapest run is within refine_gap of the
    relaxed pass's estimate (the lower bound)."""
    from dataclasses import replace

    from hev_rl.optimal.dp import solve_dp
    from hev_rl.sim.drive import nominal_soc_prices

    veh, udds = resolve_vehicle("prius"), resolve_cycle("udds")
    crop = Cycle("udds_700", udds.time_s[:700], udds.speed_mps[:700], udds.grade[:700])
    settings = optimal_settings(load_shifting=True, soc_points=800, action_points=21,
                                backward_passes=5, refine_gap=0.0)
    problem = make_problem(veh, crop, "cs", settings)
    problem = replace(problem, soc_prices=nominal_soc_prices(veh))
    dp = solve_dp(problem)
    costs = dp.pass_forward_kj
    assert dp.backward_passes == len(costs) == 3
    assert costs[1] < costs[0] and costs[2] > costs[1]
    assert dp.kept_pass == 2 and dp.forward_cost_kj == costs[1]
    assert dp.bound_kj < min(costs)
    result = solve(problem, "dp")
    assert result.cost_kwh * 3600 == pytest.approx(costs[1], rel=1e-9)
    assert result.summary()["dp_kept_pass"] == 2 and result.backward_passes == 3
    assert result.summary()["dp_bound_kwh"] * 3600 == pytest.approx(dp.bound_kj, rel=1e-12)
    one = solve_dp(replace(problem, settings=replace(settings, backward_passes=1)))
    assert one.pass_forward_kj == costs[:1] and one.forward_cost_kj == costs[0]

    def passes(refine_gap: float) -> tuple[float, ...]:
        return solve_dp(replace(problem, settings=replace(settings, refine_gap=refine_gap))
                        ).pass_forward_kj

    gap_first, gap_best = costs[0] / dp.bound_kj - 1, costs[1] / dp.bound_kj - 1
    assert passes(1.01 * gap_first) == costs[:1]
    assert passes(0.5 * (gap_first + gap_best)) == costs[:2]


def test_a_dearer_start_makes_the_dp_start_less_and_its_optimum_is_the_scored_metric():
    from hev_rl.sim.cycle import crop_cycle

    veh, cyc = resolve_vehicle("prius"), crop_cycle(resolve_cycle("udds"), 0, 500, "udds500")
    runs = {price: optimal(veh, cyc, "dp", "cs", load_shifting=True, start_cost_kj=price)
            for price in (0.0, 30.0, 120.0)}
    starts = [runs[p].engine_starts for p in (0.0, 30.0, 120.0)]
    assert starts[0] > starts[1] > starts[2]
    for price, res in runs.items():
        assert res.objective == ("scored_fuel_kwh" if price else "soc_corrected_fuel_kwh")
        assert res.metrics["scored_fuel_kwh"] == pytest.approx(scored_fuel_kwh(res, price))
        assert abs(res.final_soc - res.init_soc) <= 0.001 + 1e-9


def test_the_engines_state_is_in_the_observation():
    env = PowerSplitEnv("prius", "udds", {"action_map": "engine_kw", "load_shifting": True,
                                          "observe_engine": True, "init_soc": "cs"})
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6,) and obs[4] == 0.0 and obs[5] == 0.0
    seen_on = 0
    for i in range(1, 80):
        obs, *_ = env.step(np.array([0.5 if 20 <= i < 60 else -1.0]))
        row = env.traces[-1]
        on = row[P.FC_KW_OUT] > 0
        assert obs[4] == (1.0 if on else 0.0)
        assert obs[5] == pytest.approx(min(row[P.FC_TIME_ON_S] / 30.0, 1.0) if on else 0.0)
        seen_on += on
    assert seen_on > 10 and env.observation_space.contains(obs)
