"""Skill descriptors and fitness, as pure vectorised functions of states.

Every function takes states ``(..., T+1, 48)`` and works over any leading batch
dimensions, so real and imagined trajectories share every line of this code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from daqd.trajectory import POS, ROTVEC


def wrap(angle):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


# omni: [-1.5, 1.5] m maps to [0, 1]; not clipped, as in the authors' code
OMNI_HALF_RANGE = 1.5


def omni_descriptor(states) -> np.ndarray:
    xy = np.asarray(states)[..., -1, POS][..., :2]
    return (xy + OMNI_HALF_RANGE) / (2 * OMNI_HALF_RANGE)


_atan2 = np.frompyfunc(math.atan2, 2, 1)


def arctan2(y, x):
    """np.arctan2, with the C library's atan2 for float64 (the simulator's states): numpy's
    AVX-512 arctan2 differs from it in the last bit, and a fitness a bit apart can keep
    another skill (docs/decisions.md §2.7). One atan2 per episode, so the Python loop costs
    nothing. Imagined states are float32, made by torch, whose kernels may differ between
    CPUs: numpy's float32 arctan2 as before, so that no imagined fitness changes."""
    y, x = np.asarray(y), np.asarray(x)
    dtype = np.result_type(y, x)
    # integers too: numpy would compute them in float64 on its own path
    if dtype == np.float64 or dtype.kind in "iub":
        return np.asarray(_atan2(y, x), dtype=np.float64)
    return np.arctan2(y, x)


def desired_yaw(x, y):
    """Heading at the end of the circular arc from the origin, tangent to the
    x-axis, through (x, y): the authors' construction reduces to 2*atan2(y, x)."""
    return wrap(2 * arctan2(y, x))


def omni_fitness(states) -> np.ndarray:
    final = np.asarray(states)[..., -1, :]
    x, y = final[..., POS.start], final[..., POS.start + 1]
    # "yaw" is the rotation vector's z component, as in the authors' code
    # (close to yaw while roll and pitch stay small).
    yaw = final[..., ROTVEC.start + 2]
    return -np.abs(wrap(yaw - desired_yaw(x, y)))


FORWARD_THRESHOLD = 0.005 * np.pi
FORWARD_SUBSAMPLE = 5


def forward_descriptor(states) -> np.ndarray:
    """Fractions of time roll, pitch and yaw (rotation-vector components) are
    above +0.005*pi and below -0.005*pi, every 5th control step (60 samples)."""
    rot = np.asarray(states)[..., :-1:FORWARD_SUBSAMPLE, ROTVEC]  # (..., 60, 3)
    above = (rot - FORWARD_THRESHOLD > 0).mean(axis=-2)
    below = (-rot - FORWARD_THRESHOLD > 0).mean(axis=-2)
    return np.stack([above, below], axis=-1).reshape(*rot.shape[:-2], 6)


def forward_fitness(states) -> np.ndarray:
    """Final forward (x) displacement in metres."""
    return np.asarray(states)[..., -1, POS.start]


def final_outcome(states) -> np.ndarray:
    """Final (x, y, yaw) of each trajectory: what navigation uses of a skill."""
    final = np.asarray(states)[..., -1, :]
    return np.stack([final[..., POS.start], final[..., POS.start + 1], final[..., ROTVEC.start + 2]], -1)


def hexapod_columns(states) -> dict[str, np.ndarray]:
    """The hexapod's per-skill columns: ``outcome``, its final (x, y, yaw), which
    navigation plans with (the run file's ``/archive/outcome``)."""
    return {"outcome": final_outcome(states)}


@dataclass(frozen=True)
class Task:
    name: str
    descriptor: Callable[[np.ndarray], np.ndarray]
    fitness: Callable[[np.ndarray], np.ndarray]
    descriptor_dim: int
    #: QD-score = sum(1 + f / qd_offset); None where fitness is unbounded below
    qd_offset: float | None
    #: the unstructured archive's novelty distance l of the authors for this task
    archive_l: float
    #: every descriptor coordinate lies in [descriptor_low, descriptor_high] (the
    #: omni position is not clipped: a skill beyond +-1.5 m falls outside; grids clip it)
    descriptor_low: float = 0.0
    descriptor_high: float = 1.0
    #: metres per descriptor unit where the descriptor is the final (x, y) position (omni);
    #: None where it is not (a spread of positions then has no measure in l)
    position_scale: float | None = None
    #: per-skill columns the archive keeps beside descriptor and fitness, (name, width)
    #: in order: the loop stores them without knowing what they mean
    columns: tuple[tuple[str, int], ...] = (("outcome", 3),)
    #: states (..., T+1, 48) -> {name: (..., width)}, one entry per column
    column_values: Callable[[np.ndarray], dict] = hexapod_columns

    def evaluate(self, states) -> tuple[np.ndarray, np.ndarray]:
        return self.descriptor(states), self.fitness(states)

    def extra(self, states) -> dict[str, np.ndarray]:
        """This task's columns of trajectories ``states``, checked against :attr:`columns`."""
        values = self.column_values(states)
        if list(values) != [name for name, _ in self.columns]:
            raise ValueError(f"task {self.name!r}: columns {list(values)}, declared {[n for n, _ in self.columns]}")
        return values

    def qd_score(self, fitness) -> float:
        f = np.asarray(fitness, float)
        if self.qd_offset is None:
            return float(f.sum())
        return float(np.sum(1.0 + f / self.qd_offset))


TASKS = {
    "omni": Task("omni", omni_descriptor, omni_fitness, 2, np.pi, 0.015, position_scale=2 * OMNI_HALF_RANGE),
    "forward": Task("forward", forward_descriptor, forward_fitness, 6, None, 0.2),
}


def get_task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)}") from None

