"""FIFO ring of real transitions (s, a, s'), as the authors' SimpleReplayBuffer (10^6).

Real transitions arrive as whole episodes (:meth:`ReplayBuffer.add_episodes`: a
genotype, its states (T+1, S) and actions (T, A) give T transitions). For
incremental checkpoints (``daqd.checkpoint``) the buffer can keep a *journal*:
copies of the episodes added since the checkpoint last took them, so that a
checkpoint stores each episode once and never the whole ring. The ring is rebuilt
from the newest stored episodes (:meth:`ReplayBuffer.from_state` with
``episodes``): the same transitions in the same order, hence the same samples.
"""

from __future__ import annotations

import contextlib

import numpy as np

from daqd.trajectory import ACTION_DIM, STATE_DIM


def _transitions(states: np.ndarray, actions: np.ndarray):
    """(s_t, a_t, s_t+1) of episodes ``states`` (B, T+1, S), ``actions`` (B, T, A),
    flattened episode by episode (as ``Trajectory.transitions``, for any S and A)."""
    b, t = actions.shape[:2]
    return states[:, :-1].reshape(b * t, -1), actions.reshape(b * t, -1), states[:, 1:].reshape(b * t, -1)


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
        #: transitions per episode of add_episodes (0 while unknown): a holdout of whole episodes needs it
        self.episode_length = 0
        #: None, or the episode batches added since the journal was last taken
        self._journal: list[dict] | None = None
        self._by_reference = False

    def __len__(self) -> int:
        return self._size

    def add(self, s, a, s1) -> None:
        """Append transitions (N, ·) in order; the oldest are overwritten when full."""
        if self._journal is not None:
            raise ValueError("this replay buffer keeps an episode journal (incremental checkpoints): "
                             "add whole episodes with add_episodes")
        self._add(s, a, s1)

    def _add(self, s, a, s1) -> None:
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

    def add_episodes(self, genotypes, states, actions) -> None:
        """Append episodes: ``states`` (B, T+1, S), ``actions`` (B, T, A), the T
        transitions (s_t, a_t, s_t+1) of each in order, exactly as
        ``add(*Trajectory(states, actions).transitions())``. ``genotypes`` (B, ·)
        are needed only while the journal is kept."""
        states, actions = np.asarray(states), np.asarray(actions)
        if states.ndim != 3 or actions.ndim != 3 or len(states) != len(actions) \
                or states.shape[1] != actions.shape[1] + 1:
            raise ValueError(f"episodes need states (B, T+1, S) and actions (B, T, A), got {states.shape} "
                             f"and {actions.shape}")
        b = len(actions)
        if b and self.episode_length and actions.shape[1] != self.episode_length:
            raise ValueError(f"episodes of {actions.shape[1]} transitions added to a buffer of "
                             f"{self.episode_length}-transition episodes")
        self._add(*_transitions(states, actions))
        if b:
            self.episode_length = int(actions.shape[1])
        if self._journal is None or b == 0:
            return
        if genotypes is None or len(genotypes) != b:
            raise ValueError("a journaling replay buffer needs one genotype per episode")
        self._journal.append({
            "genotypes": np.array(genotypes, np.float64).reshape(b, -1),
            "states": np.array(states, np.float32),  # copies, as the ring holds them
            "actions": np.array(actions, np.float32),
        })
        # batches whose every transition has left the ring can never be needed again
        while len(self._journal) > 1 and self._journal_transitions(1) >= self.capacity:
            self._journal.pop(0)

    # -- journal (incremental checkpoints) --------------------------------------

    def keep_journal(self) -> None:
        """From now on keep copies of the added episodes until :meth:`clear_journal`."""
        if self._journal is None:
            self._journal = []

    @property
    def journaling(self) -> bool:
        return self._journal is not None

    def _journal_transitions(self, start: int = 0) -> int:
        return sum(b["actions"].shape[0] * b["actions"].shape[1] for b in self._journal[start:])

    def journal(self) -> list[dict]:
        """The episode batches added since the journal was last cleared, oldest first
        (each {genotypes, states, actions}); together with the episodes taken before,
        they hold every transition of the ring."""
        if self._journal is None:
            raise ValueError("this replay buffer keeps no journal (keep_journal() first)")
        return list(self._journal)

    def clear_journal(self, batches: int | None = None) -> None:
        """Forget the first ``batches`` journal batches (all by default): a checkpoint stored them."""
        if self._journal is not None:
            del self._journal[: len(self._journal) if batches is None else batches]

    @contextlib.contextmanager
    def by_reference(self):
        """While active, :meth:`state` holds no transitions, only the counters: the
        caller stores the episodes (``daqd.checkpoint``) and passes the newest back
        to :meth:`from_state` as ``episodes``."""
        self._by_reference = True
        try:
            yield self
        finally:
            self._by_reference = False

    # -- reading ----------------------------------------------------------------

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

    # -- state ------------------------------------------------------------------

    def state(self) -> dict:
        header = {
            "capacity": np.int64(self.capacity),
            "transitions_seen": np.int64(self.transitions_seen),
            "size": np.int64(self._size),
            "episode_length": np.int64(self.episode_length),
        }
        if self._by_reference:
            return header
        # stored oldest-first so the file does not depend on where the ring pointer was
        s, a, s1 = self.arrays()
        return {**header, "states": s, "actions": a, "next_states": s1}

    @classmethod
    def from_state(cls, state: dict) -> "ReplayBuffer":
        """The buffer of :meth:`state`: from its transitions, or (a state taken
        :meth:`by_reference`) from ``state["episodes"]`` = {states (K, T+1, S),
        actions (K, T, A)}, the newest K episodes, oldest first, holding at least
        the ring's ``size`` transitions."""
        if "states" in state:
            s = np.asarray(state["states"])
            buffer = cls(int(state["capacity"]), s.shape[1], np.asarray(state["actions"]).shape[1])
            buffer._add(s, state["actions"], state["next_states"])
        elif "episodes" not in state and int(state["size"]) == 0:
            buffer = cls(int(state["capacity"]))
        else:
            if "episodes" not in state:
                raise ValueError("this replay state holds no transitions (taken by reference): "
                                 "load it with its stored episodes (daqd.checkpoint)")
            buffer = cls._from_episodes(state)
        buffer.transitions_seen = int(state["transitions_seen"])
        buffer.episode_length = int(state.get("episode_length", buffer.episode_length))
        return buffer

    @classmethod
    def _from_episodes(cls, state: dict) -> "ReplayBuffer":
        states, actions = state["episodes"]["states"], state["episodes"]["actions"]
        size = int(state["size"])
        k, t = actions.shape[:2]
        if k * t < size:
            raise ValueError(f"{k} episodes of {t} transitions cannot refill a ring of {size}")
        buffer = cls(int(state["capacity"]), states.shape[2], actions.shape[2])
        skip = k * t - size  # transitions of the oldest episode that had left the ring
        first, offset = divmod(skip, t)
        step = max(1, (1 << 16) // t)  # a few MB at a time, not one copy of everything
        for i in range(first, k, step):
            flat = _transitions(np.asarray(states[i : i + step], np.float32),
                                np.asarray(actions[i : i + step], np.float32))
            cut = offset if i == first else 0
            buffer._add(*(x[cut:] for x in flat))
        if len(buffer) != size:
            raise ValueError(f"rebuilt replay ring holds {len(buffer)} transitions, expected {size}")
        buffer.episode_length = int(t)
        return buffer
