"""A sum tree: priorities at the leaves, each node the sum of its children.

Sampling proportionally to priority is a descent from the root (O(log n)); so is an update.
Both take a batch of indices/values. Capacity is rounded up to a power of two; the unused
leaves hold priority 0 and are never sampled. The loops are compiled with numba: a per-level
numpy version costs ~0.2 ms per batch, a large share of a DDPG step on this problem.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _update(tree, n_leaves, capacity, index, priority):
    # Checked first, in the same compiled pass (numpy's checks cost five times the update):
    # 1 = an index outside [0, capacity), 2 = a priority negative or not finite.
    for k in range(index.size):
        if index[k] < 0 or index[k] >= capacity:
            return 1
        if not (priority[k] >= 0.0 and priority[k] < np.inf):
            return 2
    # In order, so that of duplicate indices the last value wins.
    for k in range(index.size):
        node = n_leaves + index[k]
        tree[node] = priority[k]
        node //= 2
        while node >= 1:
            tree[node] = tree[2 * node] + tree[2 * node + 1]
            node //= 2
    return 0


@njit(cache=True)
def _find(tree, n_leaves, values, top):
    out = np.empty(values.size, dtype=np.int64)
    for k in range(values.size):
        value = min(max(values[k], 0.0), top)
        node = 1
        while node < n_leaves:
            left = 2 * node
            # go right when the value lies past the left subtree, but never into an empty one
            if value >= tree[left] and tree[left + 1] > 0:
                value -= tree[left]
                node = left + 1
            else:
                node = left
        out[k] = node - n_leaves
    return out


class SumTree:
    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self._leaves = 1 << int(np.ceil(np.log2(max(self.capacity, 2))))
        # 1-based heap: node k has children 2k and 2k+1; leaf j is node leaves + j.
        self._tree = np.zeros(2 * self._leaves, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self._tree[1])

    def __getitem__(self, index) -> np.ndarray:
        return self._tree[self._leaves + np.asarray(index)]

    def update(self, index, priority) -> None:
        """Set the priorities of `index` (duplicates: the last value wins) and fix the sums."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        priority = np.ascontiguousarray(
            np.broadcast_to(np.asarray(priority, dtype=np.float64), index.shape))
        error = _update(self._tree, self._leaves, self.capacity, index, priority)
        if error == 1:
            raise IndexError(f"index outside [0, {self.capacity})")
        if error == 2:
            raise ValueError("priorities must be finite and >= 0")

    def find(self, value) -> np.ndarray:
        """Leaf index whose cumulative-priority interval holds each value in [0, total)."""
        value = np.array(value, dtype=np.float64, ndmin=1)
        total = self._tree[1]
        if total <= 0:
            raise ValueError("cannot sample from a tree whose priorities are all 0")
        # values clipped into [0, total) in the compiled loop
        return _find(self._tree, self._leaves, value, np.nextafter(total, 0.0))
