"""The environment's per-step reward: the paper's, or an equivalent-fuel reward (`reward.type`).

paper (conf/reward/paper.yaml, Wu et al. eq. 3):
    r = -a1 (fc_kw_in + ess_kw_out) dt - a2 [miss > speed_tol_mps] - a3 [(soc_ref - soc) > beta]
        - a2_per_mps miss
  Its energy term sums to a1 x total_kwh (in kJ): a kWh from the battery counts as a kWh of fuel.

equivalent_fuel (conf/reward/equivalent_fuel.yaml): the cost ECMS minimises, with its SOC feedback,
    r = -a1 (fc_kw_in + s ess_kw_out) dt - a2 [miss > speed_tol_mps] - a2_per_mps miss
    s = s0 + soc_feedback (soc_ref - soc_prev) / (max_soc - min_soc)
  s prices a kW of battery output in kW of fuel: it is Pontryagin's costate of the charge (the
  fuel that a kWh taken now costs later), so with it the value of the battery's charge is in
  the step's own reward, and the feedback on the SOC at the step's start (adaptive ECMS) keeps
  the charge sustained. s0 = "auto" is 1 / fc_peak_eff: a battery kWh replaced by the engine at
  its best efficiency, a property of the vehicle. s0 = "fit" is the mean price of charge on the
  training cycle: the s0 at which the reward's own greedy policy keeps the SOC at soc_ref on
  average over that cycle, so that the feedback term averages zero (`fit_equivalence_factor`).
  It is fitted once, on the cycle the environment is built on (training: the training cycle),
  and `hev-rl train` writes the number into the run's config.yaml, so that every evaluation
  of the run uses the training cycle's s0 (ECMS's bisection fits s to each cycle it drives; the
  reward cannot know the cycle ahead). Results are reported in FASTSim's metrics all the same.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError
from hev_rl.sim import physics as P
from hev_rl.sim.cycle import Cycle
from hev_rl.sim.run import cs_start_soc
from hev_rl.sim.vehicle import Vehicle

REWARD_TYPES = ("paper", "equivalent_fuel")
# reward.equivalence_factor: a number, or one of these (resolved per vehicle, see above).
EQUIVALENCE_RULES = ("auto", "fit")
# The keys each type reads (and `type`); any other key is an error.
REWARD_KEYS = {
    "paper": ("a1", "a2", "a3", "soc_ref", "beta", "speed_tol_mps", "a2_per_mps"),
    "equivalent_fuel": ("a1", "equivalence_factor", "soc_feedback", "soc_ref", "a2",
                        "speed_tol_mps", "a2_per_mps"),
}


def reward_type(reward_cfg: Mapping[str, Any]) -> str:
    """The type of a reward config; configs written before `type` existed are the paper's."""
    kind = reward_cfg.get("type", "paper")
    if kind not in REWARD_TYPES:
        raise HevRlError(f"reward.type={kind!r}: allowed {', '.join(REWARD_TYPES)}")
    return kind


def _number(key: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise HevRlError(f"reward.{key}={value!r} is not a number") from None
    if not np.isfinite(number) or number < 0:
        raise HevRlError(f"reward.{key}={value}: must be a finite number >= 0")
    return number


@dataclass(frozen=True)
class Reward:
    """A checked reward: `kind` and its coefficients, with "auto" and "cs" resolved for one
    vehicle. Call it on a batch of steps."""

    kind: str
    coeffs: Mapping[str, float]
    soc_window: float

    def __call__(self, prev: np.ndarray, rows: np.ndarray, cycle_mps: np.ndarray,
                 dt_s: np.ndarray) -> np.ndarray:
        """Rewards of the steps from rows `prev` to rows `rows` (B, N_SIGNALS)."""
        c = self.coeffs
        miss_mps = np.abs(cycle_mps - rows[:, P.MPS_ACH])
        penalty = c["a2"] * (miss_mps > c["speed_tol_mps"]) + c["a2_per_mps"] * miss_mps
        if self.kind == "paper":
            drawn_kw = rows[:, P.FC_KW_IN] + rows[:, P.ESS_KW_OUT]
            low_soc = (c["soc_ref"] - rows[:, P.SOC]) > c["beta"]
            return -c["a1"] * drawn_kw * dt_s - c["a3"] * low_soc - penalty
        s = self.equivalence(prev[:, P.SOC])
        equivalent_kw = rows[:, P.FC_KW_IN] + s * rows[:, P.ESS_KW_OUT]
        return -c["a1"] * equivalent_kw * dt_s - penalty

    def equivalence(self, soc: np.ndarray) -> np.ndarray:
        """The equivalent-fuel reward's s at a SOC (kW fuel per kW battery output)."""
        c = self.coeffs
        return c["equivalence_factor"] + c["soc_feedback"] * (c["soc_ref"] - soc) / self.soc_window


def make_reward(veh: Vehicle, reward_cfg: Mapping[str, Any], cs_soc_margin: float) -> Reward:
    """The reward of `reward_cfg` (a complete reward group) for `veh`, checked.

    soc_ref "cs" is the charge-sustaining start (`cs_start_soc`: min_soc + env.cs_soc_margin);
    equivalence_factor "auto" is 1 / fc_peak_eff.
    """
    kind = reward_type(reward_cfg)
    coeffs: dict[str, float] = {}
    for key in REWARD_KEYS[kind]:
        value = reward_cfg[key]
        if key == "soc_ref" and value == "cs":
            value = cs_start_soc(veh, float(cs_soc_margin))
        elif key == "equivalence_factor" and value == "auto":
            value = 1.0 / veh.fc_peak_eff
        elif key == "equivalence_factor" and value == "fit":
            raise HevRlError("reward.equivalence_factor=fit needs a cycle to fit on: resolve it "
                             "with hev_rl.reward.resolve_equivalence_factor first")
        elif key == "equivalence_factor" and isinstance(value, str):
            raise HevRlError(f"reward.equivalence_factor={value!r}: allowed a number >= 0 or "
                             f"{', '.join(EQUIVALENCE_RULES)}")
        coeffs[key] = _number(key, value)
    return Reward(kind, coeffs, max(veh.max_soc - veh.min_soc, 1e-9))


def fit_equivalence_factor(veh: Vehicle, cyc: Cycle, init_soc: float, soc_ref: float,
                           soc_feedback: float) -> float:
    """The s0 at which the equivalent-fuel reward's greedy policy (ECMS, one step's look-ahead,
    with the reward's SOC feedback around `soc_ref`) driving `cyc` from `init_soc` holds the SOC
    at `soc_ref` on average: there the feedback term averages zero, and s0 is the cycle's mean
    price of charge. Fitting the final SOC instead over-prices charge for a vehicle whose cycle
    ends in a climb it cannot power alone: the 2016 BMW i3 REx on WLTP-C3's extra-high phase,
    s0 2.98 against 2.63 here, at which its greedy policy reaches 93 % of DP on UDDS instead of
    98 % (scripts/equivalence_factor.py --s0 fit,final)."""
    from hev_rl.optimal.ecms import bisect_equivalence, mean_soc
    from hev_rl.optimal.problem import default_settings, make_problem

    settings = default_settings(ecms_soc_feedback=float(soc_feedback))
    problem = make_problem(veh, cyc, float(init_soc), settings)
    reference = np.full(len(cyc), float(soc_ref))
    s0, _, _, _ = bisect_equivalence(problem, reference, mean_soc, float(soc_ref),
                                     settings.ecms_s_low, settings.ecms_s_high)
    return float(s0)


def resolve_equivalence_factor(veh: Vehicle, cyc: Cycle, reward_cfg: Mapping[str, Any],
                               init_soc: float, cs_soc_margin: float) -> dict[str, Any]:
    """`reward_cfg` with equivalence_factor "fit" replaced by its value on `cyc` from `init_soc`
    (rounded to 1e-4; other configs are returned as they are)."""
    cfg = dict(reward_cfg)
    if reward_type(cfg) != "equivalent_fuel" or cfg.get("equivalence_factor") != "fit":
        return cfg
    soc_ref = cfg["soc_ref"]
    soc_ref = cs_start_soc(veh, float(cs_soc_margin)) if soc_ref == "cs" else _number(
        "soc_ref", soc_ref)
    feedback = _number("soc_feedback", cfg["soc_feedback"])
    cfg["equivalence_factor"] = round(fit_equivalence_factor(veh, cyc, init_soc, soc_ref,
                                                             feedback), 4)
    return cfg
