"""Fitting the ensemble on the replay buffer, as the authors' MBRLTrainer.train_from_buffer.

Every call refits the normaliser on the whole buffer, splits off a holdout set
(random transitions as the authors, or whole episodes), and runs bootstrapped
minibatch epochs until the holdout loss stops improving.
The model and its optimiser persist between calls (warm start), as in the
authors' code, which never re-initialises the model (``refit: keep``). The refit
moves the function the kept weights compute; ``preserve`` rescales the weights so
that it does not, ``fresh`` starts over: the two diagnostics of the learner study.

Weight decay is torch Adam's ``weight_decay`` (an L2 term added to the gradient
before the moment estimates, not AdamW's decoupled decay) on every parameter of a
layer, weight and bias, as lifelong_rl's per-layer param groups do.

Randomness comes only from the numpy Generator passed in (holdout permutation,
bootstrap indices), so a call is a pure function of (model, optimiser state,
buffer, rng state) for a fixed number of torch threads.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from daqd.models.config import TrainingConfig
from daqd.models.ensemble import ProbabilisticEnsemble
from daqd.models.replay import ReplayBuffer


def make_optimizer(model: ProbabilisticEnsemble, config: TrainingConfig) -> torch.optim.Adam:
    groups = [
        {"params": [w, b], "weight_decay": decay}
        for (w, b), decay in zip(model.layers(), model.config.weight_decay)
    ]
    return torch.optim.Adam(groups, lr=config.lr)


def optimizer_state(optimizer: torch.optim.Optimizer) -> dict:
    """Per-parameter moments and step counts as numpy arrays, keyed ``param{i}`` in
    the optimiser's parameter order; hyperparameters come from the config."""
    return {
        f"param{i}": {k: v.detach().numpy().copy() for k, v in s.items()}
        for i, s in optimizer.state_dict()["state"].items()
    }


def load_optimizer_state(optimizer: torch.optim.Optimizer, state: dict) -> None:
    # torch.tensor copies, so later steps never write into the caller's arrays
    restored = {
        int(key.removeprefix("param")): {k: torch.tensor(np.asarray(v)) for k, v in s.items()}
        for key, s in state.items()
    }
    optimizer.load_state_dict({"state": restored, "param_groups": optimizer.state_dict()["param_groups"]})


def gaussian_nll(mean: torch.Tensor, logstd: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-member NLL without constants: mean over the batch of Σ_d[(μ−y)² e^{−2 logσ} + 2 logσ]."""
    return ((mean - target).square() * torch.exp(-2.0 * logstd) + 2.0 * logstd).sum(-1).mean(-1)


def train_step(
    model: ProbabilisticEnsemble,
    optimizer: torch.optim.Optimizer,
    x: torch.Tensor,
    y: torch.Tensor,
    pool: torch.Tensor,
    batch_size: int,
    rng: np.random.Generator,
) -> float:
    """One Adam step on standardised x (N, 66), y (N, 48): every member draws its
    own ``batch_size`` rows of ``pool`` uniformly with replacement (the bootstrap)."""
    rows = pool[torch.from_numpy(rng.integers(len(pool), size=(model.members, batch_size)))]
    loss = gaussian_nll(*model(x[rows]), y[rows]).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()


class EarlyStopping:
    """The authors' rule: stop after ``patience`` consecutive epochs whose
    holdout loss beats the best so far by less than ``min_improvement``
    (relative). The first epoch always sets the best."""

    def __init__(self, patience: int, min_improvement: float):
        self.patience, self.min_improvement = patience, min_improvement
        self.best = math.inf
        self.stale = 0
        self.history: list[float] = []

    @property
    def stop(self) -> bool:
        return self.stale >= self.patience

    def update(self, loss: float) -> None:
        if not self.history or self.best - loss > self.min_improvement * abs(self.best):
            self.best, self.stale = loss, 0
        else:
            self.stale += 1
        self.history.append(loss)


def holdout_split(n: int, config: TrainingConfig) -> int:
    """Number of training transitions: max(int((1-f) N), N - holdout_max), as the authors."""
    return max(int((1.0 - config.holdout_fraction) * n), n - config.holdout_max)


def episode_split(n: int, episode_length: int, config: TrainingConfig,
                  rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Train and holdout rows of ``n`` transitions stored oldest first in whole episodes
    of ``episode_length`` (a ring that wrapped may start with part of one, which then
    counts as an episode of its own): the holdout is whole episodes, as many as
    ``holdout_split`` leaves out in transitions (at least one, never all)."""
    # episodes counted from the newest end, so that only the oldest can be partial
    episode = (n - 1 - np.arange(n)) // episode_length
    n_episodes = int(episode[0]) + 1
    if n_episodes < 2:
        raise ValueError(f"a holdout of whole episodes needs at least 2 episodes, the buffer has {n_episodes}")
    n_out = min(max(1, round((n - holdout_split(n, config)) / episode_length)), n_episodes - 1)
    held = np.zeros(n_episodes, bool)
    held[rng.permutation(n_episodes)[:n_out]] = True
    rows = held[episode]
    # the training rows in a random order, as the transition split's (the bootstrap samples them)
    train_rows = np.flatnonzero(~rows)
    return torch.from_numpy(train_rows[rng.permutation(len(train_rows))]), torch.from_numpy(np.flatnonzero(rows))


def train(
    model: ProbabilisticEnsemble,
    optimizer: torch.optim.Optimizer,
    buffer: ReplayBuffer,
    config: TrainingConfig,
    rng: np.random.Generator,
) -> dict:
    s, a, s1 = buffer.arrays()
    n = len(s)
    if n < 2:
        raise ValueError(f"training needs at least 2 transitions, the buffer has {n}")
    inputs = model.representation.inputs(s, a)
    deltas = model.representation.targets(s, s1)
    del s, a, s1
    if config.refit == "fresh":
        model.reinitialise(torch.Generator().manual_seed(int(rng.integers(2**63))))
        optimizer.state.clear()  # Adam's moments belong to the old weights (it rebuilds them lazily)
    if config.refit == "preserve":
        model.refit_normaliser_preserving(inputs, deltas)
    else:
        model.fit_normaliser(inputs, deltas)
    with torch.no_grad():
        x = model.normalise_inputs(torch.from_numpy(inputs))
        y = model.normalise_targets(torch.from_numpy(deltas))
    del inputs, deltas

    if config.holdout_split == "episode":
        if not buffer.episode_length:
            raise ValueError("a holdout of whole episodes needs a buffer filled with add_episodes")
        train_rows, test_rows = episode_split(n, buffer.episode_length, config, rng)
    else:
        perm = torch.from_numpy(rng.permutation(n))
        n_train = holdout_split(n, config)
        train_rows, test_rows = perm[:n_train], perm[n_train:]
    n_train = len(train_rows)
    E = model.members
    x_test = x[test_rows].expand(E, -1, -1)
    y_test = y[test_rows].expand(E, -1, -1)
    steps_per_epoch = math.ceil(n_train / config.batch_size)

    stopping = EarlyStopping(config.patience, config.min_improvement)
    steps = 0
    while not stopping.stop and steps < config.max_steps:
        for _ in range(min(steps_per_epoch, config.max_steps - steps)):
            train_step(model, optimizer, x, y, train_rows, config.batch_size, rng)
            steps += 1
        with torch.no_grad():
            member_losses = gaussian_nll(*model(x_test), y_test)
        stopping.update(member_losses.mean().item())
    return {
        "epochs": len(stopping.history),
        "steps": steps,
        "holdout_loss_history": stopping.history,
        "holdout_loss": stopping.history[-1],
        "holdout_member_losses": member_losses.numpy().copy(),
        "n_transitions": n,
        "n_train": n_train,
        "n_holdout": n - n_train,
    }
