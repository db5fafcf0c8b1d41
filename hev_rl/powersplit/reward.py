"""The environment's per-step reward: the paper's, or an equivalent-fuel reward (`reward.type`).

paper (conf/reward/paper.yaml, Wu et al. eq. 3):
    r = -a1 (fc_kw_in + ess_kw_out) dt - a2 [miss > speed_tol_mps] - a3 [(soc_ref - soc) > beta]
        - a2_per_mps miss
  Its energy term sums to a1 x total_kwh (in kJ): a kWh from the battery counts as a kWh of fuel.

equivalent_fuel (conf/reward/equivalent_fuel.yaml): the cost ECMS minimises, with its SOC feedback,
    r = -a1 (fc_kw_in + s ess_kw_out) dt - a2 [miss > speed_tol_mps] - a2_per_mps miss
    s = s0 + soc_feedback (soc_ref - soc_prev) / (max_soc - min_soc)
    s0 = equivalence_factor x equivalence_factor_scale
  s prices a kW of battery output in kW of fuel: it is Pontryagin's costate of the charge (the
  fuel that a kWh taken now costs later), so with it the value of the battery's charge is in
  the step's own reward, and the feedback on the SOC at the step's start (adaptive ECMS) keeps
  the charge sustained. s0 = "auto" is 1 / fc_peak_eff: a battery kWh replaced by the engine at
  its best efficiency, a property of the vehicle. s0 = "fit" is the mean price of charge on the
  training cycle: the s0 at which the reward's own greedy policy keeps the SOC at soc_ref on
  average over that cycle, so that the feedback term averages zero
  (`hev_rl.resolve.fit_equivalence_factor`).
  It is fitted once, on the cycle the environment is built on (training: the training cycle),
  and `hev-rl train` writes the number into the run's config.yaml, so that every evaluation
  of the run uses the training cycle's s0 (ECMS's bisection fits s to each cycle it drives; the
  reward cannot know the cycle ahead). Results are reported in FASTSim's metrics all the same.

  start_cost_kj (0 = off): a start's fuel-equivalent cost, kJ, charged in the step that starts
  the engine (-a1 x start_cost_kj): what the charge-sustaining benchmarks score beside the
  SOC-corrected fuel (`hev_rl.sim.drive.scored_fuel_kwh`; the value and its source:
  conf/experiment/cs.yaml). start_weight and stop_weight: what the reward's step-wise argmax
  (A-ECMS, the residual policy's split) charges in its Hamiltonian a candidate that starts the
  engine and one that stops it under a demand for power, x start_cost_kj: a production
  controller's hysteresis (`switch_charges_kj`; A-ECMS's calibration sets them); the reward
  itself charges a start its price.

  soc_ref "trip" (a plug-in hybrid on a trip longer than its electric range): the reference falls
  linearly with the distance driven, from the episode's start SOC to min_soc +
  trip_end_soc_margin at the trip's end (`trip_soc_reference`), the line ECMS follows on a
  depleting trip (hev_rl/optimal/ecms.py); with it the battery is spread over the whole trip
  instead of being emptied first. The caller passes the reference of each step's start.

  soc_integral (soc_ref "trip" only; a gain ki, 0 = off): s gains ki x J / window, J the integral
  of (reference - SOC) over the share of the trip driven (SOC x share, from the trip's start;
  the caller keeps it). With the proportional feedback alone the SOC settles where k's pull
  balances the difference between s0 and the trip's own price of charge: on an urban trip
  (low power, a lower price) 0.01-0.03 above the line all the way, so the battery is not
  spent by the trip's end; the integral term takes that offset out (docs/trips.md).

  soc_ref_kinetic (a share, 0 = off): the reference is lowered by that share of the vehicle's
  kinetic energy at the step's start, in SOC (`kinetic_soc`), the room the next stop's
  regeneration will fill: a sustaining policy then arrives at a stop from high speed below its
  target by about what braking returns, instead of at it (NEDC's last stop, from 120 km/h,
  returns up to +0.025 SOC to a policy that held the target before it,
  scripts/studies/final_stop_regen.py at da6eb31, docs/charge_sustaining.md). The rule-based
  strategy keeps a speed-dependent regen buffer for the same reason. It reads only the present
  speed, so the reward stays causal.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError, finite_nonnegative
from hev_rl.sim import physics as P
from hev_rl.sim.drive import cs_start_soc
from hev_rl.sim.vehicle import Vehicle

REWARD_TYPES = ("paper", "equivalent_fuel")
# reward.equivalence_factor: a number, or one of these (resolved per vehicle, see above).
EQUIVALENCE_RULES = ("auto", "fit", "aecms")
# The keys each type reads (and `type`); any other key is an error.
REWARD_KEYS = {
    "paper": ("a1", "a2", "a3", "soc_ref", "beta", "speed_tol_mps", "a2_per_mps"),
    "equivalent_fuel": ("a1", "equivalence_factor", "soc_feedback", "soc_ref", "a2",
                        "speed_tol_mps", "a2_per_mps", "trip_end_soc_margin",
                        "equivalence_factor_scale", "soc_ref_kinetic", "start_cost_kj",
                        "start_weight", "stop_weight"),
}
# reward.electric_baseline_price: the step's own s (a function of the state: gamma 0 only), or s0
# (a function of the cycle alone: any gamma).
BASELINE_PRICES = ("step", "s0")
# soc_ref values resolved per vehicle (a number is taken as it is).
SOC_REFS = ("cs", "trip")


def kinetic_soc(veh: Vehicle, speed_mps: np.ndarray | float, share: float) -> np.ndarray:
    """`share` of the vehicle's kinetic energy at `speed_mps`, in SOC (of ess_max_kwh): what
    soc_ref_kinetic lowers the SOC reference by."""
    kinetic_kwh = 0.5 * veh.veh_kg * np.square(speed_mps) / 3.6e6
    return share * kinetic_kwh / max(veh.ess_max_kwh, 1e-9)


def trip_soc_reference(start_soc: float | np.ndarray, end_soc: float,
                       share_driven: np.ndarray) -> np.ndarray:
    """SOC reference of soc_ref "trip": linear in the share of the trip's distance driven
    (0 at the start, 1 at the end), from `start_soc` to `end_soc`."""
    return start_soc + (end_soc - start_soc) * np.asarray(share_driven, dtype=np.float64)


def electric_battery_kw(veh: Vehicle, demand_kw: np.ndarray) -> np.ndarray:
    """The battery output (kW) that driving a cycle power (`demand_kw`) electrically takes,
    estimated with the motor at its peak efficiency: positive power through the motor plus the
    aux load, out of the battery at its one-way efficiency; negative power (braking) back in
    through both, the motor's and the battery's limits left out."""
    demand_kw = np.asarray(demand_kw, dtype=np.float64)
    eff_one_way = veh.mc_peak_eff * veh.kernel.ess_eff_sqrt
    drive_kw = np.maximum(demand_kw, 0.0) / eff_one_way
    regen_kw = np.minimum(demand_kw, 0.0) * eff_one_way
    return drive_kw + regen_kw + veh.aux_in_kw / veh.kernel.ess_eff_sqrt


def reward_type(reward_cfg: Mapping[str, Any]) -> str:
    """The type of a reward config; configs written before `type` existed are the paper's."""
    kind = reward_cfg.get("type", "paper")
    if kind not in REWARD_TYPES:
        raise HevRlError(f"reward.type={kind!r}: allowed {', '.join(REWARD_TYPES)}")
    return kind


def coefficient(key: str, value: Any) -> float:
    """A reward coefficient as a finite number >= 0, or a one-line error naming reward.<key>."""
    return finite_nonnegative(f"reward.{key}", value)


def switch_charges_kj(coeffs: Mapping[str, Any]) -> tuple[float, float]:
    """The step-wise argmax's hysteresis (kJ): what its Hamiltonian charges a candidate that
    starts the engine and one that stops it while the road asks for power (start_cost_kj x
    start_weight, start_cost_kj x stop_weight; 0, 0 where starts are free)."""
    price = float(coeffs.get("start_cost_kj", 0.0))
    return (price * float(coeffs.get("start_weight", 1.0)),
            price * float(coeffs.get("stop_weight", 0.0)))


@dataclass(frozen=True)
class Reward:
    """A checked reward: `kind` and its coefficients, with "auto" and "cs" resolved for one
    vehicle. Call it on a batch of steps."""

    kind: str
    coeffs: Mapping[str, float]
    soc_window: float
    # soc_ref "trip": the reference moves with the trip (the caller passes it each step), ending
    # at trip_end_soc; coeffs["soc_ref"] is then unused.
    trip: bool = False
    trip_end_soc: float = float("nan")
    # soc_ref_kinetic's SOC per (m/s)^2 of the speed at the step's start (`kinetic_soc` at 1 m/s).
    kinetic_soc_per_mps2: float = 0.0
    # electric_baseline: the vehicle whose electric drive prices each step's baseline (the
    # caller passes the steps' cycle power); None = off.
    baseline_veh: Vehicle | None = None
    # electric_baseline_price "s0": the baseline priced at s0 alone, not the step's s (then it
    # is a function of the cycle alone, which no action changes)
    baseline_at_s0: bool = False
    # soc_integral (soc_ref "trip" only): the gain on the integral of the SOC's shortfall
    # below the trip line over the share of the trip driven (the caller passes the integral,
    # in SOC x share); 0 = off.
    integral_gain: float = 0.0

    def __call__(self, prev: np.ndarray, rows: np.ndarray, cycle_mps: np.ndarray,
                 dt_s: np.ndarray, soc_ref: np.ndarray | None = None,
                 demand_kw: np.ndarray | None = None,
                 soc_integral: np.ndarray | None = None) -> np.ndarray:
        """Rewards of the steps from rows `prev` to rows `rows` (B, N_SIGNALS); `soc_ref` (B,)
        is the trip reference at each step's start (soc_ref "trip" only), `demand_kw` (B,) each
        step's cycle power (electric_baseline only), `soc_integral` (B,) the integral at each
        step's start (soc_integral > 0 only)."""
        c = self.coeffs
        miss_mps = np.abs(cycle_mps - rows[:, P.MPS_ACH])
        penalty = c["a2"] * (miss_mps > c["speed_tol_mps"]) + c["a2_per_mps"] * miss_mps
        if self.kind == "paper":
            drawn_kw = rows[:, P.FC_KW_IN] + rows[:, P.ESS_KW_OUT]
            low_soc = (c["soc_ref"] - rows[:, P.SOC]) > c["beta"]
            return -c["a1"] * drawn_kw * dt_s - c["a3"] * low_soc - penalty
        s = self.equivalence(prev[:, P.SOC], soc_ref, prev[:, P.MPS_ACH], soc_integral)
        equivalent_kw = rows[:, P.FC_KW_IN] + s * rows[:, P.ESS_KW_OUT]
        if self.baseline_veh is not None:
            if demand_kw is None:
                raise HevRlError("reward.electric_baseline needs each step's cycle power")
            price = (self.coeffs["equivalence_factor"] * self.coeffs["equivalence_factor_scale"]
                     if self.baseline_at_s0 else s)
            equivalent_kw = equivalent_kw - price * electric_battery_kw(self.baseline_veh,
                                                                        demand_kw)
        reward = -c["a1"] * equivalent_kw * dt_s - penalty
        if c.get("start_cost_kj", 0.0):
            # A start's fuel-equivalent cost (the metrics' start_cost term), charged in the step
            # that starts the engine: one that gave nothing the step before gives power now.
            starts = (rows[:, P.FC_KW_OUT] > 0.0) & ~(prev[:, P.FC_KW_OUT] > 0.0)
            reward = reward - c["a1"] * c["start_cost_kj"] * starts
        return reward

    def soc_shortfall(self, soc: np.ndarray, soc_ref: np.ndarray | None = None,
                      speed_mps: np.ndarray | float = 0.0) -> np.ndarray:
        """The reference less the SOC (`equivalence`'s feedback acts on it): the trip line's
        (soc_ref "trip", `soc_ref` at each step) or soc_ref, lowered by the kinetic share at
        `speed_mps`."""
        if self.trip:
            if soc_ref is None:
                raise HevRlError("reward.soc_ref=trip needs the trip's SOC reference of each step")
            ref = np.asarray(soc_ref, dtype=np.float64)
        else:
            ref = self.coeffs["soc_ref"]
        if self.kinetic_soc_per_mps2:
            ref = ref - self.kinetic_soc_per_mps2 * np.square(speed_mps)
        return ref - soc

    def equivalence(self, soc: np.ndarray, soc_ref: np.ndarray | None = None,
                    speed_mps: np.ndarray | float = 0.0,
                    soc_integral: np.ndarray | None = None) -> np.ndarray:
        """The equivalent-fuel reward's s at a SOC (kW fuel per kW battery output); `soc_ref`
        is the trip reference there (soc_ref "trip", which needs it), `speed_mps` the speed
        there (soc_ref_kinetic lowers the reference by a share of its kinetic energy),
        `soc_integral` the integral of (reference - SOC) over the share of the trip driven so
        far (soc_integral > 0, which needs it)."""
        c = self.coeffs
        s0 = c["equivalence_factor"] * c["equivalence_factor_scale"]
        s = s0 + c["soc_feedback"] * self.soc_shortfall(soc, soc_ref, speed_mps) / self.soc_window
        if self.integral_gain:
            if soc_integral is None:
                raise HevRlError("reward.soc_integral > 0 needs the integral of each run's SOC "
                                 "shortfall below the trip line")
            # The proportional term alone leaves the SOC a steady distance above the line
            # wherever the trip's price of charge is below s0 (urban driving); the integral
            # moves s until the SOC is on it.
            s = s + self.integral_gain * np.asarray(soc_integral) / self.soc_window
        return s


def make_reward(veh: Vehicle, reward_cfg: Mapping[str, Any], cs_soc_margin: float) -> Reward:
    """The reward of `reward_cfg` (a complete reward group) for `veh`, checked.

    soc_ref "cs" is the charge-sustaining start (`cs_start_soc`: min_soc + env.cs_soc_margin);
    "trip" (equivalent_fuel only) the line in distance to min_soc + trip_end_soc_margin;
    equivalence_factor "auto" is 1 / fc_peak_eff.
    """
    kind = reward_type(reward_cfg)
    coeffs: dict[str, float] = {}
    trip = reward_cfg.get("soc_ref") == "trip"
    if trip and kind != "equivalent_fuel":
        raise HevRlError(f"reward.soc_ref=trip: allowed with reward.type=equivalent_fuel only, "
                         f"not {kind}")
    for key in REWARD_KEYS[kind]:
        value = reward_cfg[key]
        if key == "soc_ref" and value == "cs":
            value = cs_start_soc(veh, float(cs_soc_margin))
        elif key == "soc_ref" and value == "trip":
            value = float("nan")  # the reference comes with each step
            coeffs[key] = value
            continue
        elif key == "soc_ref" and isinstance(value, str):
            raise HevRlError(f"reward.soc_ref={value!r}: allowed {', '.join(SOC_REFS)} or a "
                             "number (SOC)")
        elif key == "equivalence_factor" and value == "auto":
            value = 1.0 / veh.fc_peak_eff
        elif key == "equivalence_factor" and value in ("fit", "aecms"):
            raise HevRlError(f"reward.equivalence_factor={value} needs a cycle to fit on (fit) "
                             "or A-ECMS's calibration (aecms): resolve the reward with "
                             "hev_rl.resolve.resolve_env first")
        elif key == "equivalence_factor" and isinstance(value, str):
            raise HevRlError(f"reward.equivalence_factor={value!r}: allowed a number >= 0 or "
                             f"{', '.join(EQUIVALENCE_RULES)}")
        coeffs[key] = coefficient(key, value)
        if key == "soc_ref" and not coeffs[key] <= 1:
            raise HevRlError(f"reward.soc_ref={value}: a SOC must lie in [0, 1]")
    end_soc = float("nan")
    if trip:
        end_soc = veh.min_soc + coeffs["trip_end_soc_margin"]
        if not end_soc < veh.max_soc:
            raise HevRlError(f"reward.trip_end_soc_margin={coeffs['trip_end_soc_margin']}: the "
                             f"trip's end SOC min_soc + margin must lie below max_soc "
                             f"{veh.max_soc}")
    kinetic = coeffs.get("soc_ref_kinetic", 0.0)
    if not 0.0 <= kinetic <= 1.0:
        raise HevRlError(f"reward.soc_ref_kinetic={kinetic}: allowed a share of the kinetic "
                         "energy in [0, 1] (0 = off)")
    baseline = reward_cfg.get("electric_baseline", False) if kind == "equivalent_fuel" \
        else False
    if not isinstance(baseline, bool):
        raise HevRlError(f"reward.electric_baseline={baseline!r}: allowed true, false")
    price = reward_cfg.get("electric_baseline_price", "step") if kind == "equivalent_fuel" \
        else "step"
    if price not in BASELINE_PRICES:
        raise HevRlError(f"reward.electric_baseline_price={price!r}: allowed "
                         f"{', '.join(BASELINE_PRICES)}")
    gain = reward_cfg.get("soc_integral", 0.0) if kind == "equivalent_fuel" else 0.0
    if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not 0 <= gain < float("inf"):
        raise HevRlError(f"reward.soc_integral={gain!r}: must be a finite number >= 0 (0 = off)")
    if gain and not trip:
        raise HevRlError(f"reward.soc_integral={gain}: integrates the SOC's distance from the "
                         "trip line, needs reward.soc_ref=trip")
    return Reward(kind, coeffs, max(veh.max_soc - veh.min_soc, 1e-9), trip, end_soc,
                  float(kinetic_soc(veh, 1.0, kinetic)), veh if baseline else None,
                  price == "s0", float(gain))


def check_fixed_reference(cfg: Mapping[str, Any]) -> None:
    """A fitted or calibrated equivalence factor holds the SOC at a fixed reference."""
    if cfg["soc_ref"] == "trip":
        raise HevRlError(f"reward.equivalence_factor={cfg['equivalence_factor']} holds the SOC "
                         "at a fixed soc_ref (cs or a number); with soc_ref=trip give auto or a "
                         "number")
