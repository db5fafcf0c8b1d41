"""Exploration noise on the agent's action u in [-1, 1], from the agent's own seeded generator."""

from __future__ import annotations

from typing import Any

import numpy as np


class GaussianNoise:
    def __init__(self, sigma: float, act_dim: int, rng: np.random.Generator):
        self.sigma, self.act_dim, self.rng = float(sigma), act_dim, rng

    def __call__(self) -> np.ndarray:
        return self.rng.normal(0.0, self.sigma, self.act_dim)

    def reset(self) -> None:
        """Gaussian noise has no memory."""

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Stateless apart from the shared generator."""


class OrnsteinUhlenbeckNoise:
    """dx = theta (0 - x) dt + sigma sqrt(dt) N(0, 1), with dt = 1 step: temporally correlated."""

    def __init__(self, sigma: float, theta: float, act_dim: int, rng: np.random.Generator):
        self.sigma, self.theta, self.rng = float(sigma), float(theta), rng
        self.state = np.zeros(act_dim)

    def __call__(self) -> np.ndarray:
        self.state = self.state - self.theta * self.state + self.sigma * self.rng.normal(
            size=self.state.shape)
        return self.state.copy()

    def reset(self) -> None:
        self.state = np.zeros_like(self.state)

    def state_dict(self) -> dict[str, Any]:
        return {"state": self.state.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.state = np.array(state["state"])
