"""n-step returns for the replay buffer (agent.n_step; Sutton & Barto, ch. 7).

The loop hands each environment step to `NStepReturns.push`, which holds the last n steps and
gives back the transitions ready for the buffer:

    (obs_t, u_t, R_t = sum_{j < m} gamma^j r_{t+j}, obs_{t+m}, terminated, gamma^m)

with m = n, or fewer at the end of an episode: there every step still held is given back with
the return of the steps left (m < n). The critic's target is then R_t + gamma^m (1 - terminated)
Q'(obs_{t+m}, mu'(obs_{t+m})). A cycle's end is a truncation, not a termination (the car did not
stop existing there), so those last transitions are bootstrapped too. With n = 1 every step is
given back at once: one-step DDPG.

Why: with gamma near 1 a one-step target carries a reward's consequence one step per update
through a bootstrapped critic; an n-step return carries it n steps at once, at the price of the
policy that acted then (off-policy by up to n - 1 steps).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np


class NStepReturns:
    def __init__(self, n: int, gamma: float):
        self.n = int(n)
        self.gamma = float(gamma)
        self.window: deque[tuple[np.ndarray, np.ndarray, float]] = deque()

    def push(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
             terminated: bool, truncated: bool) -> list[tuple[Any, ...]]:
        """Take one environment step; return the transitions now complete (see the module
        docstring), oldest first."""
        self.window.append((np.array(obs, copy=True), np.array(action, copy=True), float(reward)))
        ready = []
        if len(self.window) == self.n:
            ready.append(self._oldest(next_obs, terminated))
        if terminated or truncated:
            while self.window:
                ready.append(self._oldest(next_obs, terminated))
        return ready

    def _oldest(self, next_obs: np.ndarray, terminated: bool) -> tuple[Any, ...]:
        """The oldest step held, with the return of every step held after it, removed."""
        rewards = [r for _, _, r in self.window]
        total = sum(self.gamma**j * r for j, r in enumerate(rewards))
        obs, action, _ = self.window.popleft()
        return obs, action, total, np.array(next_obs, copy=True), terminated, \
            self.gamma ** len(rewards)

    def state_dict(self) -> dict[str, Any]:
        return {"obs": [o for o, _, _ in self.window], "action": [a for _, a, _ in self.window],
                "reward": [r for _, _, r in self.window]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.window = deque((np.asarray(o), np.asarray(a), float(r)) for o, a, r in
                            zip(state["obs"], state["action"], state["reward"], strict=True))
