"""What the equivalent-fuel argmin is taken over, and A-ECMS's settings: below both the env's
core (`hev_rl.batch`, whose residual policy takes that argmin) and `hev_rl.optimal.aecms` (which
steps the core), so that neither imports the other for them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError


def aecms_settings() -> Mapping[str, Any]:
    """conf/optimal.yaml's `aecms` section."""
    from omegaconf import OmegaConf

    from hev_rl.config import conf_dir

    cfg = OmegaConf.to_container(OmegaConf.load(conf_dir() / "optimal.yaml"), resolve=True)
    return cfg["aecms"]


def candidate_actions(n: int) -> np.ndarray:
    """u = -1 (engine off) and n - 1 engine powers evenly spaced up to fc_max_kw (the engine_kw
    map: u x fc_max_kw), lowest first, so that ties go to engine off."""
    if not (isinstance(n, int) and n >= 2):
        raise HevRlError(f"aecms.candidates={n!r}: must be an integer >= 2")
    return np.concatenate([[-1.0], np.linspace(1.0 / (n - 1), 1.0, n - 1)])
