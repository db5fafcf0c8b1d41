"""A composed config resolved, once, into what every consumer reads.

Every setting that is more than its value is decided here, before any environment is built:
  * a group's defaults for what a caller left out (`group_defaults`: conf/env/default.yaml,
    conf/reward/<type>.yaml);
  * the env settings checked (`EnvSettings`), with the start SOC the vehicle gives them;
  * the reward's price of charge: `equivalence_factor: fit` (the mean price on the cycle the
    environment is built on, `fit_equivalence_factor`) or `aecms` (A-ECMS's calibration for
    the vehicle: its s0, k and kinetic share), written as numbers, so that a run's config.yaml
    records what it trained with and every later evaluation prices charge alike;
  * A-ECMS's preset environment, settings and calibration (`aecms_preset`, `aecms_calibration`);
  * vehicles and cycles by name, number or file (`resolve_vehicle`, `resolve_cycle`).

`resolve_env` gives the `Setup` the Gymnasium env, transfer and tune build on;
`resolve_training` a training's whole config (its checks, the agent's settings, the cycle
generator), which `hev_rl.train` and `hev_rl.tune` train from.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from hev_rl.agent.settings import DDPGSettings
from hev_rl.controllers.aecms import AecmsController, Calibration, Preset, calibration
from hev_rl.errors import HevRlError, closest
from hev_rl.optimal.problem import Settings, settings_from_config
from hev_rl.powersplit.episodes import CycleSampler
from hev_rl.powersplit.reward import check_fixed_reference, coefficient, kinetic_soc, reward_type
from hev_rl.powersplit.settings import RESIDUAL_POLICIES, EnvSettings
from hev_rl.powersplit.setup import Setup, start_soc
from hev_rl.sim.cycle import Cycle, load_cycle
from hev_rl.sim.drive import cs_start_soc
from hev_rl.sim.vehicle import Vehicle, load_vehicle

# What the reward's write-back records for a fitted or calibrated price (the run's config.yaml).
PRICE_KEYS = ("equivalence_factor", "equivalence_factor_scale", "soc_feedback", "soc_ref_kinetic",
              "start_weight", "stop_weight")


# --- vehicles, cycles, group defaults ---------------------------------------------------------

def resolve_vehicle(vehicle: str | int | Path | Vehicle) -> Vehicle:
    """A `Vehicle` from a config name ('prius'), a FASTSim DB number (12), a FASTSim vehicle
    file (.csv, .yaml) or a Vehicle."""
    from hev_rl.config import load_group_config, vehicle_from_config, vehicle_names
    from hev_rl.sim.vehicle_file import is_vehicle_file, load_vehicle_file

    if isinstance(vehicle, Vehicle):
        return vehicle
    if isinstance(vehicle, bool):
        raise HevRlError(f"vehicle={vehicle!r}: give a vehicle name, a FASTSim DB row number or "
                         "a FASTSim vehicle file")
    if isinstance(vehicle, (int, np.integer)) or (isinstance(vehicle, str) and vehicle.isdigit()):
        return load_vehicle(int(vehicle))
    if isinstance(vehicle, Path) or is_vehicle_file(vehicle):
        return load_vehicle_file(vehicle)
    names = vehicle_names()
    if vehicle not in names:
        raise HevRlError(f"unknown vehicle {vehicle!r}{closest(str(vehicle), names)}; allowed: "
                         f"{', '.join(names)}, a FASTSim DB row number, or a FASTSim vehicle "
                         "file (.csv or .yaml)")
    return vehicle_from_config(load_group_config("vehicle", str(vehicle)))


def resolve_cycle(cycle: str | Path | Cycle) -> Cycle:
    return cycle if isinstance(cycle, Cycle) else load_cycle(cycle)


def group_defaults(group: str, given: Mapping[str, Any] | None) -> dict[str, Any]:
    """A config group's default file (env: conf/env/default.yaml; reward: its type's preset,
    conf/reward/<type>.yaml), updated with what was given; an unknown key is an error."""
    from hev_rl.conf_files import load_group_config

    if given is not None:
        given = OmegaConf.to_container(given, resolve=True) if not isinstance(given, dict) else given
    name = "default" if group == "env" else reward_type(given or {})
    base = OmegaConf.to_container(load_group_config(group, name), resolve=True)
    if given is not None:
        unknown = set(given) - set(base)
        if unknown:
            raise HevRlError(f"unknown {group} key(s) {sorted(unknown)}; allowed: {sorted(base)}")
        base.update(given)
    return base


def env_settings(env_cfg: Mapping[str, Any] | None) -> EnvSettings:
    """An env config (the defaults for what it leaves out), checked."""
    return EnvSettings.from_config(group_defaults("env", env_cfg))


# --- A-ECMS: its preset, settings and calibration ---------------------------------------------

def aecms_settings() -> dict[str, Any]:
    """conf/optimal.yaml's `aecms` section."""
    from hev_rl.conf_files import conf_dir

    cfg = OmegaConf.to_container(OmegaConf.load(conf_dir() / "optimal.yaml"), resolve=True)
    return cfg["aecms"]


def aecms_preset(trip: bool, settings: Mapping[str, Any] | None = None,
                 overrides: Sequence[str] = ()) -> Preset:
    """The environment and reward A-ECMS runs in (experiment=cs, or experiment=trip from full,
    with any Hydra `overrides` of env and reward, e.g. reward.start_cost_kj=0) and its settings
    (default: conf/optimal.yaml's)."""
    from hev_rl.config import compose

    cfg = compose("train", [f"experiment={'trip' if trip else 'cs'}", *overrides])
    reward = OmegaConf.to_container(cfg.reward, resolve=True)
    # the settings carry the variants and the kinetic grid (`reward_aecms_settings`); the
    # reward's own copies are no part of the problem
    reward.pop("aecms_variants", None)
    reward.pop("aecms_soc_ref_kinetic_grid", None)
    return Preset(bool(trip), env_settings(OmegaConf.to_container(cfg.env, resolve=True)),
                  reward, dict(settings or aecms_settings()))


def reward_aecms_settings(reward_cfg: Mapping[str, Any]) -> dict[str, Any] | None:
    """conf/optimal.yaml's `aecms` settings with what an equivalence_factor=aecms reward names
    in place of theirs: its aecms_fit_cycle, its aecms_variants' keys over aecms.variants'
    (e.g. experiment=cs_real's windows of training days) and its aecms_soc_ref_kinetic_grid;
    None where it names none of them."""
    fit_cycle, variants = reward_cfg.get("aecms_fit_cycle"), reward_cfg.get("aecms_variants")
    kinetic_grid = reward_cfg.get("aecms_soc_ref_kinetic_grid")
    if not fit_cycle and not variants and kinetic_grid is None:
        return None
    settings = aecms_settings()
    if fit_cycle:
        settings["fit_cycle"] = str(fit_cycle)
    if kinetic_grid is not None:
        shares = list(kinetic_grid) if isinstance(kinetic_grid, Sequence) \
            and not isinstance(kinetic_grid, str) else []
        if not shares or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                 and 0.0 <= x <= 1.0 for x in shares):
            raise HevRlError(f"reward.aecms_soc_ref_kinetic_grid={kinetic_grid!r}: must be a "
                             "non-empty list of shares of the kinetic energy in [0, 1], or null")
        settings["soc_ref_kinetic_grid"] = [float(x) for x in shares]
    if variants:
        from hev_rl.conf_files import load_group_config

        if not isinstance(variants, Mapping):
            raise HevRlError(f"reward.aecms_variants={variants!r}: must be a mapping of "
                             "aecms.variants or train.cycle_augment keys, or null")
        augment = load_group_config("train", "default").cycle_augment
        allowed = set(settings["variants"]) | set(augment) - {"enabled"}
        unknown = sorted(set(variants) - allowed)
        if unknown:
            raise HevRlError(f"reward.aecms_variants: unknown key(s) {unknown}; allowed: "
                             f"{sorted(allowed)}")
        settings["variants"] = {**settings["variants"], **variants}
    return settings


def aecms_fit_cycle(preset: Preset) -> Cycle:
    """The cycle A-ECMS is calibrated on: aecms.fit_cycle (CS) or aecms.trip.fit_trip."""
    settings = preset.settings
    return resolve_cycle(settings["trip"]["fit_trip"] if preset.trip else settings["fit_cycle"])


def aecms_calibration(vehicle: str | int | Path | Vehicle, trip: bool,
                      settings: Mapping[str, Any] | None = None,
                      overrides: Sequence[str] = ()) -> Calibration:
    """A-ECMS's calibration for `vehicle` (a preset name, DB row, file or Vehicle; cached:
    `hev_rl.controllers.aecms.calibration`)."""
    preset = aecms_preset(trip, settings, overrides)
    return calibration(resolve_vehicle(vehicle), preset, aecms_fit_cycle(preset))


def aecms_controller(vehicle: str | int | Path | Vehicle, trip: bool,
                     settings: Mapping[str, Any] | None = None,
                     overrides: Sequence[str] = ()) -> AecmsController:
    """A-ECMS for `vehicle` (a preset name, DB row, file or Vehicle), calibrated (once) on
    training data, in its preset's environment (with `overrides`, as `aecms_preset`)."""
    veh = resolve_vehicle(vehicle)
    preset = aecms_preset(trip, settings, overrides)
    fit_cycle = aecms_fit_cycle(preset)
    return AecmsController(veh, preset, calibration(veh, preset, fit_cycle), fit_cycle)


# --- the benchmarks' settings ---------------------------------------------------------------

def optimal_settings(**overrides: Any) -> Settings:
    """conf/optimal.yaml's settings for DP and ECMS (with env.a_max and env.cs_soc_margin from
    conf/env/default.yaml), any field of `Settings` overridden by keyword."""
    from dataclasses import fields, replace

    from hev_rl.conf_files import conf_dir, load_group_config

    cfg = OmegaConf.load(conf_dir() / "optimal.yaml")
    cfg.env = load_group_config("env", "default")
    unknown = set(overrides) - {f.name for f in fields(Settings)}
    if unknown:
        raise HevRlError(f"unknown setting(s) {sorted(unknown)}; allowed: "
                         f"{', '.join(f.name for f in fields(Settings))}")
    return replace(settings_from_config(cfg), **overrides).check()


# --- the reward's price of charge ---------------------------------------------------------------

def fit_equivalence_factor(veh: Vehicle, cyc: Cycle, init_soc: float, soc_ref: float,
                           soc_feedback: float, soc_ref_kinetic: float = 0.0) -> float:
    """The s0 at which the equivalent-fuel reward's greedy policy (ECMS, one step's look-ahead,
    with the reward's SOC feedback around `soc_ref`) driving `cyc` from `init_soc` holds the SOC
    at `soc_ref` on average: there the feedback term averages zero, and s0 is the cycle's mean
    price of charge. Fitting the final SOC instead over-prices charge for a vehicle whose cycle
    ends in a climb it cannot power alone: the 2016 BMW i3 REx on WLTP-C3's extra-high phase,
    s0 2.98 against 2.63 here, at which its greedy policy reaches 93 % of DP on UDDS instead of
    98 % (docs/design.md, "The equivalent-fuel reward"). With `soc_ref_kinetic` the reference
    moves with the trace's speed (on the trace, the speed the reward reads) and the fit holds
    the SOC at the reference's mean."""
    from hev_rl.optimal.ecms import bisect_equivalence, mean_soc
    from hev_rl.optimal.problem import make_problem

    settings = optimal_settings(ecms_soc_feedback=float(soc_feedback))
    problem = make_problem(veh, cyc, float(init_soc), settings)
    reference = float(soc_ref) - kinetic_soc(veh, cyc.speed_mps, float(soc_ref_kinetic))
    s0, _, _, _ = bisect_equivalence(problem, reference, mean_soc, float(reference.mean()),
                                     settings.ecms_s_low, settings.ecms_s_high)
    return float(s0)


def resolve_reward(veh: Vehicle, cyc: Cycle, reward_cfg: Mapping[str, Any] | None,
                   env: EnvSettings, init_soc: float) -> dict[str, Any]:
    """A reward config (its type's defaults for what it leaves out) with its price of charge a
    number: equivalence_factor "fit" is its value on `cyc` from `init_soc` (rounded to 1e-4),
    "aecms" A-ECMS's calibrated s0, k and kinetic share for `veh`; any other config as it is."""
    cfg = group_defaults("reward", reward_cfg)
    rule = cfg.get("equivalence_factor")
    if reward_type(cfg) != "equivalent_fuel" or rule not in ("fit", "aecms"):
        return cfg
    check_fixed_reference(cfg)
    if rule == "aecms":
        if cfg["soc_ref"] != "cs":
            raise HevRlError("reward.equivalence_factor=aecms is A-ECMS's charge-sustaining "
                             "calibration: it needs reward.soc_ref=cs")
        # A-ECMS calibrated on the problem this reward poses: its start's price and whether the
        # engine may charge the battery (the rest of experiment=cs as it is), on the fit cycle
        # and variants the reward names (real days: experiment=cs_real), else conf/optimal.yaml's
        calib = aecms_calibration(veh, trip=False, settings=reward_aecms_settings(cfg), overrides=(
            f"reward.start_cost_kj={float(cfg.get('start_cost_kj', 0.0))}",
            f"env.load_shifting={bool(env.load_shifting)}"))
        cfg.update(equivalence_factor=calib.equivalence_factor, equivalence_factor_scale=1.0,
                   soc_feedback=calib.soc_feedback, soc_ref_kinetic=calib.soc_ref_kinetic,
                   start_weight=calib.start_weight, stop_weight=calib.stop_weight)
        return cfg
    soc_ref = cfg["soc_ref"]
    soc_ref = cs_start_soc(veh, env.cs_soc_margin) if soc_ref == "cs" else coefficient(
        "soc_ref", soc_ref)
    feedback = coefficient("soc_feedback", cfg["soc_feedback"])
    kinetic = coefficient("soc_ref_kinetic", cfg.get("soc_ref_kinetic", 0.0))
    cfg["equivalence_factor"] = round(fit_equivalence_factor(veh, cyc, init_soc, soc_ref,
                                                             feedback, kinetic), 4)
    return cfg


# --- one environment ---------------------------------------------------------------------------

def resolve_env(vehicle: str | int | Path | Vehicle, cycle: str | Path | Cycle,
                env_cfg: Mapping[str, Any] | None = None,
                reward_cfg: Mapping[str, Any] | None = None) -> Setup:
    """The `Setup` of an environment of `vehicle` built on `cycle`: the env and reward configs
    (their defaults for what they leave out), checked, the price of charge resolved on `cycle`
    and the start SOC."""
    veh, cyc = resolve_vehicle(vehicle), resolve_cycle(cycle)
    if not veh.is_hybrid:
        raise HevRlError(veh.no_split("learn"))
    env = env_settings(env_cfg)
    reward = resolve_reward(veh, cyc, reward_cfg, env, start_soc(veh, cyc, env))
    candidates = aecms_settings()["candidates"] if env.policy in RESIDUAL_POLICIES else 2
    return Setup.build(veh, cyc, env, reward, int(candidates))


def recorded_prices(setup: Setup) -> dict[str, float]:
    """The reward's price of charge as `Setup.reward` holds it (numbers), for a run's config:
    PRICE_KEYS of an equivalent-fuel reward; {} for the paper's."""
    coeffs = setup.reward.coeffs
    return {key: coeffs[key] for key in PRICE_KEYS if key in coeffs}


# --- a training -----------------------------------------------------------------------------

def check_train_config(cfg: DictConfig) -> None:
    """What the composition cannot check of a training config: the seed, the loop's settings
    (train.*), and how the reward and the agent fit together; the agent's own settings are
    checked by `DDPGSettings.from_config`."""
    t = cfg.train
    seed = cfg.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise HevRlError(f"seed={seed!r}: must be an integer from 0 to 2**63 - 1")
    for key in ("episodes", "torch_threads", "tensorboard_every", "eval_every_episodes"):
        _positive_integer(f"train.{key}", t[key])
    DDPGSettings.from_config(cfg.agent)
    stop_at = t.interrupt_at_step
    if stop_at is not None and (isinstance(stop_at, bool) or not isinstance(stop_at, int)
                                or stop_at < 1):
        raise HevRlError(f"train.interrupt_at_step={stop_at!r}: must be null or a step >= 1")
    gamma = cfg.agent.gamma
    if (cfg.reward.get("electric_baseline", False) and gamma != 0
            and cfg.reward.get("electric_baseline_price", "step") == "step"):
        raise HevRlError(f"reward.electric_baseline=true needs agent.gamma=0 (not {gamma}), "
                         "or reward.electric_baseline_price=s0: "
                         "with gamma > 0 a state-only reward term moves the optimum")
    if not 0 <= t.init_soc_spread <= 1:
        raise HevRlError(f"train.init_soc_spread={t.init_soc_spread}: must be in [0, 1]")
    if not 0 <= t.get("trip_ref_spread", 0.0) <= 1:
        raise HevRlError(f"train.trip_ref_spread={t.trip_ref_spread}: must be in [0, 1]")
    soc_ref = cfg.reward.get("soc_ref")
    # An unknown soc_ref string is the reward's own error to name (make_reward).
    valid_other = soc_ref == "cs" or (isinstance(soc_ref, (int, float))
                                      and not isinstance(soc_ref, bool))
    if t.get("trip_ref_spread", 0.0) and valid_other:
        raise HevRlError(f"train.trip_ref_spread={t.trip_ref_spread}: needs reward.soc_ref=trip "
                         f"(the reference it moves), not {cfg.reward.get('soc_ref')!r}")
    for ep in t.checkpoint_episodes or []:
        _positive_integer("train.checkpoint_episodes[]", ep)


def _positive_integer(name: str, value: Any) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    if not ok or int(value) != value:
        raise HevRlError(f"{name}={value!r}: must be a positive integer")


@dataclass(frozen=True)
class Training:
    """A training's config resolved (`resolve_training`): `cfg` is what its config.yaml records
    (a fitted or calibrated price of charge as numbers), `setup` the training environment on
    the training cycle, `agent` the agent's checked settings, `sampler` the cycle generator
    (None: every episode on the training cycle)."""

    cfg: DictConfig
    setup: Setup
    agent: DDPGSettings
    sampler: CycleSampler | None


def resolve_training(cfg: DictConfig) -> Training:
    """Check a composed training config and resolve it, once, before anything is built."""
    from hev_rl.config import vehicle_from_config
    from hev_rl.sim.augment import make_cycle_sampler
    from hev_rl.sim.cycle import cycle_from_config

    check_train_config(cfg)
    agent = DDPGSettings.from_config(cfg.agent)
    veh = vehicle_from_config(cfg.vehicle)
    cyc = cycle_from_config(cfg.cycle)
    sampler = make_cycle_sampler(cyc, OmegaConf.to_container(cfg.train.cycle_augment))
    reward_cfg = OmegaConf.to_container(cfg.reward, resolve=True)
    setup = resolve_env(veh, cyc, OmegaConf.to_container(cfg.env, resolve=True), reward_cfg)
    cfg = copy.deepcopy(cfg)
    if reward_cfg.get("equivalence_factor") in ("fit", "aecms"):
        # The environment fitted it on the training cycle from the run's start (fit), or took
        # A-ECMS's calibration (aecms: s0, k and the kinetic share); saved as numbers, so that
        # every later evaluation of the run (on any cycle) prices charge alike.
        for key, value in recorded_prices(setup).items():
            cfg.reward[key] = value
    return Training(cfg, setup, agent, sampler)
