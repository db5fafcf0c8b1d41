"""`hev-rl transfer`: a trained policy on the training cycle and on other cycles, against the
rule-based strategy (and, with `optimal=True`, against DP and ECMS on the same loop).

Strategies evaluated, per cycle: `rule` (FASTSim's rule-based control), `rl_episode_1` and
`rl_final` (the run's checkpoints after episode 1 and at the end, deterministic: no noise,
dropout off), and optionally `dp` (the optimum), `ecms` (its s bisected on the very cycle it
drives: it knows that cycle's future) and `aecms` (causal adaptive ECMS, calibrated on training
data only: the best control here that needs no learning; hev_rl/controllers/aecms.py). Every
strategy starts from the run's start SOC (env.init_soc) on every cycle.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from hev_rl import runs
from hev_rl.agent.factory import Agent, make_agent
from hev_rl.benchmarks import optimal as benchmark
from hev_rl.checkpoint import check_finished_training, load_checkpoint
from hev_rl.config import load_run_config, vehicle_from_config
from hev_rl.controllers.policy import evaluate_policy
from hev_rl.controllers.rule import RuleController
from hev_rl.errors import HevRlError
from hev_rl.powersplit.setup import Setup
from hev_rl.progress import progress_bar
from hev_rl.resolve import resolve_cycle, resolve_env
from hev_rl.sim.cycle import Cycle, cycle_from_config
from hev_rl.sim.drive import Result, scored_fuel_kwh
from hev_rl.sim.vehicle import Vehicle

# A strategy within this of the reference's maximum speed miss follows the trace (issue 3's test).
TRACE_SLACK_MPS = 0.1
CHECKPOINTS = {"rl_episode_1": "episode_1.pt", "rl_final": "final.pt"}
COLUMNS = ["cycle", "strategy", "total_kwh", "fuel_kwh", "ess_kwh", "init_soc", "final_soc",
           "max_speed_miss_mps", "soc_corrected_fuel_kwh", "engine_starts", "starts_per_km",
           "engine_on_s", "scored_fuel_kwh", "q_std"]
# DP, ECMS and A-ECMS depend on the vehicle, the cycle and the start only, not on the run: kept
# per process, so that transfer over many seeds of one vehicle solves each cycle once.
_REFERENCES: dict[tuple, Result] = {}
_REFERENCES_MAX = 128


def latest_run(root: Path = runs.OUTPUT_ROOT / "train") -> Path:
    """The most recently modified training run folder that holds a final checkpoint."""
    candidates = [p for p in root.glob("*") if (p / "checkpoints" / "final.pt").is_file()]
    if not candidates:
        raise HevRlError(f"no finished training run under {root}; train one with `hev-rl train` "
                         "or give --run DIR")
    return max(candidates, key=lambda p: (p / "checkpoints" / "final.pt").stat().st_mtime)


@dataclass
class TrainedRun:
    run_dir: Path
    cfg: DictConfig
    vehicle: Vehicle
    cycle: Cycle

    @property
    def env_cfg(self) -> dict:
        return OmegaConf.to_container(self.cfg.env, resolve=True)

    @property
    def reward_cfg(self) -> dict:
        return OmegaConf.to_container(self.cfg.reward, resolve=True)

    @functools.cached_property
    def setup(self) -> Setup:
        """The run's environment on its training cycle, resolved from its config (whose price
        of charge training wrote as numbers)."""
        return resolve_env(self.vehicle, self.cycle, self.env_cfg, self.reward_cfg)

    def policy(self, checkpoint: str) -> Agent:
        path = self.run_dir / "checkpoints" / checkpoint
        state = load_checkpoint(path, self.vehicle.describe())
        agent = make_agent(self.setup.env.observation.dim, 1, self.cfg.agent)
        agent.load_state_dict(state["agent"])
        return agent

    def init_soc(self, cyc: Cycle) -> float:
        return self.setup.on(cyc).init_soc

    @property
    def start_cost_kj(self) -> float:
        """The price of an engine start the run trained and is scored with (0: starts free)."""
        return float(self.setup.reward.coeffs.get("start_cost_kj", 0.0))

    @property
    def problem(self) -> dict[str, Any]:
        """The run's problem as the benchmarks take it: load shifting and the start's price."""
        return {"load_shifting": self.setup.env.load_shifting,
                "start_cost_kj": self.start_cost_kj}


def open_run(run_dir: Path) -> TrainedRun:
    """A training run to evaluate, refused in one line where it is not one, or is damaged."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise HevRlError(f"{run_dir} is not a training run (no such folder)")
    config_path = run_dir / "config.yaml"
    if not config_path.is_file():
        looks_like_a_run = any((run_dir / name).exists() for name in
                               ("checkpoints", "metrics.csv", runs.RECORD))
        raise HevRlError(f"{run_dir} is damaged: config.yaml is missing" if looks_like_a_run
                         else f"{run_dir} is not a training run (no config.yaml)")
    # transfer.csv is this command's own output: it is replaced, not read
    if (run_dir / "checkpoints" / "final.pt").is_file():
        check_finished_training(run_dir, outputs=False)
    else:
        runs.check_record(run_dir, outputs=False)
    runs.check_inputs(run_dir, runs.read_record(run_dir))
    cfg = load_run_config(config_path)
    missing = [key for key in ("vehicle", "cycle", "env", "reward", "agent") if key not in cfg]
    if missing:
        raise HevRlError(f"{run_dir} is not a training run (its config.yaml has no "
                         f"{', '.join(missing)})")
    found = [name for name in CHECKPOINTS.values() if (run_dir / "checkpoints" / name).is_file()]
    if not found:
        where = f"{', '.join(CHECKPOINTS.values())} under checkpoints/"
        if (run_dir / "checkpoints" / "last.pt").is_file():
            raise HevRlError(f"{run_dir} has no policy to evaluate yet ({where}): resume it with "
                             f"hev-rl train train.resume={run_dir}")
        raise HevRlError(f"{run_dir} has no checkpoints ({where}, or last.pt to resume from): "
                         "its policies are gone; train it again")
    return TrainedRun(run_dir, cfg, vehicle_from_config(cfg.vehicle), cycle_from_config(cfg.cycle))


def _reference_key(veh: Vehicle, cyc: Cycle, init_soc: float | None, method: str,
                   problem: dict[str, Any] | None = None) -> tuple:
    """Everything a reference depends on: the vehicle's inputs, the cycle's trace, the start,
    the method and its settings (conf/optimal.yaml's, as read now, and the run's `problem`)."""
    import hashlib
    import json

    from hev_rl import resolve  # read now: a caller may have changed A-ECMS's settings

    settings = {"grid": repr(resolve.optimal_settings(**(problem or {}))),
                "aecms": resolve.aecms_settings() if method == "aecms" else None}
    digest = hashlib.sha256(json.dumps([dict(veh.params), settings], sort_keys=True,
                                       default=str).encode())
    for array in (cyc.time_s, cyc.speed_mps, cyc.grade):
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return digest.hexdigest(), cyc.name, init_soc, method


def reference(veh: Vehicle, cyc: Cycle, method: str, init_soc: float | None,
              problem: dict[str, Any] | None = None) -> Result:
    """`hev_rl.benchmarks.optimal` (method dp, ecms or aecms) on the run's `problem` (load
    shifting, the start's price; A-ECMS runs in its preset's), solved once per process for a
    vehicle's inputs, a cycle's trace and a start."""
    key = _reference_key(veh, cyc, init_soc, method, problem)
    if key not in _REFERENCES:
        if len(_REFERENCES) >= _REFERENCES_MAX:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        settings = {} if method == "aecms" else dict(problem or {})
        _REFERENCES[key] = benchmark(veh, cyc, method=method, init_soc=init_soc, **settings)
    return _REFERENCES[key]


def evaluate_strategies(run: TrainedRun, cyc: Cycle, optimal: bool = False
                        ) -> tuple[dict[str, Result], dict[str, float]]:
    """Every strategy on one cycle, from the run's start SOC; and for each RL checkpoint the
    critic's MC-dropout spread of Q along its trajectory (mean over the steps, reward units)."""
    init_soc = run.init_soc(cyc)
    results = {"rule": RuleController(run.vehicle).drive(cyc, init_soc)}
    q_std = {}
    for label, checkpoint in CHECKPOINTS.items():
        if (run.run_dir / "checkpoints" / checkpoint).is_file():
            ev = evaluate_policy(run.policy(checkpoint), run.setup.on(cyc), label=label)
            results[label], q_std[label] = ev.result, ev.q_std
    if optimal:
        charge_sustaining = run.cfg.env.init_soc is not None
        for method in ("dp", "ecms", "aecms"):
            results[method] = reference(run.vehicle, cyc, method,
                                        init_soc if charge_sustaining else None, run.problem)
    return results, q_std


def transfer(run_dir: Path, cycles: Sequence[str], optimal: bool = False, figures: bool = True
             ) -> tuple[pd.DataFrame, dict[str, dict[str, Result]]]:
    """Evaluate on the training cycle and `cycles`; write transfer.csv and (unless `figures` is
    false) transfer.png (an earlier transfer's are kept, renamed transfer_<time>.csv/.png), and with `optimal` strategies_<cycle>.png (SOC and engine operating
    points of rule, RL, DP, ECMS). transfer.csv's q_std is the RL checkpoints' MC-dropout spread
    of Q along their trajectory (empty for the other strategies)."""
    run = open_run(run_dir)
    with runs.locked(run.run_dir, "transfer"):
        return _transfer(run, cycles, optimal, figures)


def missing_policies(run_dir: Path) -> list[str]:
    """The strategies of CHECKPOINTS a run cannot be evaluated on (their checkpoint absent)."""
    return [label for label, name in CHECKPOINTS.items()
            if not (Path(run_dir) / "checkpoints" / name).is_file()]


def _transfer(run: TrainedRun, cycles: Sequence[str], optimal: bool, figures: bool
              ) -> tuple[pd.DataFrame, dict[str, dict[str, Result]]]:
    targets: dict[str, Cycle] = {run.cycle.name: run.cycle}
    for name in cycles:
        cyc = resolve_cycle(name)
        targets.setdefault(cyc.name, cyc)
    all_results: dict[str, dict[str, Result]] = {}
    rows = []
    with progress_bar(len(targets), "transfer", unit="cycle", leave=False) as bar:
        for name, cyc in targets.items():
            bar.set_postfix_str(name)
            all_results[name], q_std = evaluate_strategies(run, cyc, optimal)
            bar.update(1)
            for strategy, res in all_results[name].items():
                rows.append({"cycle": name, "strategy": strategy,
                             **{k: res.metrics[k] for k in COLUMNS[2:-2]},
                             "scored_fuel_kwh": scored_fuel_kwh(res, run.start_cost_kj),
                             "q_std": q_std.get(strategy, np.nan)})
    frame = pd.DataFrame(rows, columns=COLUMNS)
    charge_sustaining = run.cfg.env.init_soc is not None
    if optimal:
        frame = add_share_of_optimum(frame, charge_sustaining=charge_sustaining)
        if not charge_sustaining:
            frame = add_utility_factor_fuel(frame, run, targets, all_results)
    # An earlier transfer's table and figure are kept as one pair, under one stamp.
    runs.keep_previous(run.run_dir / "transfer.csv", also=[run.run_dir / "transfer.png"])
    runs.write_frame(run.run_dir / "transfer.csv", frame)
    runs.write_record(run.run_dir, ["transfer.csv"], optional=["transfer.csv"])
    if not figures:
        return frame, all_results
    from hev_rl.report import plot_transfer, plot_trip

    runs.save_figure(plot_transfer(all_results, f"{run.vehicle.scenario_name}: trained on "
                                                f"{run.cycle.name}"),
                     run.run_dir / "transfer.png")
    if optimal:
        from hev_rl.report import plot_strategies

        for name, results in all_results.items():
            shown = {k: v for k, v in results.items()
                     if k in ("rule", "rl_final", "aecms", "dp", "ecms")}
            runs.save_figure(plot_strategies(shown, f"{run.vehicle.scenario_name} on {name}, "
                                                    f"from SOC {shown['rule'].init_soc:.3f}"),
                             run.run_dir / f"strategies_{name}.png")
    for name, cyc in targets.items():
        if cyc.is_trip:
            runs.save_figure(plot_trip(all_results[name], f"{run.vehicle.scenario_name} on "
                                                          f"{name}, from {all_results[name]['rule'].init_soc:.2f} SOC"),
                             run.run_dir / f"trip_{name}.png")
    return frame, all_results


def cs_fuel_kwh_per_km(run: TrainedRun, cyc: Cycle) -> float:
    """The charge-sustaining fuel rate assumed beyond a trip: the rule's from a charge-sustaining
    start (`cs_start_soc`: min_soc + env.cs_soc_margin) on the same cycle, SOC-corrected, per
    km."""
    from hev_rl.sim.drive import cs_start_soc

    start = cs_start_soc(run.vehicle, float(run.cfg.env.cs_soc_margin))
    rule = RuleController(run.vehicle).drive(cyc, start)
    return rule.metrics["soc_corrected_fuel_kwh"] / cyc.distance_km


UF_COLUMNS = ["uf_fuel_kwh_per_100km", "uf_fuel_l_per_100km", "uf_fuel_truncated_kwh_per_100km",
              "uf_share_on_cycle"]


def add_utility_factor_fuel(frame: pd.DataFrame, run: TrainedRun, targets: dict[str, Cycle],
                            results: dict[str, dict[str, Result]]) -> pd.DataFrame:
    """Each strategy's fuel per 100 km weighted over day lengths by SAE J2841's fleet utility
    factor (`hev_rl.utility_factor`), every day starting full:

    uf_fuel_kwh_per_100km (and _l_): days as long as each of the trip's first 1, 2, ... parts,
      each driven as a trip of its own (DP and ECMS solved for it, the agent evaluated on it),
      `uf_weighted_over_trip_lengths`; a cycle that is no trip is one such day;
    uf_fuel_truncated_kwh_per_100km: every day drives the whole trip's run, cut where the day
      ends (`uf_weighted_fuel_kwh_per_100km`): what a plan for the long trip costs the fleet's
      shorter days;
    uf_share_on_cycle: FUF(cycle length), the share of the fleet's distance the cycle covers.

    The fleet's driving beyond the cycle is charged at one charge-sustaining rate for every
    strategy (`cs_fuel_kwh_per_km`), so that the strategies differ only in what they do on it.
    """
    from hev_rl.utility_factor import (
        KWH_PER_L_FUEL,
        fleet_utility_factor,
        uf_weighted_fuel_kwh_per_100km,
        uf_weighted_over_trip_lengths,
    )

    frame = frame.copy()
    for column in UF_COLUMNS:
        frame[column] = float("nan")
    for name, cyc in targets.items():
        tail = cs_fuel_kwh_per_km(run, cyc)
        prefixes = [cyc.first_parts(k) for k in range(1, len(cyc.part_ends))]
        shorter = [evaluate_strategies(run, prefix, optimal=True)[0] for prefix in prefixes]
        lengths_km = [p.distance_km for p in prefixes] + [cyc.distance_km]
        for strategy, res in results[name].items():
            fuel_kwh = [r[strategy].fuel_kwh for r in shorter] + [res.fuel_kwh]
            by_length = uf_weighted_over_trip_lengths(lengths_km, fuel_kwh, tail)
            fuel_cum = np.cumsum(res.trace("fc_kw_in") * cyc.dt_s) / 3600.0
            rows = (frame.cycle == name) & (frame.strategy == strategy)
            frame.loc[rows, "uf_fuel_kwh_per_100km"] = by_length
            frame.loc[rows, "uf_fuel_l_per_100km"] = by_length / KWH_PER_L_FUEL
            frame.loc[rows, "uf_fuel_truncated_kwh_per_100km"] = uf_weighted_fuel_kwh_per_100km(
                cyc.cumulative_distance_m, fuel_cum, tail)
            frame.loc[rows, "uf_share_on_cycle"] = float(fleet_utility_factor(cyc.distance_km))
    return frame


def add_share_of_optimum(frame: pd.DataFrame, charge_sustaining: bool) -> pd.DataFrame:
    """`optimum_share_pct`: the DP optimum's energy over the strategy's, per cycle (100 = optimal),
    and `on_dp_trace`: whether the strategy's maximum speed miss is within DP's + 0.1 m/s.

    Energy is total_kwh for a charge-depleting start; where the DP ran charge-sustaining it is the
    SOC-corrected fuel plus the start cost (scored_fuel_kwh; the start cost 0 where starts are
    free), since the other strategies do not end at their start SOC. The share is
    given also for a strategy that falls behind; read it beside `on_dp_trace` and the miss:
    driving slower takes less energy, so off the trace the ratio flatters it.
    """
    frame = frame.copy()
    frame["optimum_share_pct"] = float("nan")
    frame["on_dp_trace"] = pd.NA
    for _, group in frame.groupby("cycle"):
        dp = group[group.strategy == "dp"]
        if dp.empty:
            continue
        key = "scored_fuel_kwh" if charge_sustaining else "total_kwh"
        best = float(dp[key].iloc[0])
        on_trace = group.max_speed_miss_mps <= float(dp.max_speed_miss_mps.iloc[0]) + TRACE_SLACK_MPS
        frame.loc[group.index, "optimum_share_pct"] = 100.0 * best / group[key]
        frame.loc[group.index, "on_dp_trace"] = on_trace
    return frame
