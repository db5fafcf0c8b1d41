"""Dynamic programming: backward induction over a SOC grid, then a closed-loop forward pass.

Backward: for every step (last to first) and every SOC grid point, every action of the grid is
stepped on the loop (`physics.step_one`, ACTION mode) and the least of step cost + cost-to-go,
interpolated linearly at the SOC reached, becomes the cost-to-go there (`kernels`).

What the grid does not carry. The loop's state is more than SOC: a step also starts from the
previous step's engine power (its ramp limit, fc_max_kw / fc_sec_to_peak_pwr per second), motor
power (its transient limit) and speed. The backward pass *relaxes* those: every grid point
starts from an engine and motor already at full power and from the cycle's speed. That only
loosens limits, so the DP's estimate is a lower bound on the cost (up to interpolation error).
The forward pass then drives the loop itself from the actual state, each step taking the action
of least step cost + cost-to-go, so every ramp limit applies and the figures reported are
simulated: an achievable cost. The optimum on the action grid lies between the two; on the
paper's vehicles and cycles they are within 0.4 % (`scripts/check_optimal.py`). Where they are
further apart than `grid.refine_gap`, refining backward passes take the hidden state from the
last forward run instead, and the cheapest forward run of all the passes is kept (below).

Long trips (`cycle.repeat`, `cycle=trip`) from full. Two things the relaxation hides show there
(Prius, 4 x WLTP-C3, measured before either fix: 0.16 m/s behind where the rule is on the trace,
estimate 18.98 kWh against 19.07 simulated, plus 5.3 kWh of miss penalty: "+28.5 %"):
  * the optimum drains the battery to min_soc at 130 km/h with the engine off, planning to hand
    the load to it at once; the engine's ramp needs 2 s for that, and the empty battery cannot
    bridge them. The forward pass's lookahead (`forward.lookahead_steps`, `kernels.closed_loop`)
    charges a candidate the miss that full engine would still suffer over the next steps, and
    the engine starts a step earlier: on the trace (no miss), +0.004 % energy;
  * blended discharge starts the engine hundreds of times, and every start ramps, which the
    relaxed estimate does not pay: 0.50 % below the forward run. A refining backward pass on
    the forward run's own hidden state (`grid.backward_passes`, only where the run is more than
    `grid.refine_gap` above the relaxed estimate) brings its estimate to 0.02 % of its own run,
    but that run cost 0.01 % more than the first (measured when the DP kept its last pass).
    Refined runs need not get cheaper (a run that starts the engine elsewhere meets ramps
    priced where they were not), so the DP refines while they do and keeps the cheapest
    (`_solve_on_grid`, `scripts/results/dp_passes.txt`).
Neither is grid resolution: with instant ramps the same grid's estimate is within 0.01 % of its
forward run over the whole trip.

Charge sustaining, the end SOC's price (`Problem.terminal_price_kj`): what FASTSim's SOC
correction charges for the change, at the prices of a run's own average efficiencies. The first
solve takes `nominal_soc_prices` (peak efficiencies); the run it finds gives its own prices, and
while those differ from the ones solved with by more than `PRICE_TOLERANCE` the DP solves again
with them (at most `PRICE_SOLVES` solves). So the DP minimises the metric every table scores,
linearised at its own run.

Cost: about one `step_one` per grid point and step, since most points reuse the rows of one
reference SOC (`kernels.backward_induction`); WLTP-C3 at the default grid takes about 1.5 s
per solve (`scripts/bench_dp.py`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hev_rl.optimal import kernels as K
from hev_rl.optimal.problem import Problem
from hev_rl.sim import physics as P
from hev_rl.sim.drive import nominal_soc_prices, soc_correction_prices

# Charge sustaining: solve again while the run's own SOC prices differ from those solved with by
# more than this share, at most PRICE_SOLVES solves in all (the end SOC moves by at most
# cs_soc_tol, so a price off by 1 % moves the objective by about 3e-5 kWh per kWh of battery).
PRICE_TOLERANCE = 0.01
PRICE_SOLVES = 3
# The DP's stated grid error on the SOC-corrected fuel: the most that a 4 x finer SOC grid and a
# 4 x finer action grid moved it on the charge-sustaining benchmark's 25 cells
# (scripts/dp_accuracy.py, scripts/results/dp_accuracy.txt: at most 0.078 %, rounded up). A
# strategy below the default DP by more than this has found what its grid misses.
STATED_ERROR = 0.001
# With load-point shifting and a start's price (30 kJ), the problem as hybrids pose it (DP over
# SOC and the engine's state): the most a 4 x finer SOC and action grid moved the scored fuel on
# the 50 cells of scripts/bench_cs.py (scripts/results/dp_accuracy_starts.txt, on the DP that
# keeps its cheapest refining pass: at most 0.357 % lower, Prius Two US06, where no reference
# holds the trace; off US06 at most 0.273 %, C-MAX HEV NEDC), rounded up. With free starts, on
# the ten cells of bench_cs that held 20 of the 26 strategies below DP (five vehicles, UDDS and
# US06; scripts/results/dp_accuracy_free_starts.txt): at most 0.146 % lower, so the same bound
# is stated.
STATED_ERROR_STARTS = 0.004


def stated_error(load_shifting: bool, start_cost_kj: float) -> float | None:
    """DP's stated grid error on a problem, as a share of its fuel; None where it has not been
    measured: the engine never above the demand with a start's price."""
    if not load_shifting and not start_cost_kj:
        return STATED_ERROR
    if load_shifting:
        return STATED_ERROR_STARTS
    return None


@dataclass(frozen=True)
class DpSolution:
    actions: np.ndarray       # (T,) the forward pass's actions (actions[0] unused)
    cost_to_go_kj: np.ndarray  # (T, n_soc) over problem.soc_grid
    estimate_kj: float        # the DP's own cost estimate from the start (step costs + terminal)
    forward_cost_kj: float    # the same cost, summed over the forward pass
    backward_passes: int = 1  # passes made: 1, the relaxed pass only; then refining passes
    problem: Problem | None = None  # what was solved (CS: with the end SOC's prices it used)
    solves: int = 1           # CS: solves made to settle the end SOC's prices
    kept_pass: int = 1        # the pass whose forward run is kept (the cheapest, 1-based)
    pass_forward_kj: tuple[float, ...] = ()  # each pass's forward cost, in order
    bound_kj: float | None = None  # the relaxed pass's estimate: a lower bound, to grid error


def relaxed_hidden_rows(problem: Problem) -> np.ndarray:
    """The start of every step apart from SOC: engine and motor at full power (no ramp limit
    binds), speed on the trace."""
    veh, cyc = problem.vehicle.kernel, problem.cycle
    rows = np.zeros((len(cyc), P.N_SIGNALS))
    rows[:, P.MPS_ACH] = cyc.speed_mps
    rows[:, P.FC_KW_OUT] = veh.fc_max_kw
    rows[:, P.MC_MECH_KW_OUT] = veh.mc_max_kw
    rows[:, P.CYC_MET] = 1.0
    return rows


def engine_hidden_rows(problem: Problem, hidden: np.ndarray) -> np.ndarray:
    """(2, T, N_SIGNALS): the rows each step starts from apart from SOC for an engine that was
    off (its power 0 and its time on 0: a start ramps it from nothing) and on (`hidden`'s, or
    at full power where `hidden` has it off: no ramp binds)."""
    off, on = hidden.copy(), hidden.copy()
    off[:, P.FC_KW_OUT] = 0.0
    off[:, P.FC_TIME_ON_S] = 0.0
    on[:, P.FC_KW_OUT] = np.where(hidden[:, P.FC_KW_OUT] > 0.0, hidden[:, P.FC_KW_OUT],
                                  problem.vehicle.kernel.fc_max_kw)
    return np.ascontiguousarray(np.stack([off, on]))


def backward(problem: Problem, reuse_interior: bool = True,
             hidden: np.ndarray | None = None, screen_actions: bool = True) -> np.ndarray:
    """The cost-to-go, kJ, from the end of each step: (T, n_soc), or (T, 2, n_soc) with the
    engine's state (`Problem.engine_state`; see `kernels.backward_induction` for
    `reuse_interior` and `screen_actions`, which change the cost, not the result). `hidden`
    (T, N_SIGNALS): the rows each step starts from apart from SOC; default the relaxed ones
    (`relaxed_hidden_rows`)."""
    cyc, grid = problem.cycle, problem.soc_grid
    if hidden is None:
        hidden = relaxed_hidden_rows(problem)
    if problem.engine_state:
        cost_to_go = np.empty((len(cyc), 2, grid.size))
        cost_to_go[-1] = problem.terminal_kj(grid)
        K.backward_induction_engine(
            problem.vehicle.kernel, cyc.time_s, cyc.speed_mps, cyc.sin_slope, cyc.cos_slope,
            engine_hidden_rows(problem, hidden), grid, problem.actions, problem.mode,
            problem.ess_weight, problem.settings.speed_miss_kj_per_mps,
            problem.settings.start_cost_kj, reuse_interior, screen_actions, cost_to_go)
        return cost_to_go
    cost_to_go = np.empty((len(cyc), grid.size))
    cost_to_go[-1] = problem.terminal_kj(grid)
    K.backward_induction(problem.vehicle.kernel, cyc.time_s, cyc.speed_mps, cyc.sin_slope,
                         cyc.cos_slope, np.ascontiguousarray(hidden), grid, problem.actions,
                         problem.ess_weight, problem.settings.speed_miss_kj_per_mps, reuse_interior,
                         screen_actions, cost_to_go)
    return cost_to_go


def start_estimate_kj(problem: Problem, cost_to_go: np.ndarray) -> float:
    """The cost-to-go at the start (the engine off there, as FASTSim's initial state)."""
    values = cost_to_go[0, 0] if problem.engine_state else cost_to_go[0]
    return float(np.interp(problem.init_soc, problem.soc_grid, values))


def forward(problem: Problem, cost_to_go: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Closed loop on the actual state: (traces, actions, step costs (and start costs) +
    terminal cost in kJ)."""
    cyc = problem.cycle
    traces = np.empty((len(cyc), P.N_SIGNALS))
    actions = np.zeros(len(cyc))
    no_feedback, no_reference = 0.0, np.zeros(len(cyc))
    if problem.engine_state:
        step_kj = K.closed_loop_engine(
            problem.vehicle.kernel, cyc.time_s, cyc.speed_mps, cyc.sin_slope, cyc.cos_slope,
            problem.init_soc, problem.actions, problem.mode, problem.ess_weight, no_feedback,
            no_reference, problem.settings.speed_miss_kj_per_mps, problem.settings.start_cost_kj,
            problem.soc_grid, cost_to_go, traces, actions, problem.settings.lookahead_steps)
    else:
        step_kj = K.closed_loop(problem.vehicle.kernel, cyc.time_s, cyc.speed_mps,
                                cyc.sin_slope, cyc.cos_slope, problem.init_soc, problem.actions,
                                problem.ess_weight, no_feedback, no_reference,
                                problem.settings.speed_miss_kj_per_mps, problem.soc_grid,
                                cost_to_go, traces, actions, problem.settings.lookahead_steps)
    return traces, actions, step_kj + float(problem.terminal_kj(traces[-1, P.SOC]))


def solve_dp(problem: Problem, on_pass: Callable[[int], Any] | None = None) -> DpSolution:
    """The DP solution of `problem`; charge sustaining without given `soc_prices`, with the
    end SOC priced at its own run's prices (see the module docstring), and where its run cannot
    end within cs_soc_tol of the start, within cs_fallback_tol (the end then priced alone).
    `on_pass(1)`, if given, is called after each backward pass (a progress bar)."""
    solution = _solve_priced(problem, on_pass)
    tol = problem.settings.cs_soc_tol
    if (problem.charge_sustaining and problem.band_tol is None
            and abs(_end_soc(solution) - problem.init_soc) > tol + 1e-9):
        wider = _solve_priced(replace(problem, band_tol=problem.settings.cs_fallback_tol),
                              on_pass)
        return replace(wider, solves=solution.solves + wider.solves)
    return solution


def _end_soc(solution: DpSolution) -> float:
    return float(_simulated(solution.problem, solution.actions)[-1, P.SOC])


def _solve_priced(problem: Problem, on_pass: Callable[[int], Any] | None = None) -> DpSolution:
    """`_solve_on_grid`, charge sustaining with the end SOC's prices settled on its own run."""
    if not problem.charge_sustaining or problem.soc_prices is not None:
        return _solve_on_grid(problem, on_pass)
    prices = nominal_soc_prices(problem.vehicle)
    for solves in range(1, PRICE_SOLVES + 1):
        priced = replace(problem, soc_prices=prices)
        solution = _solve_on_grid(priced, on_pass)
        traces = _simulated(priced, solution.actions)
        found = tuple(float(p[0]) for p in soc_correction_prices(problem.vehicle, traces[None]))
        settled = all(abs(new - old) <= PRICE_TOLERANCE * abs(old)
                      for new, old in zip(found, prices, strict=True))
        if settled or solves == PRICE_SOLVES:
            return replace(solution, solves=solves)
        prices = found
    raise AssertionError("unreachable")


def _simulated(problem: Problem, actions: np.ndarray) -> np.ndarray:
    from hev_rl.sim.drive import drive_cycle

    return drive_cycle(problem.vehicle, problem.cycle, problem.init_soc, problem.mode,
                       actions)[0]


def _solve_on_grid(problem: Problem, on_pass: Callable[[int], Any] | None = None
                   ) -> DpSolution:
    """Backward (relaxed), forward; then, where the forward run costs more than
    `grid.refine_gap` above the relaxed estimate (a lower bound), refining passes: a backward
    pass whose hidden state is the last forward run's own (its engine and motor power, so their
    ramps bind as they did there), and a forward pass on it. They go on while each one's run is
    cheaper than every run before it, up to `grid.backward_passes` in all, and the cheapest run
    is kept, with its own estimate (that of the hidden state it was solved on).

    Why refine: Prius, 4 x WLTP-C3, the relaxed estimate is 0.50 % below the forward run, the
    refined one 0.02 %. Why keep the cheapest and stop at the first pass that is not: each
    refinement fixes the ramps where the last run had them, so a run that starts the engine
    elsewhere meets ramps priced where they were not, and the sequence need not improve in
    turn (C-MAX HEV, UDDS, free starts: 3.9280, 3.9104, 3.9070, 3.9021, then 3.9050 kWh;
    Volt, WLTP-C3, 30 kJ: the first pass the cheapest; scripts/results/dp_passes.txt)."""
    tick = on_pass or (lambda n: None)
    cost_to_go = backward(problem)
    tick(1)
    bound_kj = estimate_kj = start_estimate_kj(problem, cost_to_go)
    traces, actions, forward_kj = forward(problem, cost_to_go)
    costs = [forward_kj]
    kept = (actions, cost_to_go, estimate_kj, forward_kj, 1)
    improved = True
    while (improved and len(costs) < problem.settings.backward_passes
           and min(costs) - bound_kj > abs(bound_kj) * problem.settings.refine_gap):
        cost_to_go = backward(problem, hidden=traces)
        tick(1)
        estimate_kj = start_estimate_kj(problem, cost_to_go)
        traces, actions, forward_kj = forward(problem, cost_to_go)
        improved = forward_kj < min(costs)
        costs.append(forward_kj)
        if improved:
            kept = (actions, cost_to_go, estimate_kj, forward_kj, len(costs))
    actions, cost_to_go, estimate_kj, forward_kj, kept_pass = kept
    return DpSolution(actions, cost_to_go, estimate_kj, forward_kj, len(costs), problem,
                      kept_pass=kept_pass, pass_forward_kj=tuple(costs), bound_kj=bound_kj)
