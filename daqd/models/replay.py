"""FIFO ring of real transitions (s, a, s'), as the authors' SimpleReplayBuffer (10^6)."""

from __future__ import annotations

import numpy as np

from daqd.trajectory import ACTION_DIM, STATE_DIM


class ReplayBuffer:
    def __init__(self, capacity: int = 1_000_000, state_dim: int = STATE_DIM, action_dim: int = ACTION_DIM):
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        # np.empty only reserves address space: pages are touched as the ring fills
        self._s = np.empty((capacity, state_dim), np.float32)
        self._a = np.empty((capacity, action_dim), np.float32)
        self._s1 = np.empty((capacity, state_dim), np.float32)
        self._next = 0  # slot the next transition goes to
        self._size = 0
        self.transitions_seen = 0

    def __len__(self) -> int:
        return self._size

    def add(self, s, a, s1) -> None:
        """Append transitions (N, ·) in order; the oldest are overwritten when full."""
        s, a, s1 = (np.asarray(x, np.float32) for x in (s, a, s1))
        n = len(s)
        if not (len(a) == n == len(s1)):
            raise ValueError(f"s, a, s' disagree in length: {len(s)}, {len(a)}, {len(s1)}")
        self.transitions_seen += n
        if n > self.capacity:  # only the newest `capacity` survive
            s, a, s1 = s[-self.capacity :], a[-self.capacity :], s1[-self.capacity :]
            n = self.capacity
        slots = (self._next + np.arange(n)) % self.capacity
        self._s[slots], self._a[slots], self._s1[slots] = s, a, s1
        self._next = (self._next + n) % self.capacity
        self._size = min(self._size + n, self.capacity)

    def _order(self) -> np.ndarray:
        """Ring slots from the oldest transition to the newest."""
        start = (self._next - self._size) % self.capacity
        return (start + np.arange(self._size)) % self.capacity

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (s, a, s') in insertion order, oldest first."""
        if self._size < self.capacity:  # never wrapped: slots 0.. are already in order
            n = self._size
            return self._s[:n].copy(), self._a[:n].copy(), self._s1[:n].copy()
        order = self._order()
        return self._s[order], self._a[order], self._s1[order]

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``n`` transitions drawn uniformly with replacement; indices count from the oldest."""
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        slots = self._order()[rng.integers(self._size, size=n)]
        return self._s[slots], self._a[slots], self._s1[slots]

    def state(self) -> dict:
        # stored oldest-first so the file does not depend on where the ring pointer was
        s, a, s1 = self.arrays()
        return {
            "capacity": np.int64(self.capacity),
            "transitions_seen": np.int64(self.transitions_seen),
            "states": s,
            "actions": a,
            "next_states": s1,
        }

    @classmethod
    def from_state(cls, state: dict) -> "ReplayBuffer":
        s = np.asarray(state["states"])
        buffer = cls(int(state["capacity"]), s.shape[1], np.asarray(state["actions"]).shape[1])
        buffer.add(s, state["actions"], state["next_states"])
        buffer.transitions_seen = int(state["transitions_seen"])
        return buffer
