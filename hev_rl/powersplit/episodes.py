"""B episodes of one vehicle, each over its own cycle, stepped together on the batched loop
(`EpisodeBatch`): what an episode is beyond the loop's rows (its cycle and where it is on it,
the cycle power ahead, the trip's share driven, the reward's state: the trip line's start and
the SOC integral), reset, step, and the state a checkpoint holds. The observation
(`ObservationSpec.features`) and the action map (`ActionMap`) read it; the Gymnasium API
(`hev_rl.env`) and the controllers (`hev_rl.controllers`) step it."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError
from hev_rl.powersplit.actions import ActionMap
from hev_rl.powersplit.reward import trip_soc_reference
from hev_rl.powersplit.setup import Setup
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.drive import check_init_soc, cs_start_soc

CycleSampler = Callable[[np.random.Generator], Cycle]


def share_driven(cyc: Cycle) -> np.ndarray:
    """The share of the trip's distance driven at each sample (0 at the first, 1 at the last),
    from `Cycle.cumulative_distance_m`; all 0 on a trace that does not move."""
    distance_m = cyc.cumulative_distance_m
    if not distance_m[-1] > 0:
        return np.zeros(len(cyc))
    return distance_m / distance_m[-1]


class EpisodeBatch:
    """B independent episodes of one vehicle, each over its own cycle, stepped together."""

    def __init__(self, setup: Setup, n_runs: int, cycle_sampler: CycleSampler | None = None):
        self.setup = setup
        self.veh = veh = setup.vehicle
        self.cycle = cycle = setup.cycle
        self.reward = setup.reward
        self.obs = setup.env.observation
        self.actions = ActionMap(setup)
        self.cycle_sampler = cycle_sampler
        self.n_runs = n_runs
        self.init_soc = setup.init_soc
        # SOC feature: over the window (the paper), or over a band around the sustaining target.
        if self.obs.soc == "band":
            self.soc_center = cs_start_soc(veh, setup.env.cs_soc_margin)
            self.soc_scale = self.obs.soc_band_halfwidth
        elif self.obs.soc == "trip":  # the centre moves with the trip (`trip_reference`)
            self.soc_center, self.soc_scale = 0.0, self.obs.soc_band_halfwidth
        else:
            self.soc_center, self.soc_scale = veh.min_soc, veh.max_soc - veh.min_soc
        self.cycles: list[Cycle] = [cycle] * n_runs
        self.cycle_demand_kw = self._demand(cycle)
        self.demand_kw: list[np.ndarray] = [self.cycle_demand_kw] * n_runs
        # Share of the trip driven per sample: for the trip observation and reference only.
        self.uses_trip = self.obs.trip or self.reward.trip
        self.cycle_share_driven = share_driven(cycle) if self.uses_trip else np.zeros(0)
        self.share_driven: list[np.ndarray] = [self.cycle_share_driven] * n_runs
        self.index = np.zeros(n_runs, dtype=np.int64)
        self.traces: list[np.ndarray] = [np.empty((len(cycle), P.N_SIGNALS))] * n_runs
        # Where each run's trip reference starts: its start SOC, or (training, with
        # train.trip_ref_spread) off it, so that the policy meets SOCs off the line.
        self.trip_ref_start = np.full(n_runs, np.nan)
        # Each run's integral J of (reference - SOC) over the share of the trip driven, to the
        # sample it is at: kept on every trip (reward.soc_integral prices it, observe_soc_integral
        # shows it, and A-ECMS runs other trip rewards on these runs).
        self.soc_integral = np.zeros(n_runs)

    # --- what the episodes are on --------------------------------------------------------------

    def _demand(self, cyc: Cycle) -> np.ndarray:
        """Cycle power per step (kW), if used: a property of the trace and the vehicle."""
        if not (self.obs.demand or self.setup.env.action_map == "engine_kw"
                or self.actions.ahead_s or self.reward.baseline_veh is not None):
            return np.zeros(0)
        demand = np.empty(len(cyc))
        P.cycle_demand_kw(self.veh.kernel, cyc.time_s, cyc.speed_mps, cyc.sin_slope,
                          cyc.cos_slope, demand)
        return demand

    def _share_driven(self, cyc: Cycle) -> np.ndarray:
        if not self.uses_trip:
            return np.zeros(0)
        return self.cycle_share_driven if cyc is self.cycle else share_driven(cyc)

    def trip_reference(self, b: int, i: int) -> float:
        """The reward's trip SOC reference of run b at sample i: from the run's start SOC (or
        the offset start `reset_run` was given) down to the trip's end SOC, linear in distance
        (`hev_rl.powersplit.reward.trip_soc_reference`)."""
        return float(trip_soc_reference(self.trip_ref_start[b], self.reward.trip_end_soc,
                                        self.share_driven[b][i]))

    def same_place(self) -> bool:
        """Whether every run is on the same trace at the same sample (one floor pass serves all)."""
        first = self.cycles[0]
        return all(c is first for c in self.cycles) and bool(np.all(self.index == self.index[0]))

    def next_demand_kw(self) -> np.ndarray:
        """Each run's cycle power of the step about to be taken (kW)."""
        return np.array([self.demand_kw[b][self.index[b] + 1] for b in range(self.n_runs)])

    def step_inputs(self) -> tuple[np.ndarray, ...]:
        """Per run, the step about to be taken: (dt, cycle speed, sin and cos of the slope, the
        row it starts from)."""
        n = self.n_runs
        dt, mps, sin_s, cos_s = (np.empty(n) for _ in range(4))
        prev = np.empty((n, P.N_SIGNALS))
        for b in range(n):
            cyc, i = self.cycles[b], int(self.index[b]) + 1
            dt[b], mps[b] = cyc.time_s[i] - cyc.time_s[i - 1], cyc.speed_mps[i]
            sin_s[b], cos_s[b] = cyc.sin_slope[i], cyc.cos_slope[i]
            prev[b] = self.traces[b][i - 1]
        return dt, mps, sin_s, cos_s, prev

    # --- reset, observe, step ------------------------------------------------------------------

    def reset_run(self, b: int, rng: np.random.Generator, init_soc: float | None = None,
                  trip_ref_offset: float = 0.0) -> None:
        """Start run b on the cycle (or a generated variant) from `init_soc` (default: the
        configured start); its trip reference, if any, starts `trip_ref_offset` from that SOC
        (clipped to the SOC window)."""
        cyc = self.cycle_sampler(rng) if self.cycle_sampler else self.cycle
        soc = self.init_soc if init_soc is None else check_init_soc(self.veh, init_soc)
        self.trip_ref_start[b] = min(max(soc + float(trip_ref_offset), self.veh.min_soc),
                                     self.veh.max_soc)
        self.demand_kw[b] = self.cycle_demand_kw if cyc is self.cycle else self._demand(cyc)
        self.share_driven[b] = self._share_driven(cyc)
        self.cycles[b] = cyc
        self.traces[b] = np.empty((len(cyc), P.N_SIGNALS))
        P.initial_row(self.veh.kernel, soc, cyc.speed_mps[0], self.traces[b][0])
        self.index[b] = 0
        self.soc_integral[b] = 0.0

    def observe(self, b: int) -> np.ndarray:
        return self.obs.features(self, b)

    def _reward_inputs(self, runs: np.ndarray) -> tuple[Any, Any, Any]:
        """(soc_ref, demand_kw, soc_integral) of the reward for the steps the runs `runs` take
        now."""
        soc_ref = None
        if self.reward.trip:  # the reference at each step's start, as the feedback reads it
            soc_ref = np.array([self.trip_reference(b, int(self.index[b]))
                                for b in range(self.n_runs)])[runs]
        demand = self.next_demand_kw()[runs] if self.reward.baseline_veh is not None else None
        integral = self.soc_integral[runs].copy() if self.reward.trip else None
        return soc_ref, demand, integral

    def equivalence(self, reward: Any = None, runs: np.ndarray | None = None) -> np.ndarray:
        """Each run's equivalent-fuel s for the step about to be taken (the reward's, or
        `reward`'s, an equivalent-fuel Reward): at the SOC, reference and speed it starts from;
        for the runs `runs` only, if given (A-ECMS's calibration prices each config's runs with
        its own reward: asked for every run, that was a quarter of a calibration's time)."""
        reward = self.reward if reward is None else reward
        runs = np.arange(self.n_runs) if runs is None else np.asarray(runs)
        if runs.size == 0:  # a config with no runs in this pass (a grid extended for others)
            return np.empty(0)
        prev = self._start_rows(runs)
        soc_ref, _, integral = self._reward_inputs(runs)
        return reward.equivalence(prev[:, P.SOC], soc_ref, prev[:, P.MPS_ACH], integral)

    def _start_rows(self, runs: np.ndarray) -> np.ndarray:
        """The rows the runs `runs` take their next step from."""
        return np.array([self.traces[b][self.index[b]] for b in runs])

    def soc_shortfall(self) -> np.ndarray:
        """Each run's SOC below the reward's reference (negative above it) at the step about to
        be taken: the distance the equivalent-fuel feedback acts on."""
        runs = np.arange(self.n_runs)
        prev = self._start_rows(runs)
        soc_ref, _, _ = self._reward_inputs(runs)
        return self.reward.soc_shortfall(prev[:, P.SOC], soc_ref, prev[:, P.MPS_ACH])

    def step(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every run one step with the agent's actions u (through the action map's
        `split_actions` and `shares`); returns rewards, truncation flags, engine shares."""
        n = self.n_runs
        runs = np.arange(n)
        u = np.asarray(u, dtype=np.float64)
        if u.size != n or not np.all(np.isfinite(u)):
            bad = u.ravel()[~np.isfinite(u.ravel())]
            raise HevRlError(f"action {float(bad[0]) if bad.size else u.tolist()!r}: "
                             + ("not a finite number" if bad.size else
                                f"expected {n} value(s), one per run")
                             + "; an action is u in [-1, 1] (clipped to it)")
        share = self.actions.shares(self, self.actions.split_actions(self, u))
        dt, mps, sin_s, cos_s, prev = self.step_inputs()
        rows = np.empty_like(prev)
        P.step_batch(self.veh.kernel, dt, mps, sin_s, cos_s, prev, share, self.setup.env.mode,
                     rows)
        soc_ref, step_kw, integral = self._reward_inputs(runs)
        truncated = np.zeros(n, dtype=bool)
        for b in range(n):
            self.index[b] += 1
            self.traces[b][self.index[b]] = rows[b]
            truncated[b] = self.index[b] == len(self.cycles[b]) - 1
            if self.reward.trip:
                self._integrate(b)
        return (self.reward(prev, rows, mps, dt, soc_ref, step_kw, soc_integral=integral),
                truncated, share)

    def _integrate(self, b: int) -> None:
        """Run b's SOC integral over the step it has just taken: (reference - SOC) at the
        step's end, times the share of the trip the step drove."""
        i = int(self.index[b])
        share = self.share_driven[b]
        shortfall = self.trip_reference(b, i) - self.traces[b][i][P.SOC]
        self.soc_integral[b] += shortfall * (share[i] - share[i - 1])

    # --- checkpoint state ----------------------------------------------------------------------

    def state(self, b: int) -> dict[str, Any]:
        """What a checkpoint needs to continue run b mid-episode."""
        cyc = self.cycles[b]
        return {"index": int(self.index[b]), "traces": self.traces[b].copy(),
                "soc_integral": float(self.soc_integral[b]),
                "trip_ref_start": float(self.trip_ref_start[b]),
                "cycle": {"name": cyc.name, "time_s": cyc.time_s.copy(),
                          "speed_mps": cyc.speed_mps.copy(), "grade": cyc.grade.copy()}}

    def restore(self, b: int, state: Mapping[str, Any]) -> None:
        c = state["cycle"]
        self.cycles[b] = Cycle(c["name"], c["time_s"], c["speed_mps"], c["grade"])
        self.demand_kw[b] = self._demand(self.cycles[b])
        self.share_driven[b] = self._share_driven(self.cycles[b])
        self.traces[b] = np.array(state["traces"])
        self.index[b] = int(state["index"])
        self.soc_integral[b] = float(state.get("soc_integral", 0.0))
        # A state saved before the reference's start was kept: the run's start SOC (no offset).
        self.trip_ref_start[b] = float(state.get("trip_ref_start", self.traces[b][0][P.SOC]))
