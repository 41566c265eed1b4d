"""The one currency between simulator, learned models and tasks.

A real episode and an imagined one both become a :class:`Trajectory`, so every
descriptor and fitness is computed by the same code whichever produced it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: control steps per episode (3 s at 100 Hz)
T = 300
STATE_DIM = 48
ACTION_DIM = 18

# State layout (docs/architecture.md §2): [rotvec(3), base_xyz(3) relative to the start,
# q(18), ang_vel(3), lin_vel(3), qdot(18)]; joints leg-major [coxa, femur, tibia].
ROTVEC = slice(0, 3)
POS = slice(3, 6)
Q = slice(6, 24)
ANG_VEL = slice(24, 27)
LIN_VEL = slice(27, 30)
QDOT = slice(30, 48)


@dataclass(frozen=True)
class Trajectory:
    """States ``(..., T+1, 48)`` and actions ``(..., T, 18)``.

    Leading dimensions are free: ``(B,)`` for real episodes, ``(E, B)`` for an
    ensemble's imagined rollouts.
    """

    states: np.ndarray
    actions: np.ndarray

    def __post_init__(self):
        s, a = self.states, self.actions
        if s.ndim < 2 or s.shape[-1] != STATE_DIM:
            raise ValueError(f"states must have shape (..., T+1, {STATE_DIM}), got {s.shape}")
        if a.ndim < 2 or a.shape[-1] != ACTION_DIM:
            raise ValueError(f"actions must have shape (..., T, {ACTION_DIM}), got {a.shape}")
        if s.shape[:-2] != a.shape[:-2] or s.shape[-2] != a.shape[-2] + 1:
            raise ValueError(
                f"states {s.shape} and actions {a.shape} disagree: need (..., T+1, 48) and (..., T, 18)"
            )

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.states.shape[:-2]

    @property
    def final(self) -> np.ndarray:
        """Final states ``(..., 48)``."""
        return self.states[..., -1, :]

    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flattened (s, a, s') over every leading dimension and time step."""
        s = self.states[..., :-1, :].reshape(-1, STATE_DIM)
        a = self.actions.reshape(-1, ACTION_DIM)
        s1 = self.states[..., 1:, :].reshape(-1, STATE_DIM)
        return s, a, s1

    def __getitem__(self, index) -> "Trajectory":
        return Trajectory(self.states[index], self.actions[index])

    @staticmethod
    def concatenate(parts: list["Trajectory"]) -> "Trajectory":
        return Trajectory(
            np.concatenate([p.states for p in parts]), np.concatenate([p.actions for p in parts])
        )
