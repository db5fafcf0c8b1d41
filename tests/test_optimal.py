"""The optimal benchmarks: DP against brute force, ECMS charge balance, DP against the rule,
the forward re-simulation against the DP's estimate, bad input, and `hev-rl optimal` end to end."""

from __future__ import annotations

import itertools
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hev_rl import simulate
from hev_rl.benchmarks import optimal, solve
from hev_rl.cli import app
from hev_rl.errors import HevRlError
from hev_rl.optimal import dp as dp_module
from hev_rl.optimal.problem import make_problem
from hev_rl.resolve import optimal_settings as default_settings
from hev_rl.resolve import resolve_cycle
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.drive import METRIC_KEYS, batch_metrics, drive_cycle, nominal_soc_prices
from hev_rl.sim.vehicle import load_vehicle

runner = CliRunner()
PRIUS_DB_ID = 12
# A short launch: 6 steps, up to 11 m/s.
LAUNCH = Cycle("launch", np.arange(7.0), np.array([0.0, 2.0, 5.0, 8.0, 10.0, 11.0, 11.0]),
               np.zeros(7))


def brute_force_kwh(problem) -> float:
    """The least cost over every action sequence of the grid, each simulated on the loop: the
    step costs (CD: fuel + battery output; CS: fuel) plus the miss penalty and the terminal
    cost (CS: the end SOC at the problem's fixed prices, and the band's penalty)."""
    n_steps = len(problem.cycle) - 1
    sequences = np.array(list(itertools.product(problem.actions, repeat=n_steps)))
    starts = np.full(len(sequences), problem.init_soc)
    traces = drive_cycle(problem.vehicle, problem.cycle, starts, P.ACTION, sequences)
    metrics = batch_metrics(problem.vehicle, problem.cycle, traces)
    miss_mps = np.maximum(problem.cycle.speed_mps - traces[..., P.MPS_ACH], 0.0).sum(axis=1)
    step_metric = "fuel_kwh" if problem.charge_sustaining else "total_kwh"
    cost_kj = (metrics[step_metric] * 3600
               + problem.settings.speed_miss_kj_per_mps * miss_mps
               + problem.terminal_kj(traces[:, -1, P.SOC]))
    return float(cost_kj.min()) / 3600


@pytest.mark.parametrize(
    ("overrides", "init_soc"),
    [
        # A motor too small to launch alone: in CD the engine must help, at the least cost.
        ({"mc_max_kw": 15.0}, None),
        # Charge sustaining: all-electric would end 0.003 below the start, outside cs_soc_tol.
        ({}, 0.3),
    ],
    ids=["cd-small-motor", "cs"],
)
def test_dp_matches_brute_force_when_no_ramp_limit_binds(overrides, init_soc):
    """With instant engine and motor response the relaxed backward pass is exact, so the DP
    must find the brute-force optimum. Its estimate differs only by SOC interpolation, which
    the narrow band (small margin) keeps fine; at the CS terminal cost's kink it errs high."""
    veh = load_vehicle(PRIUS_DB_ID, {"fc_sec_to_peak_pwr": 1e-3, "mc_sec_to_peak_pwr": 1e-3,
                                     **overrides})
    settings = default_settings(soc_points=2000, action_points=5, soc_band_margin=1e-3)
    problem = make_problem(veh, LAUNCH, init_soc, settings)
    if problem.charge_sustaining:  # fixed end-SOC prices, so that brute force knows the cost
        problem = replace(problem, soc_prices=nominal_soc_prices(veh))
    best_kwh = brute_force_kwh(problem)
    result = solve(problem, "dp")
    assert result.cost_kwh == pytest.approx(best_kwh, rel=1e-6)
    assert result.estimate_kwh == pytest.approx(best_kwh, rel=2e-3)
    assert result.estimate_kwh >= best_kwh * (1 - 1e-6)
    assert result.max_speed_miss_mps == 0


def test_dp_with_ramp_limits_is_bracketed_by_brute_force():
    """With the Prius's real ramp limits the forward pass is one of the sequences (never below
    the brute-force optimum) and the relaxed estimate is a lower bound."""
    veh = load_vehicle(PRIUS_DB_ID, {"mc_max_kw": 15.0})
    problem = make_problem(veh, LAUNCH, None, default_settings(soc_points=2000, action_points=5))
    best_kwh = brute_force_kwh(problem)
    result = solve(problem, "dp")
    simulated_kwh = result.cost_kwh
    assert best_kwh <= simulated_kwh * (1 + 1e-12)
    assert result.estimate_kwh <= best_kwh * (1 + 1e-4)
    assert simulated_kwh == pytest.approx(best_kwh, rel=0.02)


@pytest.fixture(scope="module")
def prius_hwfet_cs():
    """DP at the default grid, charge sustaining, and the rule from the same start."""
    init_soc = 0.3
    return optimal("prius", "hwfet", "dp", init_soc), simulate("prius", "hwfet", "rule", init_soc)


def test_dp_beats_the_rule_charge_sustaining(prius_hwfet_cs):
    dp, rule = prius_hwfet_cs
    assert dp.max_speed_miss_mps == 0
    assert abs(dp.final_soc - dp.init_soc) <= default_settings().cs_soc_tol
    # The rule does not end at its start SOC: compare fuel corrected for the SOC change.
    assert dp.soc_corrected_fuel_kwh < rule.soc_corrected_fuel_kwh
    assert dp.penalty_kwh == 0


def test_forward_resimulation_matches_the_dp_estimate(prius_hwfet_cs):
    dp, _ = prius_hwfet_cs
    assert dp.objective == "soc_corrected_fuel_kwh"
    assert dp.objective_kwh == dp.soc_corrected_fuel_kwh
    assert abs(dp.estimate_gap) < 0.005
    # The reported figures are the loop's: the actions re-simulated give the same traces.
    again = simulate("prius", "hwfet", dp.actions[1:], init_soc=dp.init_soc)
    np.testing.assert_array_equal(again.traces, dp.traces)


@pytest.mark.parametrize(("db_id", "init_soc", "engine_state"), [
    (PRIUS_DB_ID, None, False), (PRIUS_DB_ID, 0.26, False), (PRIUS_DB_ID, 0.26, True),
    (36, 0.27, False), (36, 0.6, True), (36, 0.93, True), (35, 0.41, True), (35, 0.79, True),
    (35, 0.41, False)])
def test_backward_reuse_of_interior_rows_changes_nothing(db_id, init_soc, engine_state):
    """Reusing the mid-window rows at grid points with the same battery limits, or with limits
    too high to bind (`kernels.free_limits_kw`), gives the cost-to-go of stepping every point
    and action itself. A start at 0.26 puts grid points within one step's reach of min_soc,
    where the limits differ and the points step themselves; the 2016 Prius Two (DB row 36) has
    a 0.75 kWh battery rated 1000 kW, whose limits are the charge left in the step: different at
    every SOC, binding near either end of its window (0.25-0.95). With the engine's state (load
    shifting and a start cost) the other kernel. The 2022 Yaris Hybrid (DB row 35, 0.76 kWh, a
    0.40-0.80 window) near either end: where the point's limits differ, each action takes the
    reference's outcome where they do not bind it (`kernels._action_unlimited`)."""
    veh = load_vehicle(db_id)
    udds = resolve_cycle("udds")
    cyc = Cycle("udds-start", *(np.asarray(a)[:120] for a in (udds.time_s, udds.speed_mps,
                                                               udds.grade)))
    settings = default_settings(soc_points=300, action_points=11)
    if engine_state:
        settings = replace(settings, load_shifting=True, start_cost_kj=30.0)
    problem = make_problem(veh, cyc, init_soc, settings)
    assert problem.engine_state == engine_state
    reused, exact = dp_module.backward(problem), dp_module.backward(problem, reuse_interior=False)
    np.testing.assert_allclose(reused, exact, rtol=1e-10, atol=1e-6)


@pytest.mark.parametrize(("db_id", "cycle", "shield"), [
    (35, "udds", 0), (36, "udds", 0), (35, "us06", P.SHIELD_FILL), (36, "us06", P.SHIELD_HOLD)])
def test_action_screen_keeps_only_outcomes_the_point_would_step(db_id, cycle, shield):
    """`kernels._action_unlimited` says an action's outcome from a grid point near either end of
    a small battery's window is the mid-window reference's: wherever it says so, stepping the
    action from that point gives the same engine input, battery output, speed and engine state,
    to the bit. And it is a screen, not a pass: it says so for some actions and not for others,
    and among those it turns away are outcomes that do differ. DP's modes have no shield; the
    screen is written for any ACTION mode, so US06's launches, beyond the small motors, are also
    run with the agent's shields (the hold from an engine it raised a step before)."""
    from hev_rl.optimal import kernels as K

    veh = load_vehicle(db_id)
    kv = veh.kernel
    full = resolve_cycle(cycle)
    cyc = Cycle(f"{cycle}-start", *(np.asarray(a)[:200] for a in (full.time_s, full.speed_mps,
                                                                   full.grade)))
    problem = make_problem(veh, cyc, 0.5, replace(default_settings(soc_points=50,
                                                                   action_points=11),
                                                  load_shifting=True, start_cost_kj=30.0))
    mode = problem.mode | shield
    hidden = dp_module.engine_hidden_rows(problem, dp_module.relaxed_hidden_rows(problem))
    hidden[1, :, P.FC_FORCED_ON] = 1.0  # an engine the shield raised, still in its on-time
    mid = 0.5 * (kv.min_soc + kv.max_soc)
    socs = np.concatenate([np.linspace(kv.min_soc, kv.min_soc + 0.04, 9),
                           np.linspace(kv.max_soc - 0.04, kv.max_soc, 9)])
    ref, row, out = (np.empty(P.N_SIGNALS) for _ in range(3))
    kept = turned_away = differing = 0
    for i in range(1, len(cyc)):
        dt_s = cyc.time_s[i] - cyc.time_s[i - 1]
        args = (kv, dt_s, cyc.speed_mps[i], cyc.sin_slope[i], cyc.cos_slope[i])
        for e in range(2):
            prev = hidden[e, i - 1].copy()
            hold = P._shield_hold(kv, dt_s, prev[P.FC_FORCED_ON], prev[P.FC_TIME_ON_S], mode)
            ref_rows = []
            for action in problem.actions[i]:
                prev[P.SOC], prev[P.ESS_KWH] = mid, mid * kv.ess_max_kwh
                P.step_one(*args, prev, action, mode, ref)
                ref_rows.append(ref.copy())
            if ref_rows[0][P.TRANS_KW_IN_REQ] <= 0.0:
                continue
            for soc in socs:
                prev[P.SOC], prev[P.ESS_KWH] = soc, soc * kv.ess_max_kwh
                P.step_one(*args, prev, problem.actions[i, 0], mode, row)
                same, aux_fc = K._screens_actions(row, ref_rows[0], kv)
                if not same:
                    continue
                for k in range(1, problem.actions.shape[1]):
                    met, trans_out_kw = K._met_at_trace(ref_rows[k], cyc.speed_mps[i])
                    says = met and K._action_unlimited(
                        kv, mode, problem.actions[i, k], row[P.TRANS_KW_IN_REQ],
                        trans_out_kw, hold, row[P.CUR_MAX_FC_KW_OUT], aux_fc,
                        ref_rows[0][P.CUR_MAX_MC_KW_OUT], ref_rows[0][P.CUR_MAX_MECH_MC_KW_IN],
                        row[P.CUR_MAX_MC_KW_OUT], row[P.CUR_MAX_MECH_MC_KW_IN])
                    P.step_one(*args, prev, problem.actions[i, k], mode, out)
                    outcome = [out[s] for s in (P.FC_KW_IN, P.ESS_KW_OUT, P.MPS_ACH, P.FC_KW_OUT)]
                    reference = [ref_rows[k][s] for s in (P.FC_KW_IN, P.ESS_KW_OUT, P.MPS_ACH,
                                                          P.FC_KW_OUT)]
                    if says:
                        kept += 1
                        assert outcome == reference, (i, e, soc, k)
                    else:
                        turned_away += 1
                        differing += outcome != reference
    assert kept > 0 and turned_away > 0 and differing > 0, (kept, turned_away, differing)


def test_closed_loop_pass_is_the_loop_itself():
    """The forward pass's own rows equal `drive_cycle` on the actions it chose."""
    veh = load_vehicle(PRIUS_DB_ID)
    problem = make_problem(veh, LAUNCH, 0.3, default_settings(soc_points=50, action_points=5))
    traces, actions, _ = dp_module.forward(problem, dp_module.backward(problem))
    np.testing.assert_array_equal(traces, drive_cycle(veh, LAUNCH, 0.3, P.ACTION, actions)[0])


def test_dp_charge_depleting_is_no_worse_than_the_rule():
    dp = optimal("prius", "hwfet", "dp", soc_points=100)
    rule = simulate("prius", "hwfet", "rule")
    assert dp.init_soc == rule.init_soc == 0.9
    assert dp.objective == "total_kwh"
    assert dp.total_kwh <= rule.total_kwh * (1 + 1e-6)


def test_ecms_balances_the_charge():
    res = optimal("prius", "udds", "ecms", init_soc="cs")
    tol = default_settings().cs_soc_tol
    assert res.init_soc == pytest.approx(0.3)
    assert abs(res.final_soc - res.init_soc) <= tol and res.ecms_on_target
    assert res.equivalence_factor > 1
    rule = simulate("prius", "udds", "rule", init_soc=res.init_soc)
    assert res.soc_corrected_fuel_kwh < rule.soc_corrected_fuel_kwh


def test_ecms_charge_depleting_is_the_reward_energy_and_rations_a_small_battery():
    full = optimal("prius", "udds", "ecms")
    assert full.equivalence_factor == 1.0 and full.fuel_kwh == 0  # all-electric suffices
    small_battery = load_vehicle(PRIUS_DB_ID, {"ess_max_kwh": 1.0})
    rationed = optimal(small_battery, "udds", "ecms")
    tol = default_settings().cs_soc_tol
    assert rationed.equivalence_factor > 1
    assert abs(rationed.trace("soc").min() - (small_battery.min_soc + tol)) <= tol
    assert rationed.max_speed_miss_mps == 0
    greedy = simulate(small_battery, "udds", 0.0)  # all-electric until flat
    assert greedy.max_speed_miss_mps > 0
    dp = optimal(small_battery, "udds", "dp")
    rule = simulate(small_battery, "udds", "rule")
    assert dp.total_kwh <= rationed.total_kwh <= rule.total_kwh


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"soc_points": 1}, "grid.soc_points=1: a grid needs an integer number of points >= 2"),
        ({"soc_points": 0}, "grid.soc_points=0: a grid needs"),
        ({"action_points": 1}, "grid.action_points=1: a grid needs"),
        ({"init_soc": 0.1}, "init_soc=0.1 is outside 2017 Prius Prime's SOC range: allowed 0.25 to 0.9"),
        ({"init_soc": 0.95}, "outside 2017 Prius Prime's SOC range"),
        ({"method": "dpp"}, "method='dpp' (did you mean dp?); allowed: dp, ecms"),
        ({"cs_soc_tol": 0}, "cs_soc_tol=0: must be a finite number > 0"),
        ({"grid_points": 3}, "unknown setting(s) ['grid_points']"),
    ],
)
def test_bad_input_is_a_one_line_error(kwargs, message):
    with pytest.raises(HevRlError) as info:
        optimal("prius", LAUNCH, **kwargs)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_a_vehicle_without_a_power_split_is_refused():
    conventional = load_vehicle(1)
    assert conventional.powertrain == "Conv"
    with pytest.raises(HevRlError, match="Conv without both an engine and an electric drive"):
        optimal(conventional, LAUNCH)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["grid.soc_points=1"], "grid.soc_points=1: a grid needs an integer number of points >= 2"),
        (["grid.action_points=0"], "grid.action_points=0: a grid needs"),
        (["init_soc=0.1"], "init_soc=0.1 is outside 2017 Prius Prime's SOC range"),
        (["method=foo"], "method='foo'; allowed: dp, ecms"),
        (["vehicle=prius2"], "unknown vehicle 'prius2'"),
        (["grid.soc_pts=3"], "unknown config key 'grid.soc_pts'"),
    ],
)
def test_cli_bad_input_exits_2_without_traceback(args, message):
    out = runner.invoke(app, ["optimal", *args])
    assert out.exit_code == 2
    assert out.stderr.strip().splitlines() == [f"error: {out.stderr.strip()[7:]}"]
    assert message in out.stderr
    assert "Traceback" not in out.output


def test_cli_json_and_run_folder(tmp_path):
    run = tmp_path / "run"
    out = runner.invoke(app, ["optimal", "vehicle=volt", "cycle=hwfet", "init_soc=cs",
                              "grid.soc_points=60", "grid.action_points=11", "--json",
                              f"run_dir={run}"])
    assert out.exit_code == 0, out.output
    metrics = json.loads(out.stdout)
    assert set(METRIC_KEYS) <= set(metrics)
    assert metrics["strategy"] == "dp" and metrics["charge"] == "sustaining"
    assert metrics["init_soc"] == pytest.approx(0.2)  # Volt: min_soc 0.15 + 0.05
    assert metrics["fuel_kwh"] + metrics["ess_kwh"] == pytest.approx(metrics["total_kwh"])
    assert Path(metrics["run_dir"]) == run
    assert sorted(p.name for p in run.iterdir()) == ["config.yaml", "metrics.json", "run.json", "run.png",
                                                      "traces.csv"]
    assert json.loads((run / "metrics.json").read_text())["total_kwh"] == metrics["total_kwh"]
    traces = pd.read_csv(run / "traces.csv")
    assert len(traces) == 766  # HWFET: 765 s at 1 Hz, plus the initial sample
    assert traces["action"].between(0, 1).all()
    assert traces["total_kwh_cum"].iloc[-1] == pytest.approx(metrics["total_kwh"])
    config = (run / "config.yaml").read_text()
    assert "soc_points: 60" in config and "db_id: 13" in config


def test_cli_table_ends_with_the_run_folder():
    out = runner.invoke(app, ["optimal", "method=ecms", "cycle=hwfet", "init_soc=0.3"])
    assert out.exit_code == 0, out.output
    lines = out.stdout.strip().splitlines()
    assert "ECMS equivalence factor" in out.stdout and "soc_corrected_fuel_kwh" in out.stdout
    assert Path(lines[-1]).is_dir() and Path(lines[-1]).parts[:2] == ("outputs", "optimal")


# Every FASTSim 2.1.5 DB row with an engine and a battery to split between (rows 23 and 24 are
# fuel-cell vehicles FASTSim labels HEV; row 63, an HEV with FASTSim's stop_start flag, has its
# motor's drive power capped at 0 kW by FASTSim: all three are refused as "no power split").
FASTSIM_HYBRID_ROWS = (9, 10, 11, 12, 13, 14, 15, 16, 35, 36, 55)


def test_the_hybrid_rows_are_every_db_row_with_a_power_split():
    from hev_rl.sim.vehicle import db_ids

    split = []
    for row in db_ids():
        veh = load_vehicle(row)
        if veh.is_hybrid:
            split.append(row)
    # The test of is_hybrid itself: the rows it refuses have no electric drive in FASTSim.
    assert load_vehicle(63).params["stop_start"] and not load_vehicle(63).is_hybrid
    assert tuple(split) == FASTSIM_HYBRID_ROWS


def _cs_on_wltp_head(db_id, folder, samples=301, **settings):
    from conftest import write_cycle_head

    cyc = resolve_cycle(str(write_cycle_head(folder, "wltc_3b", samples)))
    return optimal(db_id, cyc, "dp", "cs", **settings), optimal(db_id, cyc, "ecms", "cs",
                                                                **settings)


@pytest.mark.parametrize("db_id", (9, 12, 36, 55))  # an HEV of each make and window, a PHEV
def test_dp_and_ecms_end_charge_balanced_on_wltp_s_first_200_s(db_id, tmp_path):
    """From the charge-sustaining start, on WLTP-C3's first 200 s: both end within cs_soc_tol of
    the start and on the trace. A coarse SOC grid (300 points) keeps it quick; the balance is a
    constraint of both methods, whatever the grid. (The whole cycle, every hybrid: below.)"""
    dp, ecms = _cs_on_wltp_head(db_id, tmp_path, samples=201, soc_points=300)
    tol = default_settings().cs_soc_tol
    for res in (dp, ecms):
        assert abs(res.final_soc - res.init_soc) <= tol + 1e-9
        assert res.max_speed_miss_mps < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("db_id", FASTSIM_HYBRID_ROWS)
def test_on_the_whole_wltp_every_fastsim_hybrid_ends_balanced_and_dp_is_the_optimum(db_id):
    """From the charge-sustaining start (an HEV's mid-window, a PHEV's min_soc + 0.05) over the
    whole of WLTP-C3: DP and ECMS end within cs_soc_tol of the start and on the trace, and the
    DP, which minimises the SOC-corrected fuel every table scores, is not beaten by ECMS by more
    than its stated grid error, and its re-simulation is within 0.5 % of its estimate. (From
    min_soc + 0.05 the 1 kWh HEVs ended 0.05 high whatever the strategy: the last stop's
    regeneration; and DP, free to end anywhere in the band, was beaten by ECMS in 60 of 75
    benchmark cells on the SOC-corrected fuel.)"""
    from hev_rl.optimal.dp import STATED_ERROR

    dp = optimal(db_id, "wltp_c3", "dp", "cs")
    ecms = optimal(db_id, "wltp_c3", "ecms", "cs")
    for res in (dp, ecms):
        assert res.balanced, (res.strategy, res.final_soc - res.init_soc)
        assert res.max_speed_miss_mps < 0.1
    assert dp.soc_corrected_fuel_kwh <= ecms.soc_corrected_fuel_kwh * (1 + STATED_ERROR)
    assert abs(dp.estimate_gap) < 0.005


@pytest.mark.slow  # 6-15 s each: kept out of the 4-minute default run (two cores, another job beside)
@pytest.mark.parametrize("init_soc", [0.45, "cs"])
def test_an_hev_that_cannot_end_balanced_is_said_so(init_soc):
    """The 2016 KIA Optima Hybrid (row 10) on WLTP-C3: from min_soc + 0.05 no strategy ends
    balanced (the last stop's regeneration), and `balance_note` says so, naming the cause; from
    the charge-sustaining start (mid-window) DP ends balanced and there is nothing to say."""
    from hev_rl.optimal import balance_note

    cyc = resolve_cycle("wltp_c3")
    dp = optimal(10, cyc, "dp", init_soc, soc_points=500)
    note = balance_note(dp)
    if init_soc == "cs":
        assert dp.init_soc == pytest.approx(0.6) and dp.balanced and note is None
    else:
        assert not dp.balanced and dp.final_soc > dp.init_soc + 0.04
        assert note.startswith("cannot end charge balanced on wltp_c3 from SOC 0.450")
        assert "more charge comes back (braking" in note


def test_dp_matches_brute_force_on_a_non_paper_hev():
    """The 2016 FORD C-MAX HEV (row 9), instant response, charge sustaining from mid-window."""
    veh = load_vehicle(9, {"fc_sec_to_peak_pwr": 1e-3, "mc_sec_to_peak_pwr": 1e-3})
    settings = default_settings(soc_points=2000, action_points=5, soc_band_margin=1e-3)
    problem = make_problem(veh, LAUNCH, 0.5 * (veh.min_soc + veh.max_soc), settings)
    problem = replace(problem, soc_prices=nominal_soc_prices(veh))
    best_kwh = brute_force_kwh(problem)
    result = solve(problem, "dp")
    assert result.cost_kwh == pytest.approx(best_kwh, rel=1e-6)
    assert result.estimate_kwh >= best_kwh * (1 - 1e-6)


def test_dp_prices_the_end_soc_as_the_soc_correction_does(tmp_path):
    """Charge sustaining, the DP minimises what the tables score: with the end SOC free within
    cs_soc_tol and unpriced (prices 0), it ended at the band's bottom, where the correction
    charged the deficit (Prius, WLTP-C3's first 300 s: 1.7 % above ECMS's SOC-corrected fuel);
    priced, it does not, its SOC-corrected fuel is lower, and the prices it used are its own
    run's (within the 1 % it settles them to)."""
    from conftest import write_cycle_head

    from hev_rl.optimal.dp import PRICE_TOLERANCE
    from hev_rl.sim.drive import soc_correction_prices

    cyc = resolve_cycle(str(write_cycle_head(tmp_path, "wltc_3b", 301)))
    veh = load_vehicle(PRIUS_DB_ID)
    problem = make_problem(veh, cyc, "cs", default_settings())
    priced = solve(problem, "dp")
    unpriced = solve(replace(problem, soc_prices=(0.0, 0.0)), "dp")
    assert unpriced.final_soc < unpriced.init_soc - 0.0005       # at the band's bottom
    assert priced.final_soc >= priced.init_soc - 1e-4
    assert priced.soc_corrected_fuel_kwh < 0.995 * unpriced.soc_corrected_fuel_kwh
    own = [float(p[0]) for p in soc_correction_prices(veh, priced.traces[None])]
    for used, run in zip(priced.soc_prices, own, strict=True):
        assert used == pytest.approx(run, rel=PRICE_TOLERANCE)


def test_where_no_run_can_end_balanced_the_dp_is_the_optimum_within_the_wider_band():
    """The 2016 BMW i3 REx on US06: its 25 kW range extender cannot sustain the charge, so no
    run ends within cs_soc_tol; the DP then ends within cs_fallback_tol, the end SOC priced as
    the correction prices it, below the SOC-corrected fuel of the DP held at cs_soc_tol."""
    veh = load_vehicle(15)
    settings = default_settings(soc_points=600)
    problem = make_problem(veh, resolve_cycle("us06"), "cs", settings)
    wide = solve(problem, "dp")
    held = solve(replace(problem, band_tol=settings.cs_soc_tol), "dp")
    assert not held.balanced and not wide.balanced
    assert -settings.cs_fallback_tol - 1e-3 <= wide.final_soc - wide.init_soc < -settings.cs_soc_tol
    assert wide.soc_corrected_fuel_kwh < held.soc_corrected_fuel_kwh
