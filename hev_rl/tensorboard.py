"""TensorBoard event files for a training run (`train.tensorboard=true`).

Written under `<run folder>/tensorboard/`, so `tensorboard --logdir outputs/` shows every run:
  * `episode/<metric>` after every episode: the row appended to metrics.csv (evaluation energy,
    fuel, battery, final SOC, speed miss, returns, the MC-dropout Q mean and spread, ...);
  * every `train.tensorboard_every` updates, at the update count: `update/critic_loss`,
    `update/actor_loss`, `update/td_error_abs` (mean |TD error| of the batch),
    `update/q_mean` and `update/q_mc_std` (the critic's MC-dropout mean and spread on the batch),
    `update/per_beta` (prioritized replay's importance exponent; absent for uniform replay) and
    the histogram `update/action_u` of the actions the agent took since the last write.

Logging draws no random number that training uses: the MC-dropout passes run on a copy of
torch's RNG state, so a run gives the same metrics.csv with and without TensorBoard.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hev_rl.errors import HevRlError


class TrainingBoard:
    """A torch SummaryWriter on <run_dir>/tensorboard, or nothing when disabled."""

    def __init__(self, run_dir: Path | None, every_updates: int):
        self.every = int(every_updates)
        self.writer = None
        self.actions: list[float] = []
        if run_dir is None:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # torch's writer needs the tensorboard package
            raise HevRlError("train.tensorboard=true needs the tensorboard package: "
                             "pip install -e '.[tensorboard]'") from None
        self.writer = SummaryWriter(log_dir=str(Path(run_dir) / "tensorboard"))

    @property
    def enabled(self) -> bool:
        return self.writer is not None

    def action(self, u: np.ndarray) -> None:
        if self.writer is not None:
            self.actions.append(float(np.asarray(u).ravel()[0]))

    def update(self, agent, out: dict[str, Any], batch, buffer, progress: float) -> None:
        if self.writer is None or agent.updates % self.every:
            return
        import torch

        step = int(agent.updates)
        w = self.writer
        w.add_scalar("update/critic_loss", out["critic_loss"], step)
        w.add_scalar("update/actor_loss", out["actor_loss"], step)
        w.add_scalar("update/td_error_abs", float(np.mean(np.abs(out["td_error"]))), step)
        for key in ("alpha", "entropy"):  # SAC's entropy coefficient and its actor's entropy
            if key in out:
                w.add_scalar(f"update/{key}", out[key], step)
        with torch.random.fork_rng(devices=[]):  # training's dropout stream stays untouched
            q_mean, q_std = agent.q_estimate(batch.obs, batch.action)
        w.add_scalar("update/q_mean", float(np.mean(q_mean)), step)
        w.add_scalar("update/q_mc_std", float(np.mean(q_std)), step)
        if hasattr(buffer, "beta"):
            w.add_scalar("update/per_beta", float(buffer.beta(progress)), step)
        if self.actions:
            w.add_histogram("update/action_u", np.asarray(self.actions), step)
            self.actions.clear()

    def episode(self, row: dict[str, Any]) -> None:
        if self.writer is None:
            return
        for key, value in row.items():
            if key != "episode" and isinstance(value, (int, float, np.number)) and np.isfinite(value):
                self.writer.add_scalar(f"episode/{key}", float(value), int(row["episode"]))
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
