"""The learned models' hyperparameters, free of torch: a random or QD run
validates (and records) its whole stage config without importing torch."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from daqd.config import check_bounds, from_dict, param, require, to_dict
from daqd.trajectory import T


@dataclass(frozen=True)
class EnsembleConfig:
    """DA-QD's dynamics model: a probabilistic ensemble of the state change."""

    members: int = param(4, ge=1, doc="ensemble members")
    hidden: tuple[int, ...] = param((500, 500), min_items=1, item_ge=1, doc="hidden layer sizes")
    logstd_min: float = param(-1.0, doc="soft (softplus) lower bound of the predicted log-std; "
                                            "below logstd_max")
    logstd_max: float = param(1.0, doc="soft (softplus) upper bound of the predicted log-std")
    weight_decay: tuple[float, ...] = param(
        (2.5e-5, 5e-5, 7.5e-5), item_ge=0,
        doc="L2 coefficient per layer (each hidden layer, then the output layer): len(hidden) + 1 values")
    state: Literal["authors", "heading"] = param(
        "authors", doc="what the model sees: the recorded 48-D state and its change (authors), or the state "
                       "in the robot's heading frame without x, y and yaw, the pose integrated in the "
                       "rollout (heading; daqd/models/frames.py)")
    disagreement: Literal["state", "position"] = param(
        "state", doc="a skill's uncertainty: the members' mean |gap| over the 48 final state dimensions "
                     "(state, the authors'), or the mean distance (m) of the members' final (x, y) from "
                     "their mean (position)")
    step: int = param(1, divides=T, doc="control steps per prediction: the model predicts the change over "
                                         "this many 10 ms steps from the state and the actions of that "
                                         "window, so an episode is T / step compounding predictions "
                                         "(1: the authors'); a divisor of the episode's 300 steps")

    def __post_init__(self):
        check_bounds(self, "ensemble")
        require(
            self.logstd_min < self.logstd_max,
            f"ensemble.logstd_min ({self.logstd_min}) must be below logstd_max ({self.logstd_max})",
        )
        require(
            len(self.weight_decay) == len(self.hidden) + 1,
            f"ensemble.weight_decay needs one value per layer ({len(self.hidden) + 1}), got {len(self.weight_decay)}",
        )


def _to_plain(value):
    """numpy scalars/arrays (as read back from HDF5) -> python values for from_dict."""
    return np.asarray(value).tolist() if isinstance(value, (np.ndarray, np.generic)) else value


def config_state(cfg) -> dict:
    """A config dataclass as a dict of numpy scalars/arrays."""
    return {k: np.asarray(v) for k, v in to_dict(cfg).items()}


def config_from_state(cls, state: dict):
    return from_dict(cls, {k: _to_plain(v) for k, v in state.items()})


# The schedule and early stopping both models train on. The two configs keep their
# own fields, in their own order and with their own defaults (the schema's keys and
# order come from them), but each field is declared once, here.


def _lr(default: float):
    return param(default, gt=0, doc="learning rate")


def _holdout_fraction(default: float):
    return param(default, gt=0, lt=1, doc="fraction of the data held out for early stopping")


def _patience(default: int):
    return param(default, ge=1, doc="stop after this many consecutive epochs without a "
                                    "min_improvement relative gain")


def _min_improvement(default: float = 0.01):
    return param(default, ge=0, doc="relative holdout-loss gain an epoch must make")


def _max_steps(default: int):
    return param(default, ge=1, doc="gradient steps per training call")


# the authors' direct variant trains on the same schedule as DA-QD's model
def _train_every_iterations():
    return param(40, ge=1, doc="train when the iteration is a multiple of this ...")


def _train_every_evals():
    return param(500, ge=0, doc="... or once more than this many real evaluations "
                                "were made since the last training")


def training_due(iteration: int, evals_since_train: int, cfg) -> bool:
    """Whether a surrogate trains at this iteration (the authors' schedule).

    Args:
        iteration: The loop's iteration number.
        evals_since_train: Real evaluations observed since the last training.
        cfg: A :class:`TrainingConfig` or :class:`DirectConfig` (anything with
            ``train_every_iterations`` and ``train_every_evals``).

    Returns:
        True when ``iteration`` is a multiple of ``train_every_iterations`` or
        more than ``train_every_evals`` evaluations were made since the last training.
    """
    return iteration % cfg.train_every_iterations == 0 or evals_since_train > cfg.train_every_evals


@dataclass(frozen=True)
class TrainingConfig:
    """How and when DA-QD's dynamics ensemble is trained."""

    lr: float = _lr(1e-3)
    batch_size: int = param(512, ge=1, doc="minibatch size per member")
    holdout_fraction: float = _holdout_fraction(0.1)
    holdout_max: int = param(8092, ge=1, doc="cap on the holdout set (the authors' constant, not 8192)")
    patience: int = _patience(5)
    min_improvement: float = _min_improvement()
    max_steps: int = _max_steps(100_000)
    holdout_split: Literal["transition", "episode"] = param(
        "transition", doc="the early-stopping holdout: random transitions (the authors'), or whole episodes, "
                          "so that a held-out skill is one the model never saw a step of")
    train_every_iterations: int = _train_every_iterations()
    train_every_evals: int = _train_every_evals()
    refit: Literal["keep", "preserve", "fresh"] = param(
        "keep", doc="each call refits the normaliser on the whole buffer and then: keeps the weights (the "
                    "authors'; the function they compute shifts with the statistics), preserves the function "
                    "(the first and last layers rescaled to the new statistics), or starts from fresh weights "
                    "and optimiser state")

    def __post_init__(self):
        check_bounds(self, "training")


@dataclass(frozen=True)
class DirectConfig:
    """M-QD's direct surrogate (genotype -> descriptor, fitness) and its training."""

    hidden: int = param(64, ge=1, doc="width of the single hidden layer")
    lr: float = _lr(1e-3)
    batch_size: int = param(32, ge=1, doc="minibatch size")
    holdout_fraction: float = _holdout_fraction(0.2)
    patience: int = _patience(2)
    min_improvement: float = _min_improvement()
    max_steps: int = _max_steps(10_000)
    train_every_iterations: int = _train_every_iterations()
    train_every_evals: int = _train_every_evals()

    def __post_init__(self):
        check_bounds(self, "direct")


@dataclass(frozen=True)
class InvariantConfig:
    """DA-QD (invariant model), our departure from the paper: what it changes in the
    authors' DA-QD, one switch per element (each false: the shared section's value)."""

    heading_state: bool = param(True, doc="the model's state in the robot's heading frame, without x, y "
                                          "and yaw (ensemble.state: heading)")
    holdout_by_episode: bool = param(True, doc="the early-stopping holdout of whole episodes "
                                               "(training.holdout_split: episode)")
    max_steps: int = param(100_000, ge=1, doc="gradient-step cap per training call, so that early stopping "
                                              "ends every call (the authors' cap; training.max_steps is DA-QD's)")
    # with the 5-step model trained every 100 evaluations, the members' mean lifts the ratio at
    # B = 1,000 from 1.39 to 2.02 (medians over seeds 0-2; notes/learner.md, session 14); the
    # spread limit stays off (with the 1-step model it cost the ratio, session 11)
    mean_of_members: bool = param(True, doc="imagined skills scored on the members' mean trajectory "
                                             "(discovery.aggregate: mean)")
    position_disagreement: bool = param(True, doc="uncertainty = spread of the members' final positions, also "
                                                  "for Table I's few-shot choice (ensemble.disagreement: position)")
    max_spread: float | None = param(None, gt=0, doc="imagination adds no skill whose members' final positions "
                                                     "spread more than this many l; null = no limit")
    train_every_evals: int = param(100, ge=0, doc="train once more than this many real evaluations were made "
                                                  "since the last training (training.train_every_evals is "
                                                  "DA-QD's 500): a 5-step model trains in seconds")
    model_step: int = param(5, divides=T, doc="control steps per model prediction (ensemble.step; 1: the "
                                               "authors' 10 ms): 5 makes an episode 60 predictions, and "
                                               "the forward descriptor, which reads every 5th state, reads "
                                               "only predicted ones")

    def __post_init__(self):
        check_bounds(self, "invariant")

    def apply(self, ensemble: EnsembleConfig, training: TrainingConfig, discovery):
        """The three sections as this algorithm runs them."""
        import dataclasses

        ensemble = dataclasses.replace(
            ensemble, state="heading" if self.heading_state else ensemble.state,
            disagreement="position" if self.position_disagreement else ensemble.disagreement,
            step=self.model_step)
        training = dataclasses.replace(
            training, holdout_split="episode" if self.holdout_by_episode else training.holdout_split,
            max_steps=self.max_steps, train_every_evals=self.train_every_evals)
        discovery = dataclasses.replace(
            discovery, aggregate="mean" if self.mean_of_members else discovery.aggregate,
            max_spread=self.max_spread)
        return ensemble, training, discovery
