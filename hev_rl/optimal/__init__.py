"""Solvers over a whole cycle, on the same loop as the agent: dynamic programming (the optimum)
and ECMS (its price of charge bisected on the very cycle it drives). Each sees the whole cycle,
which no causal controller (`hev_rl.controllers`) can.

    problem = make_problem(veh, cyc, init_soc, settings)     # hev_rl.optimal.problem
    res = solve(problem, "dp")                                # or "ecms"
    res.total_kwh, res.fuel_kwh, res.final_soc, res.estimate_kwh, res.actions

(`hev_rl.benchmarks.optimal("prius", "wltp_c3", method="dp")` does the same from names, and
adds A-ECMS.) The action is the agent's (engine power / cycle power in [0, env.a_max], ACTION
mode), and the reported figures come from re-simulating the chosen actions on the loop
(`drive_cycle`), so they compare one to one with `simulate()` and with the agent. See `problem`
for the two objectives, `dp` and `ecms` for the methods. This package imports nothing of
hev_rl but the loop (`hev_rl.sim`) and the errors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from hev_rl.errors import HevRlError, closest
from hev_rl.optimal.problem import SOLVERS, Problem, Settings
from hev_rl.sim import physics as P
from hev_rl.sim.drive import Result, batch_metrics, drive_cycle, scored_fuel_kwh

__all__ = ["SOLVERS", "OptimalResult", "Problem", "Settings", "balance_note", "solve"]


@dataclass
class OptimalResult(Result):
    """A `Result` plus what the method found: its objective, the DP's own estimate, ECMS's s."""

    actions: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    charge_sustaining: bool = False
    objective: str = "total_kwh"     # the metric the method minimised
    objective_kwh: float = 0.0       # its simulated value
    penalty_kwh: float = 0.0         # speed-miss and terminal penalties of the simulated run
    cost_kwh: float = 0.0            # the method's own cost of the simulated run (DP: fuel +
                                     # the end SOC at the prices solved with + penalties)
    soc_prices: tuple[float, float] | None = None  # DP, CS: kJ per SOC gained / lost it used
    estimate_kwh: float | None = None  # DP: the kept pass's cost-to-go at the start
    equivalence_factor: float | None = None  # ECMS: s; A-ECMS: s0
    ecms_on_target: bool | None = None  # ECMS: the SOC it aimed at is within cs_soc_tol
    aecms: dict[str, Any] | None = None  # A-ECMS: its calibration (hev_rl.controllers.aecms)
    soc_band: tuple[float, float] = (0.0, 0.0)  # DP grid range
    cs_soc_tol: float = 0.0          # the charge-sustaining tolerance solved for
    backward_passes: int | None = None  # DP: backward passes made (grid.backward_passes)
    kept_pass: int | None = None     # DP: the pass whose run is kept (its cheapest)
    bound_kwh: float | None = None   # DP: the relaxed pass's estimate (a lower bound)
    solve_s: float = 0.0             # wall time of the solve

    @property
    def estimate_gap(self) -> float | None:
        """(simulated cost) / DP estimate - 1, both in the DP's own terms (`cost_kwh`)."""
        if self.estimate_kwh is None or self.estimate_kwh == 0:
            return None
        return self.cost_kwh / self.estimate_kwh - 1.0

    @property
    def balanced(self) -> bool | None:
        """Charge sustaining: whether the run ends within cs_soc_tol of its start (None: CD)."""
        if not self.charge_sustaining:
            return None
        return bool(abs(self.final_soc - self.init_soc) <= self.cs_soc_tol + 1e-9)

    def to_frame(self) -> pd.DataFrame:
        frame = super().to_frame()
        frame.insert(2, "action", self.actions)
        return frame

    def summary(self) -> dict[str, Any]:
        extra = {"charge": "sustaining" if self.charge_sustaining else "depleting",
                 "objective": self.objective, "objective_kwh": self.objective_kwh,
                 "penalty_kwh": self.penalty_kwh}
        if self.estimate_kwh is not None:
            extra |= {"dp_estimate_kwh": self.estimate_kwh, "dp_estimate_gap": self.estimate_gap,
                      "dp_soc_band": list(self.soc_band), "dp_backward_passes": self.backward_passes,
                      "dp_kept_pass": self.kept_pass, "dp_bound_kwh": self.bound_kwh}
        if self.equivalence_factor is not None and self.aecms is None:
            extra |= {"ecms_equivalence_factor": self.equivalence_factor,
                      "ecms_on_target": self.ecms_on_target}
        if self.aecms is not None:
            extra |= {f"aecms_{k}": v for k, v in self.aecms.items()}
        return {**super().summary(), **extra, "solve_s": self.solve_s}


def balance_note(dp: OptimalResult) -> str | None:
    """Where a charge-sustaining DP (the optimum) does not end within cs_soc_tol of its start,
    one plain line saying so and why (no strategy can end balanced there); else None."""
    if dp.strategy != "dp" or dp.balanced is not False:
        return None
    change = dp.final_soc - dp.init_soc
    if dp.max_speed_miss_mps > 0.1:
        why = (f"holding the trace (it still falls {dp.max_speed_miss_mps:.2f} m/s behind) takes "
               "priority over the charge")
    elif change > 0:
        why = ("more charge comes back (braking, the engine's least load) than the battery could "
               "give out before it")
    else:
        why = ("the cycle draws more charge (the motor, the aux load) than the engine can put "
               "back giving at most env.a_max x the cycle power")
    return (f"cannot end charge balanced on {dp.cycle.name} from SOC {dp.init_soc:.3f}: DP, the "
            f"optimum, ends {change:+.4f} from it (tolerance {dp.cs_soc_tol}), because {why}; "
            "no strategy can, so compare SOC-corrected fuel")


def check_solver(method: Any) -> str:
    if method not in SOLVERS:
        raise HevRlError(f"method={method!r}{closest(str(method), list(SOLVERS))}; allowed: "
                         f"{', '.join(SOLVERS)}")
    return method


def solve(problem: Problem, method: str) -> OptimalResult:
    """Solve `problem` with `method` (dp, ecms) and re-simulate the actions found on the loop."""
    from hev_rl.optimal.dp import solve_dp
    from hev_rl.optimal.ecms import solve_ecms
    from hev_rl.progress import progress_bar

    check_solver(method)
    start = time.perf_counter()
    estimate_kwh = s = on_target = passes = kept = bound_kwh = None
    solved = problem
    unit = " backward pass" if method == "dp" else " pass"
    with progress_bar(None, f"{method} on {problem.cycle.name}", unit=unit, leave=False) as bar:
        if method == "dp":
            dp = solve_dp(problem, bar.update)
            actions, estimate_kwh = dp.actions, dp.estimate_kj / 3600.0
            passes, kept, solved = dp.backward_passes, dp.kept_pass, dp.problem
            bound_kwh = dp.bound_kj / 3600.0
        else:
            ecms = solve_ecms(problem, bar.update)
            actions, s, on_target = ecms.actions, ecms.equivalence_factor, ecms.balanced
    solve_s = time.perf_counter() - start
    traces = drive_cycle(problem.vehicle, problem.cycle, problem.init_soc, problem.mode, actions)
    return result_of(problem, solved, method, traces, actions, solve_s,
                     estimate_kwh=estimate_kwh, equivalence_factor=s, ecms_on_target=on_target,
                     backward_passes=passes, kept_pass=kept, bound_kwh=bound_kwh)


def result_of(problem: Problem, solved: Problem, method: str, traces: np.ndarray,
              actions: np.ndarray, solve_s: float, **found: Any) -> OptimalResult:
    """The `OptimalResult` of a run (traces (1, T, N)) on `problem`: its metrics, its penalties
    and its cost in the solver's terms (`solved`: the problem with the prices it used)."""
    veh, cyc = problem.vehicle, problem.cycle
    metrics = {k: float(v[0]) for k, v in batch_metrics(veh, cyc, traces).items()}
    start_cost_kj = problem.settings.start_cost_kj
    metrics["start_cost_kwh"] = metrics["engine_starts"] * start_cost_kj / 3600.0
    metrics["scored_fuel_kwh"] = scored_fuel_kwh(metrics, start_cost_kj)
    miss_mps = float(np.maximum(cyc.speed_mps - traces[0, :, P.MPS_ACH], 0.0).sum())
    final_soc = traces[0, -1, P.SOC]
    penalty_kj = (problem.settings.speed_miss_kj_per_mps * miss_mps
                  + float(solved.terminal_penalty_kj(final_soc)))
    cost_kj = (metrics["fuel_kwh" if problem.charge_sustaining else "total_kwh"] * 3600.0
               + metrics["start_cost_kwh"] * 3600.0
               + penalty_kj + float(solved.terminal_price_kj(final_soc)))
    return OptimalResult(
        vehicle=veh, cycle=cyc, strategy=method, traces=traces[0], metrics=metrics,
        actions=actions, charge_sustaining=problem.charge_sustaining,
        objective=problem.objective, objective_kwh=metrics[problem.objective],
        penalty_kwh=penalty_kj / 3600.0, cost_kwh=cost_kj / 3600.0,
        soc_prices=solved.soc_prices if method == "dp" else None,
        cs_soc_tol=problem.settings.cs_soc_tol,
        soc_band=(float(problem.soc_grid[0]), float(problem.soc_grid[-1])), solve_s=solve_s,
        **found,
    )
