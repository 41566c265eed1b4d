"""The learned models' hyperparameters, free of torch: a random or QD run
validates (and records) its whole stage config without importing torch."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daqd.config import from_dict, require, to_dict


@dataclass(frozen=True)
class EnsembleConfig:
    members: int = 4
    hidden: tuple[int, ...] = (500, 500)
    logstd_min: float = -1.0
    logstd_max: float = 1.0
    #: L2 coefficient per layer (each hidden layer, then the output layer)
    weight_decay: tuple[float, ...] = (2.5e-5, 5e-5, 7.5e-5)

    def __post_init__(self):
        require(self.members >= 1, f"ensemble.members must be >= 1, got {self.members}")
        require(len(self.hidden) >= 1, "ensemble.hidden needs at least one layer")
        require(all(h >= 1 for h in self.hidden), f"ensemble.hidden sizes must be >= 1, got {self.hidden}")
        require(
            self.logstd_min < self.logstd_max,
            f"ensemble.logstd_min ({self.logstd_min}) must be below logstd_max ({self.logstd_max})",
        )
        require(
            len(self.weight_decay) == len(self.hidden) + 1,
            f"ensemble.weight_decay needs one value per layer ({len(self.hidden) + 1}), got {len(self.weight_decay)}",
        )
        require(all(w >= 0 for w in self.weight_decay), "ensemble.weight_decay values must be >= 0")


def _to_plain(value):
    """numpy scalars/arrays (as read back from HDF5) -> python values for from_dict."""
    return np.asarray(value).tolist() if isinstance(value, (np.ndarray, np.generic)) else value


def config_state(cfg) -> dict:
    """A config dataclass as a dict of numpy scalars/arrays."""
    return {k: np.asarray(v) for k, v in to_dict(cfg).items()}


def config_from_state(cls, state: dict):
    return from_dict(cls, {k: _to_plain(v) for k, v in state.items()})


@dataclass(frozen=True)
class TrainingConfig:
    lr: float = 1e-3
    batch_size: int = 512  # per member
    holdout_fraction: float = 0.1
    holdout_max: int = 8092  # the authors' constant (not 8192)
    patience: int = 5  # epochs without a `min_improvement` relative gain
    min_improvement: float = 0.01
    max_steps: int = 100_000  # gradient steps per training call
    train_every_iterations: int = 40
    train_every_evals: int = 500

    def __post_init__(self):
        require(self.lr > 0, f"training.lr must be > 0, got {self.lr}")
        require(self.batch_size >= 1, f"training.batch_size must be >= 1, got {self.batch_size}")
        require(0 < self.holdout_fraction < 1, f"training.holdout_fraction must be in (0, 1), got {self.holdout_fraction}")
        require(self.holdout_max >= 1, f"training.holdout_max must be >= 1, got {self.holdout_max}")
        require(self.patience >= 1, f"training.patience must be >= 1, got {self.patience}")
        require(self.min_improvement >= 0, f"training.min_improvement must be >= 0, got {self.min_improvement}")
        require(self.max_steps >= 1, f"training.max_steps must be >= 1, got {self.max_steps}")
        require(self.train_every_iterations >= 1, "training.train_every_iterations must be >= 1")
        require(self.train_every_evals >= 0, "training.train_every_evals must be >= 0")


@dataclass(frozen=True)
class DirectConfig:
    hidden: int = 64
    lr: float = 1e-3
    batch_size: int = 32
    holdout_fraction: float = 0.2
    patience: int = 2
    min_improvement: float = 0.01
    max_steps: int = 10_000
    # the authors' direct variant trains on the same schedule as DA-QD's model
    train_every_iterations: int = 40
    train_every_evals: int = 500

    def __post_init__(self):
        require(self.hidden >= 1, f"direct.hidden must be >= 1, got {self.hidden}")
        require(self.lr > 0, f"direct.lr must be > 0, got {self.lr}")
        require(self.batch_size >= 1, f"direct.batch_size must be >= 1, got {self.batch_size}")
        require(0 < self.holdout_fraction < 1, f"direct.holdout_fraction must be in (0, 1), got {self.holdout_fraction}")
        require(self.patience >= 1, f"direct.patience must be >= 1, got {self.patience}")
        require(self.min_improvement >= 0, f"direct.min_improvement must be >= 0, got {self.min_improvement}")
        require(self.max_steps >= 1, f"direct.max_steps must be >= 1, got {self.max_steps}")
        require(self.train_every_iterations >= 1, "direct.train_every_iterations must be >= 1")
        require(self.train_every_evals >= 0, "direct.train_every_evals must be >= 0")
