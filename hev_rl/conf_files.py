"""The files under `conf/`: where they are, which options each group has, one file read.

Below `hev_rl.config` (Hydra's composition) and `hev_rl.sim.cycle` (a cycle named by its
config), which both read these files; it imports neither, so the two do not import each other.
"""

from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hev_rl.errors import HevRlError, closest


def conf_dir() -> Path:
    """The project's `conf/` folder (next to the package), or $HEV_RL_CONF."""
    env = os.environ.get("HEV_RL_CONF")
    path = Path(env) if env else Path(__file__).resolve().parent.parent / "conf"
    if not path.is_dir():
        raise HevRlError(f"config folder {path} not found; set HEV_RL_CONF to the conf/ folder")
    return path


def group_options(group: str) -> list[str]:
    """The config files of a group, e.g. group_options('vehicle') -> ['cmax', 'i3', ...]."""
    folder = conf_dir() / group
    return sorted(p.stem for p in folder.glob("*.yaml"))


def vehicle_names() -> list[str]:
    """Vehicle configs a user names directly (`file` is selected by giving a file's path)."""
    return [n for n in group_options("vehicle") if n != "file"]


def cycle_names() -> list[str]:
    """Cycle configs a user names directly (`custom`, `fastsim` and `real` are selected
    implicitly: by a CSV path, a FASTSim file name, a real trace's name)."""
    return [n for n in group_options("cycle") if n not in ("custom", "fastsim", "real")]


def load_group_config(group: str, name: str) -> DictConfig:
    options = group_options(group)
    if name not in options:
        raise HevRlError(
            f"unknown {group} {name!r}{closest(name, options)}; allowed: {', '.join(options)}"
        )
    return OmegaConf.load(conf_dir() / group / f"{name}.yaml")


def load_cycle_config(name: str) -> DictConfig:
    return load_group_config("cycle", name)
