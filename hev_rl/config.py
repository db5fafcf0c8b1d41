"""Composing `conf/` with Hydra's compose API, and turning config nodes into objects.

Commands build their config here from `key=value` overrides, exactly as Hydra's command line
would, with three conveniences that Hydra alone does not give:
  * `vehicle.<param>=V` overrides any FASTSim vehicle parameter without Hydra's `+` prefix
    (the parameter name is checked against FASTSim's list when the vehicle is built);
  * `cycle=<name>` also accepts any FASTSim bundled cycle file name and any CSV path;
  * every composition error becomes a one-line `HevRlError` naming the key and allowed values.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hev_rl.conf_files import (  # noqa: F401  (re-exported: the commands import them from here)
    conf_dir,
    cycle_names,
    group_options,
    load_cycle_config,
    load_group_config,
    vehicle_names,
)
from hev_rl.errors import HevRlError, closest

_VEHICLE_KEYS = ("name", "db_id", "file")
# The paper's transfer-test cycles (the training cycle is WLTP-C3).
PAPER_TRANSFER_CYCLES = ("udds", "hwfet", "nedc", "us06")


def _split(override: str) -> tuple[str, str]:
    if "=" not in override:
        raise HevRlError(f"override {override!r} is not of the form key=value")
    key, value = override.split("=", 1)
    return key.strip(), value.strip()


def _unquoted(value: str) -> str:
    """A value without the quotes a user put around it (a path with spaces or brackets)."""
    if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
        return value[1:-1]
    return value


def _quoted(value: str) -> str:
    """A value quoted for Hydra's override grammar, so that a path may hold ( ) = , and
    spaces."""
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


def rewrite_overrides(overrides: Sequence[str]) -> list[str]:
    """Translate the conveniences above into plain Hydra overrides."""
    from hev_rl.sim.cycle import fastsim_cycle_names
    from hev_rl.sim.real import is_real_name
    from hev_rl.sim.vehicle_file import is_vehicle_file

    result: list[str] = []
    for override in overrides:
        key, value = _split(override)
        bare = key.lstrip("+~")
        if bare in ("vehicle", "vehicle.file", "cycle", "cycle.path"):
            value = _unquoted(value)
        if (key.startswith("+") and not bare.startswith(("vehicle.", "hydra"))
                and not (conf_dir() / bare).is_dir()):  # +group=option adds a config group
            raise HevRlError(f"{override!r}: a leading + adds a key that no command reads; drop "
                             "it (the keys are listed with --cfg)")
        if bare == "vehicle.file" or (bare == "vehicle" and is_vehicle_file(value)):
            # A FASTSim vehicle file, by its absolute path, so that the run's saved config
            # finds it from any folder.
            result += ["vehicle=file",
                       f"vehicle.file={_quoted(str(Path(value).expanduser().resolve()))}"]
            continue
        if bare == "vehicle" and value not in vehicle_names():
            hint = ("; or select a FASTSim DB row with vehicle.db_id=N, or give a FASTSim "
                    "vehicle file (.csv or .yaml)")
            raise HevRlError(
                f"unknown vehicle {value!r}{closest(value, vehicle_names())}; "
                f"allowed: {', '.join(vehicle_names())}{hint}"
            )
        if bare == "cycle" and value not in group_options("cycle"):
            trip = _trip_overrides(value)
            if trip:
                result += trip
                continue
            if value.endswith(".csv") or Path(value).is_file():
                result += ["cycle=custom", f"cycle.path={_quoted(value)}"]
                continue
            if value in fastsim_cycle_names():
                result += ["cycle=fastsim", f"cycle.file={value}", f"cycle.name={value}"]
                continue
            if is_real_name(value):
                # checked when the cycle is built (an unknown day gets the nearest names)
                result += ["cycle=real", f"cycle.trace={_quoted(value)}", f"cycle.name={_quoted(value)}"]
                continue
            allowed = cycle_names() + fastsim_cycle_names()
            raise HevRlError(
                f"unknown cycle {value!r}{closest(value, allowed)}; allowed: "
                f"{', '.join(cycle_names())}, a FASTSim cycle ({', '.join(fastsim_cycle_names())})"
                ", a real trace (cmap/<vehicle>/<day>, longhaul/<k>, tsdc/42648: hev-rl cycles) "
                "or a CSV path"
            )
        if bare == "reward" and (value.endswith((".yaml", ".yml")) or Path(value).is_file()):
            # a reward config file, e.g. the best_reward.yaml that `hev-rl tune` writes
            result += [f"reward.{k}={v}" for k, v in _reward_file(value).items()]
            continue
        if key.startswith("vehicle.") and key.count(".") == 1 and key.split(".")[1] not in _VEHICLE_KEYS:
            result.append(f"++{key}={value}")
            continue
        result.append(override)
    return result


def _trip_overrides(value: str) -> list[str]:
    """`cycle=udds+hwfet` -> cycle=trip with those parts; `cycle=wltp_c3*4` -> the cycle with
    cycle.repeat=4 (the spec is checked when the cycle is built). [] if `value` is no trip."""
    from hev_rl.sim.cycle import TRIP_JOIN, TRIP_REPEAT

    if Path(value).is_file():
        return []
    if TRIP_JOIN in value:
        if not all(p.strip() for p in value.split(TRIP_JOIN)):
            raise HevRlError(f"cycle={value!r}: an empty trip part; write a trip as "
                             "udds+hwfet+us06 (parts: cycle configs, FASTSim cycles, CSV paths)")
        return ["cycle=trip", f"cycle.parts=[{','.join(p.strip() for p in value.split(TRIP_JOIN))}]"]
    if TRIP_REPEAT in value:
        base, _, count = value.partition(TRIP_REPEAT)
        return rewrite_overrides([f"cycle={base.strip()}"]) + [f"cycle.repeat={count.strip()}"]
    return []


def _reward_file(path: str) -> dict[str, Any]:
    file = Path(path)
    if not file.is_file():
        raise HevRlError(f"reward={path}: no such file (give a conf/reward name or a YAML file)")
    try:
        values = OmegaConf.to_container(OmegaConf.load(file), resolve=True)
    except Exception as exc:
        raise HevRlError(f"reward={path}: not a readable YAML mapping ({type(exc).__name__})") from None
    if not isinstance(values, dict):
        raise HevRlError(f"reward={path}: not a YAML mapping of coefficients")
    return values


def compose(config_name: str, overrides: Sequence[str] = ()) -> DictConfig:
    """The config `conf/<config_name>.yaml` with `overrides` applied, resolved and checked."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    plain = rewrite_overrides(overrides)
    # The same groups chosen, no value overridden: each key's default, whose type a value must have.
    selections = [o for o in plain if _is_group_selection(o)]
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            cfg = hydra_compose(config_name=config_name, overrides=plain)
        OmegaConf.resolve(cfg)
    except (HydraException, OmegaConfBaseException) as exc:
        message = _one_line(exc)
        if message.startswith("unknown config key"):
            key = message.split("'")[1]
            known = list(flat_config(OmegaConf.create(
                _defaults_of(str(conf_dir()), config_name, tuple(selections)))))
            message = message.replace(": check the spelling", closest(key, known)
                                      + ": check the spelling", 1)
        raise HevRlError(message) from None
    check_types(OmegaConf.to_container(cfg),
                _defaults_of(str(conf_dir()), config_name, tuple(selections)),
                base=_defaults_of(str(conf_dir()), config_name, ()))
    return cfg


@functools.lru_cache(maxsize=64)
def _defaults_of(config_dir: str, config_name: str, selections: tuple[str, ...]) -> dict:
    """The composed defaults for these group choices (cached: a sweep composes many jobs)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=config_dir, version_base="1.3"):
        reference = hydra_compose(config_name=config_name, overrides=list(selections))
    return OmegaConf.to_container(reference, resolve=True)


def _is_group_selection(override: str) -> bool:
    key = override.split("=", 1)[0].lstrip("+~")
    return "." not in key and "/" not in key and (conf_dir() / key).is_dir()


def _kind(default: Any) -> str:
    if isinstance(default, int):
        return "an integer"
    if isinstance(default, float):
        return "a number"
    if isinstance(default, list):
        return "a list, e.g. [a,b]"
    return "a mapping of keys"


def _fits(value: Any, default: Any) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, list):
        return isinstance(value, list)
    if isinstance(default, dict):
        return isinstance(value, dict)
    return True


_ABSENT = object()


def check_types(values: Any, defaults: Any, path: str = "", base: Any = _ABSENT) -> None:
    """Every value has its default's type: `seed=abc` or `train.progress=yes` are refused here,
    with the key and what it takes, instead of failing deep in a run.

    Keys whose default is null or a string take several kinds of value (init_soc: null, a number
    or "cs"; strategy: "rule" or a number): the code that reads them checks them. List items are
    checked against the default's first item; keys the defaults lack (FASTSim vehicle parameters,
    added with `vehicle.<param>=V`) are checked where they are used. `base` is the defaults
    without any group chosen: a key null there (an option off) takes null back wherever a
    preset sets it (`experiment=trip agent.switch_action=null`).
    """
    if isinstance(defaults, dict) and isinstance(values, dict):
        for key, default in defaults.items():
            if key in values:
                sub = base.get(key, _ABSENT) if isinstance(base, dict) else _ABSENT
                check_types(values[key], default, f"{path}.{key}" if path else str(key), sub)
        return
    if defaults is None or isinstance(defaults, str) or (values is None and base is None):
        return
    if not _fits(values, defaults):
        kind = "allowed true, false" if isinstance(defaults, bool) else f"must be {_kind(defaults)}"
        raise HevRlError(f"{path}={values!r}: {kind} (default: {json.dumps(defaults)})")
    if isinstance(defaults, list) and defaults:
        for k, item in enumerate(values):
            check_types(item, defaults[0], f"{path}[{k}]")


def _one_line(exc: Exception) -> str:
    """Hydra's multi-line messages, reduced to the line that says what is wrong."""
    text = str(exc).strip()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if not lines:
        return type(exc).__name__
    message = lines[0]
    if "Could not override" in message or "not in struct" in text:
        key = message.split("'")[1] if "'" in message else message
        return f"unknown config key {key!r}: check the spelling, or list the keys with --cfg"
    if "Could not find" in message:
        # Hydra lists the group's options after "Available options in '<group>':"
        starts = [k for k, ln in enumerate(lines) if ln.startswith("Available options")]
        options = [ln for ln in lines[starts[0] + 1:] if not ln.endswith(":")] if starts else []
        # Hydra may append its search path ("provider=..., path=..."): not options
        options = [o for o in options if not o.startswith(("provider=", "Config search path"))]
        options = list(dict.fromkeys(options))
        hint = ""
        if "hydra/launcher/" in message:
            # the joblib and submitit launchers are plug-ins of the [sweep] extra
            hint = "; the joblib and submitit launchers need: pip install -e '.[sweep]'"
        return (f"{message}; allowed: {', '.join(options)}" if options else message) + hint
    return message.replace("\t", " ")


def run_vehicle_label(node: Any, veh) -> str:
    """The vehicle part of a run folder's name: the preset's short name (prius, volt, ...) when
    the config simulates that preset's DB row, else the simulated vehicle's own name (so that
    `vehicle.db_id=9` runs are not filed as prius)."""
    name = node.get("name")
    if name and name in vehicle_names():
        preset = load_group_config("vehicle", name)
        if preset.get("db_id") == veh.db_id:
            return str(name)
    return veh.label


def vehicle_label(node: Any) -> str:
    """`run_vehicle_label` from a config node alone (reports, progress bars): the preset's name
    where the node is that preset's DB row, else the vehicle's own name; a file that cannot be
    read any more is named by its stem."""
    try:
        return run_vehicle_label(node, vehicle_from_config(node))
    except HevRlError:
        if node.get("file"):
            return Path(str(node.get("file"))).stem
        return str(node.get("name") or f"db{node.get('db_id')}")


def vehicle_from_config(node: Any):
    """The `Vehicle` a `vehicle` config node describes: a DB row or a FASTSim vehicle file, plus
    parameter overrides."""
    from hev_rl.sim.vehicle import load_vehicle
    from hev_rl.sim.vehicle_file import load_vehicle_file

    node = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else dict(node)
    overrides = {k: v for k, v in node.items() if k not in _VEHICLE_KEYS}
    if node.get("file") is not None:
        if node.get("db_id") is not None:
            raise HevRlError(f"vehicle.db_id={node['db_id']} and vehicle.file={node['file']}: "
                             "give one of them")
        return load_vehicle_file(node["file"], overrides)
    if node.get("db_id") is None:
        raise HevRlError("vehicle.db_id is not set: give a FASTSim DB row, e.g. vehicle.db_id=12, "
                         "or a vehicle file, vehicle=path/to/vehicle.csv")
    return load_vehicle(node["db_id"], overrides)


# Options removed since runs were saved with them (docs/tried.md), with the value that turned
# them off (ANY: a setting of an option that acted only with another on): a run saved with that
# value reads as one without the key.
ANY = object()
RETIRED_KEYS = (("agent", "actor_search_points", 0), ("agent", "actor_smoothing_sigma", 0.0),
                ("agent", "actor_smoothing_samples", ANY),
                ("agent", "actor_smoothing_decay_until", ANY),
                ("agent", "actor_twin_min", False), ("agent", "tie_break_weight", 0.0),
                ("env", "preview_s", 0), ("env", "observe_trip_range", False),
                ("reward", "trip_range_aware", False))
RETIRED_AT = "eb56bdb"


def load_run_config(path: Path) -> DictConfig:
    """A run folder's saved config.yaml, read as the code that wrote it meant it.

    Runs saved before `env.shield` existed trained on the unshielded action; the current default
    (hold) would evaluate or resume them in a different environment, so a missing key is none.
    """
    try:
        saved = OmegaConf.load(path)
    except Exception as exc:  # yaml and OmegaConf raise many types for a damaged file
        raise HevRlError(f"{path} is not a readable config ({type(exc).__name__})") from None
    if not isinstance(saved, DictConfig):
        raise HevRlError(f"{path} is not a config mapping")
    if "env" in saved and "shield" not in saved.env:
        saved.env.shield = "none"
    for group, key, off in RETIRED_KEYS:
        if group in saved and key in saved[group]:
            value = saved[group][key]
            if off is not ANY and value != off:
                raise HevRlError(f"{path}: {group}.{key}={value} was measured and removed "
                                 f"(docs/tried.md); this run needs hev-rl at commit {RETIRED_AT}")
            del saved[group][key]  # off: the behaviour of the code that remains
    # Keys added since the run was saved: their defaults, which are the behaviour of the code
    # that wrote it (every option added since is off by default, or, as agent.flush_subnormals,
    # changed the speed and, where measured, not a bit of the result).
    for group, name in (("env", "default"), ("agent", "ddpg"), ("train", "default")):
        if group in saved:
            saved[group] = OmegaConf.merge(load_group_config(group, name), saved[group])
    if "reward" in saved and "type" not in saved.reward:
        saved.reward.type = "paper"
    return saved


def to_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg, resolve=True)


def flat_config(cfg: Any, exclude: set[str] | frozenset[str] = frozenset()) -> dict[str, Any]:
    """A config's leaves as {dotted key: value} (resolved), less the keys in `exclude`: what a
    run's set-up is, to compare two (hev_rl.tune's studies, hev_rl.aggregate's set-ups)."""
    flat: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                walk(value, f"{prefix}.{key}" if prefix else str(key))
        elif prefix not in exclude:
            flat[prefix] = node

    walk(OmegaConf.to_container(cfg, resolve=True), "")
    return flat


def input_files(cfg: Any) -> list[Path]:
    """The user's files a run is made from: its vehicle file and the cycle CSVs of its cycle (a
    custom cycle, a trip's parts), by absolute path; FASTSim's own data is not among them."""
    node = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    found: list[Path] = []
    vehicle_file = (node.get("vehicle") or {}).get("file")
    if vehicle_file:
        found.append(Path(vehicle_file).resolve())
    cycle = node.get("cycle") or {}
    candidates = [cycle.get("path"), *(cycle.get("parts") or [])]
    for value in candidates:
        if isinstance(value, str) and value.endswith(".csv") and Path(value).is_file():
            found.append(Path(value).resolve())
    return list(dict.fromkeys(found))
