"""Causal adaptive ECMS (A-ECMS): the best controller here that needs no learning.

At each step it takes, of a fixed set of candidate actions, the one of least equivalent fuel,
fuel power + s x battery power, with

    s = s0 + k (SOC_ref - SOC) / window,   SOC_ref = target - share x kinetic energy (in SOC)

(charge sustaining), or SOC_ref a line falling with the distance driven from the start SOC to
min_soc + margin at the trip's end (a plug-in hybrid from full on a trip, `trip=True`; with
experiment=trip's integral term too, s += ki J / window, J the integral of SOC_ref - SOC over
the share of the trip driven, and its margin, both taken from the preset). That is
the equivalent-fuel reward's step-wise argmax (`ActionMap.greedy_actions`), so it is the best
a one-step (gamma 0) learner of that reward can reach, and it needs no training. It runs in the
environment the agent runs in (the preset's action map, engine deadband and shield with its
look-ahead) and reads the trace no further ahead than the agent: the step's own demand, and
the shield's look-ahead.

Its settings are calibrated per vehicle on training data only, for its own best there:
  charge sustaining  every k and kinetic share of the grids, each with s0 fitted on
                     `aecms.fit_cycle` (WLTP-C3) from the charge-sustaining start by both rules
                     (the SOC's mean held at the reference's, as the reward's `fit`; or the end
                     SOC brought back to the start, as ECMS's bisection); of those, the one of
                     least mean SOC-corrected fuel over WLTP-C3 and generated variants of it
                     (crops, `calibration_cycles`) among those ending within
                     `aecms.soc_tolerance` of the start on each;
  trips              on `aecms.trip.fit_trip` (4 x WLTP-C3) from full: s0 = scale / fc_peak_eff
                     over the scale grid and k over its grid, the one of least SOC-corrected
                     fuel among those ending within `soc_tolerance` of min_soc + margin.
No test cycle is read. ECMS (hev_rl/optimal/ecms.py) is another thing: its s is bisected on the
very cycle it drives, so it knows that cycle's whole future.

The preset's environment and reward (`Preset`) and the settings (conf/optimal.yaml's `aecms`)
come from `hev_rl.resolve` (`aecms_preset`, `aecms_settings`); nothing here reads conf/.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hev_rl.controllers.base import EpisodeController
from hev_rl.powersplit.actions import candidate_actions
from hev_rl.powersplit.episodes import EpisodeBatch
from hev_rl.powersplit.reward import kinetic_soc, make_reward, switch_charges_kj
from hev_rl.powersplit.settings import EnvSettings
from hev_rl.powersplit.setup import Setup
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle, crop_cycle
from hev_rl.sim.drive import Result, batch_metrics, result_from_traces
from hev_rl.sim.vehicle import Vehicle

FIT_RULES = ("mean", "final")


@dataclass(frozen=True)
class Calibration:
    """A-ECMS's settings for one vehicle, and how they did on the data they were chosen on."""

    trip: bool
    equivalence_factor: float   # s0
    soc_feedback: float         # k
    soc_ref_kinetic: float      # the share of the kinetic energy the target is lowered by (CS)
    fit: str                    # how s0 was found: mean, final (CS) or scale (trips)
    fit_cycle: str
    fit_soc_corrected_fuel_kwh: float
    fit_d_soc: float            # end SOC - target on the fit cycle
    candidates: int
    variants: int = 0           # CS: generated variants of the fit cycle calibrated on too
    variants_fuel_ratio: float = 1.0  # CS: its mean SOC-corrected fuel there / each one's best
    variants_worst_d_soc: float = 0.0  # CS: its largest |end SOC - start| there
    # The hysteresis where starts cost: what the Hamiltonian charges a candidate that starts
    # the engine, and one that stops it under a demand for power, x the start's price
    start_weight: float = 1.0
    stop_weight: float = 0.0

    def summary(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Preset:
    """The environment and reward A-ECMS runs in: experiment=cs's (charge sustaining) or
    experiment=trip's (from full on a trip), and A-ECMS's settings (conf/optimal.yaml's
    `aecms`); from `hev_rl.resolve.aecms_preset`."""

    trip: bool
    env: EnvSettings
    reward: Mapping[str, Any]
    settings: Mapping[str, Any]


def run_greedy(veh: Vehicle, cyc: Cycle, env: EnvSettings,
               reward_cfgs: Sequence[Mapping[str, Any]], s_offsets: Sequence[np.ndarray],
               candidates: np.ndarray, init_soc: float | None = None,
               shares: np.ndarray | None = None, bar: Any = None) -> np.ndarray:
    """Runs of the equivalent-fuel argmax over `candidates` on `cyc`, all stepped together: for
    each reward config (its s0, k, kinetic share, start cost and weight), one run per offset of
    its s; a candidate that starts or stops the engine pays the config's hysteresis
    (`reward.switch_charges_kj`). Returns traces (runs, T, N_SIGNALS), the runs in the order of the configs and their offsets; `shares` (runs, T), if
    given, receives the engine share each step applied (after the shield); `bar` (a progress
    bar), if given, advances a step at a time."""
    sizes = [len(offsets) for offsets in s_offsets]
    charges = np.array([switch_charges_kj(r) for r in reward_cfgs]).reshape(-1, 2)
    start_kj, stop_kj = (np.repeat(charges[:, j], sizes) for j in range(2))
    # The candidates' argmin needs no residual policy's: its count is unused here.
    setup = Setup.build(veh, cyc, env, reward_cfgs[0], candidates.size)
    episodes = EpisodeBatch(setup, int(sum(sizes)))
    rewards = [make_reward(veh, r, env.cs_soc_margin) for r in reward_cfgs]
    rng = np.random.default_rng(0)  # unused: the runs start on the cycle, at init_soc
    for b in range(episodes.n_runs):
        episodes.reset_run(b, rng, init_soc)
    offsets = np.concatenate([np.asarray(o, dtype=np.float64) for o in s_offsets])
    bounds = np.cumsum([0, *sizes])
    s = np.empty(episodes.n_runs)
    for i in range(1, len(cyc)):
        for reward, lo, hi in zip(rewards, bounds[:-1], bounds[1:], strict=True):
            s[lo:hi] = episodes.equivalence(reward, np.arange(lo, hi))
        applied = episodes.step(episodes.actions.greedy_actions(
            episodes, candidates, s + offsets, start_kj, stop_kj))[2]
        if shares is not None:
            shares[:, i] = applied
        if bar is not None:
            bar.update(1)
    return np.stack(episodes.traces)


def _with(reward_cfg: Mapping[str, Any], **values: Any) -> dict[str, Any]:
    return {**dict(reward_cfg), **values}


def _crossing(values: np.ndarray, goal: float, grid: np.ndarray) -> tuple[float, float]:
    """The two neighbouring grid points between which `values` (rising along `grid`) crosses
    `goal`; the end pair where it does not."""
    above = np.flatnonzero(values >= goal)
    k = int(above[0]) if above.size else len(grid) - 1
    k = min(max(k, 1), len(grid) - 1)
    return float(grid[k - 1]), float(grid[k])


def _s0_spans(run: Callable[[list[np.ndarray]], np.ndarray],
              goals: Sequence[Sequence[tuple[Any, float]]], settings: Mapping[str, Any],
              steps: int, bar: Any) -> list[list[tuple[float, float]]]:
    """Per config (one per entry of `goals`) and per (measure, goal) of it: the two neighbouring
    s0 between which the measure crosses its goal. `run(grids)` runs the configs, config c at
    each s0 of grids[c], on the fit cycle (`steps` steps). A coarse grid over [s0_low, s0_high]
    first; where a measure is above its goal already at s0_low (or still below it at s0_high),
    that config runs once more on an extension of the grid to `s0_extended`'s bound on that
    side. Without it the fit stopped at the bracket's edge: the 2022 Yaris Hybrid calibrated on
    two real training days (regeneration in town, a 0.76 kWh battery) kept s0 1.527 and ended
    0.021-0.027 high, outside the tolerance, because even s0_low = 1.5 held the charge up."""
    low, high, n = (float(settings["s0_low"]), float(settings["s0_high"]),
                    int(settings["s0_coarse_points"]))
    floor, ceiling = (float(x) for x in settings["s0_extended"])
    coarse = np.linspace(low, high, n)
    traces = run([coarse] * len(goals))
    parts = np.split(traces, len(goals))
    below = np.linspace(min(floor, low), low, n)[:-1]
    above = np.linspace(high, max(ceiling, high), n)[1:]
    extra = []
    for part, pairs in zip(parts, goals, strict=True):
        values = [measure(part) for measure, _ in pairs]
        low_short = any(v[0] >= goal for v, (_, goal) in zip(values, pairs, strict=True))
        high_short = any(v[-1] < goal for v, (_, goal) in zip(values, pairs, strict=True))
        extra.append(np.concatenate([below if low_short and floor < low else [],
                                     above if high_short and ceiling > high else []]))
    grids = [coarse] * len(goals)
    if any(e.size for e in extra):
        if bar is not None:
            bar.total += steps
            bar.refresh()
        more = run(extra)
        sizes = np.cumsum([e.size for e in extra])[:-1]
        grids = [np.concatenate([coarse, e]) for e in extra]
        parts = [np.concatenate([p, m]) for p, m in zip(parts, np.split(more, sizes), strict=True)]
    spans = []
    for grid, part, pairs in zip(grids, parts, goals, strict=True):
        order = np.argsort(grid, kind="stable")
        spans.append([_crossing(measure(part)[order], goal, grid[order])
                      for measure, goal in pairs])
    return spans


def calibration_cycles(base: Cycle, settings: Mapping[str, Any]) -> list[Cycle]:
    """The charge-sustaining calibration's cycles: the fit cycle (`base`, `aecms.fit_cycle`) and
    `aecms.variants.count` variants of it from the cycle generator (hev_rl/sim/augment.py;
    crops, seeded), training data all. The fit cycle alone cannot tell a controller that
    sustains the charge only on it (k = 1: 99.96 % of DP on WLTP-C3, 91.2 % on UDDS ending 0.052
    high, Prius) from one that sustains it anywhere; a crop of its urban phases can."""
    from hev_rl.sim.augment import make_cycle_sampler

    variants = dict(settings["variants"])
    count, seed = int(variants.pop("count")), int(variants.pop("seed"))
    sampler = make_cycle_sampler(base, {**variants, "enabled": True})
    rng = np.random.default_rng(seed)
    return [base] + [_to_last_stop(sampler(rng)) for _ in range(count)]


def _to_last_stop(cyc: Cycle) -> Cycle:
    """A crop cut back to its last standstill, as every benchmark cycle ends. A crop that ends
    at speed reads the kinetic reference's lowered SOC as a deficit: the 2022 Yaris Hybrid's
    0.76 kWh battery, on a crop of WLTP-C3 ending at 33 m/s, ended 0.18 below its start with the
    setting (kinetic share 0.6, k 40) that ends WLTP-C3 itself balanced, so the calibration kept
    one that ends WLTP-C3 0.06 high."""
    stops = np.flatnonzero(cyc.speed_mps == 0.0)
    last = int(stops[-1]) if stops.size else 0
    return crop_cycle(cyc, 0, last + 1, cyc.name) if 0 < last < len(cyc) - 1 else cyc


def _calibration_bar(veh: Vehicle, steps: int) -> Any:
    from hev_rl.progress import progress_bar

    return progress_bar(steps, f"calibrating A-ECMS for {veh.scenario_name} (once; kept in "
                               f"{cache_dir()})", unit="step", leave=False)


def _fit_goals(veh: Vehicle, cyc: Cycle, init_soc: float, target: float, kinetic: float
               ) -> dict[str, tuple[Any, float]]:
    """Per fit rule, (the measure of a batch of traces that s0 moves, the goal it is fitted to):
    the SOC's mean at the reference's mean, or the end SOC at the start."""
    reference = target - kinetic_soc(veh, cyc.speed_mps, kinetic)
    return {"mean": (lambda t: t[:, :, P.SOC].mean(axis=1), float(reference.mean())),
            "final": (lambda t: t[:, -1, P.SOC], init_soc)}


def calibrate_cs(veh: Vehicle, preset: Preset, fit_cycle: Cycle) -> Calibration:
    """A-ECMS's charge-sustaining settings for `veh`, chosen on training data only (module
    docstring): for every (k, kinetic share) of the grids, s0 fitted on the fit cycle by each
    rule (a coarse grid of s0 run at once, extended where the rule's SOC does not cross its goal
    in it, then a fine one between the grid points where it crosses); then every such setting run
    on the calibration cycles, and the one kept that ends within `soc_tolerance` of the start
    on each of them at the least mean SOC-corrected fuel (each cycle's relative to its best
    setting's; `_least_within_tolerance`)."""
    settings, env, reward_cfg = preset.settings, preset.env, preset.reward
    start_cost_kj = float(reward_cfg.get("start_cost_kj", 0.0))
    cycles = calibration_cycles(fit_cycle, settings)
    cyc = cycles[0]
    candidates = candidate_actions(int(settings["candidates"]))
    combos = [(float(k), float(kin)) for k in settings["soc_feedback_grid"]
              for kin in settings["soc_ref_kinetic_grid"]]
    base_s0 = float(settings["s0_low"])
    cfgs = [_with(reward_cfg, soc_feedback=k, soc_ref_kinetic=kin, equivalence_factor=base_s0,
                  equivalence_factor_scale=1.0) for k, kin in combos]
    start = Setup.build(veh, cyc, env, cfgs[0], candidates.size)
    init_soc, target = start.init_soc, float(start.reward.coeffs["soc_ref"])

    def goals(kin: float) -> dict[str, tuple[Any, float]]:
        return _fit_goals(veh, cyc, init_soc, target, kin)

    # the bar's steps: two passes on the fit cycle and one on each calibration cycle, twice
    # where starts cost (the hysteresis stage)
    passes = (2 * (len(cyc) - 1) + sum(len(c) - 1 for c in cycles)) * (2 if start_cost_kj else 1)
    bar = _calibration_bar(veh, passes)
    # 1. s0 per (k, kinetic share, fit rule), on the fit cycle
    spans = _s0_spans(lambda grids: run_greedy(veh, cyc, env, cfgs, [g - base_s0 for g in grids],
                                               candidates, bar=bar),
                      [list(goals(kin).values()) for _, kin in combos], settings, len(cyc) - 1,
                      bar)
    points = int(settings["s0_fine_points"])
    fine_grids = [np.concatenate([np.linspace(lo, hi, points) for lo, hi in pair])
                  for pair in spans]
    traces = run_greedy(veh, cyc, env, cfgs, [g - base_s0 for g in fine_grids], candidates,
                        bar=bar)
    fitted = []  # (k, kinetic, rule, s0)
    offset = 0
    for c, ((k, kin), grid) in enumerate(zip(combos, fine_grids, strict=True)):
        part = traces[offset:offset + grid.size]
        offset += grid.size
        for rule, (measure, goal) in goals(kin).items():
            fitted.append((c, k, kin, rule,
                           float(grid[int(np.argmin(np.abs(measure(part) - goal)))])))
    # 2. every fitted setting on every calibration cycle
    fuel = np.empty((len(cycles), len(fitted)))
    d_soc = np.empty_like(fuel)
    for j, member in enumerate(cycles):
        offsets = [np.array([s0 - base_s0 for cc, *_, s0 in fitted if cc == c])
                   for c in range(len(combos))]
        traces = run_greedy(veh, member, env, cfgs, offsets, candidates, init_soc, bar=bar)
        order = [i for c in range(len(combos)) for i, f in enumerate(fitted) if f[0] == c]
        fuel[j, order], d_soc[j, order] = _scored(veh, member, traces, start_cost_kj)
    i, relative, worst_d_soc = _least_within_tolerance(fuel, d_soc, settings)
    _, k, kin, rule, s0 = fitted[i]
    calib = Calibration(False, round(s0, 4), k, kin, rule, cyc.name, float(fuel[0, i]),
                        float(d_soc[0, i]), candidates.size, len(cycles) - 1,
                        float(relative[i]), float(worst_d_soc[i]))
    if start_cost_kj:
        calib = _hysteresis(veh, env, cycles, calib, reward_cfg, candidates, init_soc,
                            goals(calib.soc_ref_kinetic)[calib.fit], settings, bar)
    bar.close()
    return calib


def _scored(veh: Vehicle, cyc: Cycle, traces: np.ndarray, start_cost_kj: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """(scored fuel: SOC-corrected fuel + the start cost, kWh; end SOC - start) per run."""
    metrics = batch_metrics(veh, cyc, traces)
    fuel = metrics["soc_corrected_fuel_kwh"] + metrics["engine_starts"] * start_cost_kj / 3600.0
    return fuel, metrics["final_soc"] - metrics["init_soc"]


def _least_within_tolerance(fuel: np.ndarray, d_soc: np.ndarray, settings: Mapping[str, Any]
                            ) -> tuple[int, np.ndarray, np.ndarray]:
    """The setting (a column of `fuel`, cycles x settings) of least mean fuel relative to each
    cycle's best among those ending within `soc_tolerance` of the start on every cycle; with
    the relative fuel and the worst |end SOC - start|. Where none does, the tolerance is
    widened to `soc_tolerance_widening` x the least worst miss. Keeping the setting that misses
    by least, whatever its fuel, kept for the 2022 Yaris Hybrid on two real training days (its
    s0 bracket extended) one 9.6 % dearer there than each cycle's best: its 0.76 kWh battery takes
    one stop's regeneration from 23 m/s as 0.13 of SOC, so the SOC at the last stop of a crop and
    of the whole days differed by 0.047-0.08 in each of the 48 settings tried."""
    relative = (fuel / fuel.min(axis=1, keepdims=True)).mean(axis=0)
    worst_d_soc = np.abs(d_soc).max(axis=0)
    tol = float(settings["soc_tolerance"])
    if worst_d_soc.min() > tol:
        tol = float(settings["soc_tolerance_widening"]) * float(worst_d_soc.min())
    keys = [(worst_d_soc[i] > tol, relative[i] if worst_d_soc[i] <= tol else worst_d_soc[i])
            for i in range(fuel.shape[1])]
    return min(range(fuel.shape[1]), key=keys.__getitem__), relative, worst_d_soc


def _hysteresis(veh: Vehicle, env: EnvSettings, cycles: list[Cycle], calib: Calibration,
                reward_cfg: Mapping[str, Any], candidates: np.ndarray, init_soc: float,
                fit_goal: tuple[Any, float], settings: Mapping[str, Any], bar: Any
                ) -> Calibration:
    """The hysteresis where starts cost (a production controller's: an engine started only where
    starting saves more than start_weight x the start's price, stopped under a demand for power
    only where stopping saves more than stop_weight x it): every pair of `start_weight_grid` x
    `stop_weight_grid`, each with s0 refitted on the fit cycle by the calibration's rule (a
    hysteresis moves the charge's balance), then all on the calibration cycles, the pair of least
    mean scored fuel among those ending within the tolerance on each; k and the kinetic share
    as calibrated (at the preset's weights). `fit_goal`: the calibration's rule, (measure, goal)."""
    pairs = [(float(a), float(b)) for a in settings["start_weight_grid"]
             for b in settings["stop_weight_grid"]]
    base = aecms_reward(calib, reward_cfg)
    cfgs = [_with(base, start_weight=a, stop_weight=b) for a, b in pairs]
    cyc, s0 = cycles[0], calib.equivalence_factor
    measure, goal = fit_goal
    spans = _s0_spans(lambda grids: run_greedy(veh, cyc, env, cfgs, [g - s0 for g in grids],
                                               candidates, init_soc, bar=bar),
                      [[(measure, goal)]] * len(pairs), settings, len(cyc) - 1, bar)
    points = int(settings["s0_fine_points"])
    fine = [np.linspace(*span[0], points) for span in spans]
    traces = run_greedy(veh, cyc, env, cfgs, [g - s0 for g in fine], candidates, init_soc,
                        bar=bar)
    refit = [float(g[int(np.argmin(np.abs(measure(traces[c * points:(c + 1) * points])
                                           - goal)))]) for c, g in enumerate(fine)]
    fuel = np.empty((len(cycles), len(pairs)))
    d_soc = np.empty_like(fuel)
    for j, member in enumerate(cycles):
        traces = run_greedy(veh, member, env, cfgs, [np.array([r - s0]) for r in refit],
                            candidates, init_soc, bar=bar)
        fuel[j], d_soc[j] = _scored(veh, member, traces, float(reward_cfg["start_cost_kj"]))
    i, relative, worst = _least_within_tolerance(fuel, d_soc, settings)
    return replace(calib, equivalence_factor=round(refit[i], 4), start_weight=pairs[i][0],
                   stop_weight=pairs[i][1], fit_soc_corrected_fuel_kwh=float(fuel[0, i]),
                   fit_d_soc=float(d_soc[0, i]), variants_fuel_ratio=float(relative[i]),
                   variants_worst_d_soc=float(worst[i]))


def calibrate_trip(veh: Vehicle, preset: Preset, fit_trip: Cycle) -> Calibration:
    """A-ECMS's trip settings for `veh` (from full, the SOC line in distance), chosen on the
    fit trip (`aecms.trip.fit_trip`; module docstring): every (scale, k) of the grids at once."""
    settings, env, reward_cfg = preset.settings, preset.env, preset.reward
    trip_settings = settings["trip"]
    cyc = fit_trip
    candidates = candidate_actions(int(settings["candidates"]))
    end_soc = veh.min_soc + float(reward_cfg["trip_end_soc_margin"])
    combos = [(float(scale), float(k)) for scale in trip_settings["scale_grid"]
              for k in trip_settings["soc_feedback_grid"]]
    cfgs = [_with(reward_cfg, equivalence_factor="auto", equivalence_factor_scale=scale,
                  soc_feedback=k) for scale, k in combos]
    with _calibration_bar(veh, len(cyc) - 1) as bar:
        traces = run_greedy(veh, cyc, env, cfgs, [np.zeros(1)] * len(combos), candidates,
                            bar=bar)
    fuel = batch_metrics(veh, cyc, traces)["soc_corrected_fuel_kwh"]
    tol = float(settings["soc_tolerance"])
    best = None
    for c, (scale, k) in enumerate(combos):
        d_soc = float(traces[c, -1, P.SOC] - end_soc)
        key = (d_soc > tol, float(fuel[c]))  # a run that leaves charge unused is not kept
        if best is None or key < best[0]:
            best = (key, Calibration(True, round(scale / veh.fc_peak_eff, 4), k, 0.0,
                                     f"scale {scale}", cyc.name, float(fuel[c]), d_soc,
                                     candidates.size))
    return best[1]


# The code a calibration depends on: a cached one is used only while these files are unchanged.
_SOURCES = ("controllers/aecms.py", "optimal/kernels.py", "powersplit/actions.py",
            "powersplit/episodes.py", "powersplit/reward.py", "powersplit/settings.py",
            "powersplit/setup.py", "sim/physics.py", "sim/augment.py", "sim/cycle.py",
            "sim/vehicle.py")


def cache_dir() -> Path:
    """Where calibrations are kept between processes: $HEV_RL_CACHE, else ~/.cache/hev-rl."""
    root = os.environ.get("HEV_RL_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "hev-rl") / "aecms"


def cache_key(veh: Vehicle, preset: Preset, fit_cycle: Cycle) -> str:
    """A digest of everything a calibration depends on: the vehicle's inputs, the settings, the
    preset's environment and reward it runs in (experiment=cs or trip: its shield, map, reward
    shape), the fit cycle's trace and the source of the code that runs it."""
    import hashlib

    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    digest.update(json.dumps({"params": dict(veh.params), "trip": bool(preset.trip),
                              "settings": dict(preset.settings), "env": dict(preset.env.config),
                              "reward": dict(preset.reward)},
                             sort_keys=True, default=str).encode())
    for array in (fit_cycle.time_s, fit_cycle.speed_mps, fit_cycle.grade):
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    for name in _SOURCES:
        digest.update((package / name).read_bytes())
    return digest.hexdigest()[:32]


_CALIBRATIONS: dict[str, Calibration] = {}


def calibration(veh: Vehicle, preset: Preset, fit_cycle: Cycle) -> Calibration:
    """`calibrate_cs` or `calibrate_trip` for `veh` on `fit_cycle`: computed once and kept in
    `cache_dir()` (a minute per vehicle) and in the process, keyed by everything it depends on
    (`cache_key`)."""
    from hev_rl import runs

    key = cache_key(veh, preset, fit_cycle)
    if key in _CALIBRATIONS:
        return _CALIBRATIONS[key]
    path = cache_dir() / f"{key}.json"
    calib = None
    if path.is_file():
        try:
            calib = Calibration(**json.loads(path.read_text()))
        except (ValueError, TypeError):
            pass  # a damaged or older file: calibrate again and replace it
    if calib is None:
        calib = (calibrate_trip(veh, preset, fit_cycle) if preset.trip
                 else calibrate_cs(veh, preset, fit_cycle))
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            runs.write_atomic(path, json.dumps(calib.summary(), indent=1))
        except OSError:
            pass  # no cache where nothing can be written: calibrated again next time
    _CALIBRATIONS[key] = calib
    return calib


def aecms_reward(calib: Calibration, reward_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The preset's reward with A-ECMS's calibrated coefficients: what it takes the argmax of."""
    if calib.trip:
        return _with(reward_cfg, equivalence_factor=calib.equivalence_factor,
                     equivalence_factor_scale=1.0, soc_feedback=calib.soc_feedback)
    return _with(reward_cfg, equivalence_factor=calib.equivalence_factor,
                 equivalence_factor_scale=1.0, soc_feedback=calib.soc_feedback,
                 soc_ref_kinetic=calib.soc_ref_kinetic, start_weight=calib.start_weight,
                 stop_weight=calib.stop_weight)


class AecmsController(EpisodeController):
    """A-ECMS in its preset's environment: each step the candidate of least equivalent fuel at
    its calibrated price (`run_greedy` with one setting: the same run)."""

    name = "aecms"

    def __init__(self, veh: Vehicle, preset: Preset, calib: Calibration, fit_cycle: Cycle):
        self.preset, self.calibration = preset, calib
        self.reward_config = aecms_reward(calib, preset.reward)
        self.candidates = candidate_actions(calib.candidates)
        # The environment it was calibrated in, on its fit cycle (`episodes` moves it to each
        # cycle it drives).
        super().__init__(Setup.build(veh, fit_cycle, preset.env, self.reward_config,
                                     calib.candidates))

    def act(self, episodes: EpisodeBatch) -> np.ndarray:
        return episodes.actions.greedy_actions(episodes, self.candidates, episodes.equivalence(),
                                               *switch_charges_kj(self.reward_config))

    def drive(self, cyc: Cycle, init_soc: float | None = None) -> Result:
        return self.drive_with_shares(cyc, init_soc)[0]

    def drive_with_shares(self, cyc: Cycle, init_soc: float | None = None
                          ) -> tuple[Result, np.ndarray]:
        """The run, and the engine share it applied per step (after the shield)."""
        shares = np.zeros((1, len(cyc)))
        traces = run_greedy(self.setup.vehicle, cyc, self.preset.env, [self.reward_config],
                            [np.zeros(1)], self.candidates, init_soc, shares)
        return result_from_traces(self.setup.vehicle, cyc, self.name, traces), shares[0]

