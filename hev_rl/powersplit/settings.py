"""The environment's settings (conf/env/default.yaml's keys), checked once: `EnvSettings`.

Every check names the key as the user writes it (env.<key>) and what it takes. What needs the
vehicle (the start SOC, the engine's deadband in kW) is resolved in `hev_rl.powersplit.setup`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hev_rl.errors import HevRlError
from hev_rl.powersplit.observation import ObservationSpec
from hev_rl.sim import physics as P
from hev_rl.sim.drive import shield_mode

ACTION_MAPS = ("linear", "deadband", "engine_kw")
# env.policy: "direct", the agent's u is the split (through env.action_map); "aecms_residual",
# the agent's u corrects adaptive ECMS's equivalence factor and the split is A-ECMS's argmin;
# "aecms_engine", the agent's u biases A-ECMS's argmin for or against running the engine.
POLICIES = ("direct", "aecms_residual", "aecms_engine")
RESIDUAL_POLICIES = POLICIES[1:]


def _number(key: str, value: Any, low: float, high: float, what: str,
            low_open: bool = False, high_open: bool = True) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok:
        ok = (value > low if low_open else value >= low) and (value < high if high_open
                                                               else value <= high)
    if not ok:
        raise HevRlError(f"env.{key}={value!r}: {what}")
    return float(value)


@dataclass(frozen=True)
class EnvSettings:
    """A complete env config, checked. `config` is that config itself (what a checkpoint or a
    cache key records)."""

    observation: ObservationSpec
    action_map: str
    a_max: float
    shield: str
    mode: int                # the loop's mode for the shield (physics.ACTION, SHIELD_FILL, ...)
    shield_ahead_s: float
    engine_min_eff_share: float
    policy: str
    residual_s_range: float  # aecms_residual: the largest correction of s
    residual_engine_kj: float  # aecms_engine: the largest bias on running the engine, kJ a step
    residual_soc_band: float  # aecms_engine: beyond it, u may only push the SOC back (0 = off)
    cs_soc_margin: float
    init_soc: Any            # None (FASTSim's start), "cs" or a SOC: resolved with the vehicle
    speed_scale_mps: float
    accel_scale_mps2: float
    load_shifting: bool      # engine_kw: u x fc_max_kw is the engine's kW, not capped at demand
    min_engine_on_s: float   # an engine started runs at least this long (0: off)
    config: Mapping[str, Any] = field(repr=False, compare=False)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> EnvSettings:
        """Check a complete env config (every key of conf/env/default.yaml)."""
        margin = cfg["cs_soc_margin"]
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < 1:
            raise HevRlError(f"env.cs_soc_margin={margin!r}: must be a SOC share in [0, 1)")
        if cfg["action_map"] not in ACTION_MAPS:
            raise HevRlError(f"env.action_map={cfg['action_map']!r}: allowed "
                             f"{', '.join(ACTION_MAPS)}")
        if not float(cfg["a_max"]) > 0:
            raise HevRlError(f"env.a_max={cfg['a_max']}: must be > 0")
        for key in ("speed_scale_mps", "accel_scale_mps2"):  # observation divisors
            if not float(cfg[key]) > 0:
                raise HevRlError(f"env.{key}={cfg[key]}: must be > 0")
        mode = shield_mode(cfg["shield"])
        if cfg["policy"] not in POLICIES:
            raise HevRlError(f"env.policy={cfg['policy']!r}: allowed {', '.join(POLICIES)}")
        span = engine_kj = band = 0.0
        if cfg["policy"] in RESIDUAL_POLICIES:
            if cfg["action_map"] != "engine_kw":
                raise HevRlError(f"env.policy={cfg['policy']} takes A-ECMS's argmin of the "
                                 "equivalent-fuel reward over engine powers: it needs "
                                 "reward=equivalent_fuel and env.action_map=engine_kw")
        if cfg["policy"] == "aecms_residual":
            span = _number("residual_s_range", cfg["residual_s_range"], 0.0, float("inf"),
                           "must be a number > 0 (the largest correction of s, kW fuel per kW "
                           "battery)", low_open=True)
        if cfg["policy"] == "aecms_engine":
            engine_kj = _number("residual_engine_kj", cfg.get("residual_engine_kj"), 0.0,
                                float("inf"), "must be a number > 0 (the largest bias on "
                                "running the engine, kJ a step)", low_open=True)
            band = _number("residual_soc_band", cfg.get("residual_soc_band", 0.0), 0.0, 1.0,
                           "must be a SOC distance in [0, 1) (0 = off)")
        elif cfg.get("residual_soc_band", 0.0):
            raise HevRlError(f"env.residual_soc_band={cfg['residual_soc_band']!r}: applies to "
                             f"env.policy=aecms_engine (not {cfg['policy']}); set it to 0")
        ahead_s = cfg["shield_ahead_s"]
        if isinstance(ahead_s, bool) or not isinstance(ahead_s, (int, float)) or ahead_s < 0:
            raise HevRlError(f"env.shield_ahead_s={ahead_s!r}: must be a number of seconds >= 0")
        if ahead_s > 0 and (mode & P.SHIELD_MASK) < P.SHIELD_FILL:
            raise HevRlError(f"env.shield_ahead_s={ahead_s}: a shield rule, needs env.shield "
                             f"fill or hold (not {cfg['shield']})")
        eff_share = cfg["engine_min_eff_share"]
        if isinstance(eff_share, bool) or not isinstance(eff_share, (int, float)) or \
                not 0 <= eff_share < 1:
            raise HevRlError(f"env.engine_min_eff_share={eff_share!r}: must be a number in "
                             f"[0, 1)")
        if eff_share and cfg["action_map"] != "engine_kw":
            raise HevRlError(f"env.engine_min_eff_share={eff_share}: applies to "
                             f"env.action_map=engine_kw (not {cfg['action_map']})")
        shifting = cfg.get("load_shifting", False)
        if not isinstance(shifting, bool):
            raise HevRlError(f"env.load_shifting={shifting!r}: allowed true, false")
        if shifting and cfg["action_map"] != "engine_kw":
            raise HevRlError("env.load_shifting=true gives the engine u x fc_max_kw whatever the "
                             "demand: it needs env.action_map=engine_kw (not "
                             f"{cfg['action_map']})")
        on_s = _number("min_engine_on_s", cfg.get("min_engine_on_s", 0.0), 0.0, 3600.0,
                       "must be a number of seconds in [0, 3600] (0 = off)", high_open=False)
        observation = ObservationSpec.from_config(cfg)
        if shifting:
            mode |= P.ENGINE_KW
        return cls(observation, cfg["action_map"], float(cfg["a_max"]), cfg["shield"], mode,
                   float(ahead_s), float(eff_share), cfg["policy"], span, engine_kj, band,
                   float(margin),
                   cfg["init_soc"], float(cfg["speed_scale_mps"]),
                   float(cfg["accel_scale_mps2"]), shifting, on_s, dict(cfg))
