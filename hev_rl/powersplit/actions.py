"""The agent's action u in [-1, 1] to the engine's share of the cycle power, as the loop takes it.

  engine_share       the linear and deadband maps: a share in [0, a_max]
  engine_kw_share    the engine_kw map: u x fc_max_kw as a share of the step's demand
  ramp_ahead_floor_kw
                     the shield's look-ahead floor, read from the trace ahead
  ActionMap          all of it for the runs of an `EpisodeBatch`, with the engine's deadband,
                     and the equivalent-fuel argmin over candidate actions (`greedy_actions`:
                     A-ECMS's step; the residual policy's split, `split_actions`)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hev_rl.errors import HevRlError
from hev_rl.optimal.kernels import greedy_choice
from hev_rl.powersplit.reward import switch_charges_kj
from hev_rl.powersplit.settings import RESIDUAL_POLICIES
from hev_rl.sim import physics as P
from hev_rl.sim.vehicle import Vehicle

# The greedy (adaptive-ECMS) action's price of falling behind the trace, in reward units per m/s:
# far above any step's equivalent fuel (a few kJ), so that the trace is held wherever a candidate
# holds it.
GREEDY_MISS_PRICE = 1.0e5


# Load shifting: the greedy's candidates also hold these shares of the step's demand, as engine
# powers (u = share x demand / fc_max_kw), so that the engine can give just what the road asks
# and fine fractions of a low demand, which a grid over the engine's range steps over.
DEMAND_SHARES = np.linspace(0.1, 1.0, 10)


def _per_run(value: float | np.ndarray, n: int) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))


def candidate_actions(n: int) -> np.ndarray:
    """u = -1 (engine off) and n - 1 engine powers evenly spaced up to fc_max_kw (the engine_kw
    map: u x fc_max_kw), lowest first, so that ties go to engine off."""
    if not (isinstance(n, int) and n >= 2):
        raise HevRlError(f"aecms.candidates={n!r}: must be an integer >= 2")
    return np.concatenate([[-1.0], np.linspace(1.0 / (n - 1), 1.0, n - 1)])


def engine_share(u: np.ndarray, a_max: float, action_map: str) -> np.ndarray:
    """Agent action u in [-1, 1] -> engine power / cycle power in [0, a_max] (the linear and
    deadband maps; engine_kw needs the step's demand: `engine_kw_share`)."""
    u = np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0)
    if action_map == "linear":
        return a_max * (u + 1.0) / 2.0
    return a_max * np.maximum(u, 0.0)


def engine_kw_share(u: np.ndarray, fc_max_kw: float, demand_kw: np.ndarray,
                    a_max: float) -> np.ndarray:
    """The engine_kw map: u <= 0 is engine off, u > 0 asks the engine for u x fc_max_kw, applied
    as that power's share of the step's cycle power (`demand_kw`), at most a_max; no share where
    the step asks for no power (braking, standing).

    Why: the engine's efficiency depends on its power, not on its share of the demand; in a share
    the best operating point moves with every change of demand, in kW it is one action."""
    u = np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0)
    engine_kw = fc_max_kw * np.maximum(u, 0.0)
    demand_kw = np.asarray(demand_kw, dtype=np.float64)
    positive = demand_kw > 1e-9
    share = np.where(positive, engine_kw / np.where(positive, demand_kw, 1.0), 0.0)
    return np.minimum(share, a_max)


def engine_min_kw(veh: Vehicle, eff_share: float) -> float:
    """The least engine output the engine_kw map gives: the lowest at which the engine runs at
    `eff_share` x its peak efficiency or better (0: no deadband)."""
    if not eff_share:
        return 0.0
    good = np.flatnonzero(veh.fc_eff_array >= eff_share * veh.fc_peak_eff)
    return float(veh.fc_kw_out_array[good[0]]) if good.size else 0.0


def ramp_ahead_floor_kw(time_s: np.ndarray, demand_kw: np.ndarray, motor_kw: float,
                        fc_ramp_kw_per_s: float, ahead_s: float,
                        energy_kwh: float | np.ndarray = np.inf, motor_eff: float = 1.0,
                        aux_kw: float = 0.0) -> float | np.ndarray:
    """The shield's look-ahead floor for the step about to be taken (sample 0 of the arrays,
    which run from that step on): the least engine output from which the engine's ramp limit
    (`fc_ramp_kw_per_s`) still lets it give, at every sample j within `ahead_s` after it, what
    the motor cannot:

        floor = max(0, max over t_j - t_0 <= ahead_s of demand_kw[j] - motor_j
                       - fc_ramp_kw_per_s (t_j - t_0))

    motor_j is `motor_kw`, or less where the battery's deliverable charge above min_soc
    (`energy_kwh`) runs out: each step before j is taken to drive on the motor as far as it can
    (battery output = motor output / `motor_eff` + `aux_kw`), regeneration left out.
    `energy_kwh` may be an array (runs on the same trace with different charges): the floor is
    then one per run.

    Why: an engine left off (or turned down) until the motor runs short starts from where it is
    under its ramp limit (fc_max_kw / fc_sec_to_peak_pwr per second) and the car falls behind:
    before a hard acceleration, and where the battery reaches min_soc. Read from the trace ahead,
    as a navigation system gives it, the engine can be ready in time, at the least output that
    keeps up."""
    left_kwh = np.array(energy_kwh, dtype=np.float64)  # a copy: it is drawn down below
    floor = np.zeros_like(left_kwh)
    t0 = float(time_s[0])
    for j in range(len(time_s)):
        lead_s = float(time_s[j]) - t0
        if lead_s > ahead_s + 1e-9:
            break
        dt_s = float(time_s[j] - time_s[j - 1]) if j > 0 else 1.0
        # What the battery can still give the motor in step j: FASTSim bounds the battery's
        # output by the charge left (ess_cap_dischg).
        battery_kw = np.maximum(left_kwh * 3.6e3 / dt_s - aux_kw, 0.0)
        motor_j = np.minimum(motor_kw, battery_kw * motor_eff)
        demand_j = float(demand_kw[j])
        floor = np.maximum(floor, demand_j - motor_j - fc_ramp_kw_per_s * lead_s)
        left_kwh = left_kwh - (np.minimum(max(demand_j, 0.0), motor_j) / motor_eff
                               + aux_kw) * dt_s / 3.6e3
    floor = np.maximum(floor, 0.0)
    return float(floor) if floor.ndim == 0 else floor


class ActionMap:
    """The action of each run of an `EpisodeBatch` as the loop takes it (the setup's map,
    deadband and shield look-ahead), and the equivalent-fuel argmin over candidate actions."""

    def __init__(self, setup: Any):
        veh, env = setup.vehicle, setup.env
        self.setup = setup
        self.a_max = env.a_max
        self.action_map = env.action_map
        self.ahead_s = env.shield_ahead_s
        self.engine_min_kw = engine_min_kw(veh, env.engine_min_eff_share)
        # What the motor can give at most (its rating, within what the battery can give after
        # the aux load): the look-ahead floor asks the engine for the rest.
        self.motor_kw = min(veh.mc_max_kw, float(P.safe_drive_kw(
            veh.kernel, max(veh.ess_max_kw - veh.aux_in_kw, 0.0))))
        self.residual_candidates = (candidate_actions(setup.residual_candidates)
                                    if env.policy in RESIDUAL_POLICIES else None)
        self.policy = env.policy
        self.load_shifting = env.load_shifting
        self.min_on_s = env.min_engine_on_s
        self.max_fc_eff_kw = float(veh.kernel.max_fc_eff_kw)

    def shares(self, episodes: Any, u: np.ndarray, runs: np.ndarray | None = None) -> np.ndarray:
        """The engine shares that actions u give the runs `runs` (default: every run, in order;
        a run may repeat, to score several candidate actions of one run): the action map, the
        engine's deadband and the shield's look-ahead floor, as `EpisodeBatch.step` applies
        them."""
        runs = np.arange(episodes.n_runs) if runs is None else np.asarray(runs)
        u = np.reshape(np.asarray(u, dtype=np.float64), runs.size)
        if self.load_shifting:
            # engine_kw with load-point shifting: the loop takes the engine's power in kW
            # (physics.ENGINE_KW), not capped at the demand
            share = self.setup.vehicle.fc_max_kw * np.maximum(np.clip(u, -1.0, 1.0), 0.0)
            if self.engine_min_kw:
                share = np.where(share < self.engine_min_kw, 0.0, share)
        elif self.action_map == "engine_kw":
            demand = episodes.next_demand_kw()[runs]
            share = engine_kw_share(u, self.setup.vehicle.fc_max_kw, demand, self.a_max)
            if self.engine_min_kw:
                # Engine off where it would give less than its least useful output (the share
                # is capped at the demand, so a small demand gives a sliver whatever u asks).
                share = np.where(share * demand < self.engine_min_kw, 0.0, share)
        else:
            share = engine_share(u, self.a_max, self.action_map)
        if self.ahead_s:
            share = np.maximum(share, self._floors(episodes, runs, ahead=True)[runs])
        if self.min_on_s:
            share = np.maximum(share, self._floors(episodes, runs, ahead=False)[runs])
        return share

    def _floors(self, episodes: Any, runs: np.ndarray, ahead: bool) -> np.ndarray:
        """A floor on each run's engine for the step about to be taken (`ahead`: the shield's
        look-ahead, else the minimum on-time's hold), in the loop's unit: kW with load
        shifting, else a share of the step's cycle power (above a_max where the engine must
        give more than the demand asks for: the motor then charges)."""
        floor_kw = self.ahead_floor_kw if ahead else self._held_kw
        floor = np.zeros(episodes.n_runs)
        demand_kw = episodes.next_demand_kw()
        if episodes.n_runs > 1 and episodes.same_place() and ahead:
            if demand_kw[0] > 1e-9:
                floor = floor_kw(episodes, np.arange(episodes.n_runs))
                if not self.load_shifting:
                    floor = floor / demand_kw[0]
            return floor
        for b in np.unique(runs):
            if demand_kw[b] > 1e-9:
                value = floor_kw(episodes, int(b))
                floor[b] = value if self.load_shifting else value / demand_kw[b]
        return floor

    def _held_kw(self, episodes: Any, b: int) -> float:
        """env.min_engine_on_s: an engine started less than that ago gives at least
        min(cycle power, max_fc_eff_kw), as FASTSim's control keeps a forced-on engine."""
        row = episodes.traces[b][episodes.index[b]]
        if not (row[P.FC_KW_OUT] > 0.0 and row[P.FC_TIME_ON_S] < self.min_on_s):
            return 0.0
        return min(float(episodes.next_demand_kw()[b]), self.max_fc_eff_kw)

    def ahead_floor_kw(self, episodes: Any, b: int | np.ndarray) -> float | np.ndarray:
        """The shield's look-ahead floor of run b's next step (kW; `ramp_ahead_floor_kw`), from
        the trace ahead and the battery's charge now; for an array of runs on the same trace at
        the same sample (a batch of candidate controllers), one floor per run in one pass."""
        first = int(np.atleast_1d(b)[0])
        cyc, i = episodes.cycles[first], int(episodes.index[first]) + 1
        end = int(np.searchsorted(cyc.time_s, cyc.time_s[i] + self.ahead_s, side="right"))
        veh = self.setup.vehicle
        ess_kwh = (np.array([episodes.traces[r][i - 1][P.ESS_KWH] for r in b]) if np.ndim(b)
                   else episodes.traces[b][i - 1][P.ESS_KWH])
        energy_kwh = np.maximum(ess_kwh - veh.min_soc * veh.ess_max_kwh,
                                0.0) * veh.kernel.ess_eff_sqrt
        return ramp_ahead_floor_kw(cyc.time_s[i:end], episodes.demand_kw[first][i:end],
                                   self.motor_kw, veh.fc_max_kw / veh.kernel.fc_sec_to_peak_pwr,
                                   self.ahead_s, energy_kwh, veh.mc_peak_eff, veh.aux_in_kw)

    def greedy_actions(self, episodes: Any, candidates: np.ndarray, s: np.ndarray,
                       start_kj: float | np.ndarray = 0.0, stop_kj: float | np.ndarray = 0.0,
                       on_kj: float | np.ndarray = 0.0) -> np.ndarray:
        """Per run, the candidate action of least equivalent fuel, (fuel + s x battery output)
        power, for the step about to be taken, with the run's own s (`EpisodeBatch.equivalence`,
        shifted as a caller likes): the equivalent-fuel reward's step-wise argmax, which is
        adaptive ECMS (hev_rl/controllers/aecms.py), through this env's action map and shield.
        A candidate that falls behind the trace loses to any that does not (the miss priced at
        `GREEDY_MISS_PRICE` kJ per m/s); one that starts the engine pays `start_kj`, one that
        stops it while the road asks for power `stop_kj` (kJ; the hysteresis,
        `reward.switch_charges_kj`), one that runs it `on_kj` (kJ; the aecms_engine policy's
        bias); ties go to the first (list engine off first). With
        load shifting each run's candidates also hold shares of the step's demand
        (`DEMAND_SHARES`: the fine points where the demand is low). It reads the trace no
        further than the step's own demand and the shield's look-ahead."""
        candidates = np.asarray(candidates, dtype=np.float64)
        n = episodes.n_runs
        per_run = np.broadcast_to(candidates, (n, candidates.size))
        if self.load_shifting:
            demand = np.maximum(episodes.next_demand_kw(), 0.0)
            extra = np.minimum(demand[:, None] * DEMAND_SHARES[None, :]
                               / self.setup.vehicle.fc_max_kw, 1.0)
            per_run = np.concatenate([per_run, extra], axis=1)
        k = per_run.shape[1]
        runs = np.repeat(np.arange(n), k)
        share = self.shares(episodes, per_run.ravel(), runs).reshape(n, k)
        dt, mps, sin_s, cos_s, prev = episodes.step_inputs()
        best = greedy_choice(self.setup.vehicle.kernel, dt, mps, sin_s, cos_s, prev,
                             np.ascontiguousarray(share), episodes.setup.env.mode,
                             np.ascontiguousarray(np.broadcast_to(s, (n,)), dtype=np.float64),
                             GREEDY_MISS_PRICE, _per_run(start_kj, n), _per_run(stop_kj, n),
                             _per_run(on_kj, n))
        return per_run[np.arange(n), best]

    def split_actions(self, episodes: Any, u: np.ndarray) -> np.ndarray:
        """The split action (through env.action_map) that the agent's u stands for: u itself
        (env.policy direct), or A-ECMS's argmin with its s corrected by u x
        env.residual_s_range (aecms_residual), or with running the engine charged u x
        env.residual_engine_kj (aecms_engine; within env.residual_soc_band of A-ECMS's SOC
        reference, if set)."""
        if self.residual_candidates is None:
            return u
        correction = np.reshape(np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0),
                                episodes.n_runs)
        switches = switch_charges_kj(episodes.reward.coeffs)
        if self.policy == "aecms_engine":
            band = self.setup.env.residual_soc_band
            if band:
                # Beyond the band around A-ECMS's own SOC reference, the agent may only push
                # the charge back toward it: above it no pull on the engine (u < 0 charges the
                # battery), below it no hold-off (u > 0 drains it); there A-ECMS's feedback
                # alone decides, so the agent's deviations from it stay bounded.
                shortfall = episodes.soc_shortfall()
                correction = np.where(shortfall < -band, np.maximum(correction, 0.0),
                                      correction)
                correction = np.where(shortfall > band, np.minimum(correction, 0.0),
                                      correction)
            return self.greedy_actions(episodes, self.residual_candidates,
                                       episodes.equivalence(), *switches,
                                       on_kj=self.setup.env.residual_engine_kj * correction)
        return self.greedy_actions(episodes, self.residual_candidates,
                                   episodes.equivalence()
                                   + self.setup.env.residual_s_range * correction, *switches)
