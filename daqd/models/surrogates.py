"""The evaluators the discovery loop plugs in for imagination: a dynamics ensemble
(DA-QD) or a direct genotype -> (descriptor, fitness) model (M-QD).

Both see every real evaluation through ``observe``, train on the authors'
schedule (iteration % 40 == 0, or more than 500 real evaluations since the last
training), and expose their full state as nested dicts of numpy values, so a run
resumed from ``state()`` continues bit for bit.

Both implement the loop's ``daqd.qd.protocols.Surrogate`` protocol. Each draws
its bootstrap/holdout randomness from the run's "surrogate" stream and its
initial weights from the "torch_init" stream (``daqd.rng``), never from the
loop's stream.

Transitions: a real episode has 301 states and 300 actions, so it yields 300
transitions (s_t, a_t, s_{t+1}), t = 0..299; for a model on a coarser time step
(``EnsembleConfig.step`` = k) 300 / k transitions (s_t, a_t..a_{t+k-1}, s_{t+k}), t = 0, k, ...
"""

from __future__ import annotations

import numpy as np

from daqd.hexapod.controller import targets_batch
from daqd.models.config import training_due
from daqd.models.direct import DirectConfig, DirectModel
from daqd.models.ensemble import EnsembleConfig, ProbabilisticEnsemble, config_state
from daqd.models.frames import action_windows, coarsen
from daqd.models.imagination import aggregate, disagreement, imagine
from daqd.models.replay import ReplayBuffer
from daqd.models.training import (
    TrainingConfig,
    load_optimizer_state,
    make_optimizer,
    optimizer_state,
    train,
)
from daqd.rng import generator, rng_from_state, rng_state, torch_seed
from daqd.tasks import get_task
from daqd.trajectory import ACTION_DIM, STATE_DIM, Trajectory


class _TrainingLog:
    """Per training call: iteration, epochs, steps, examples, and each epoch's holdout loss."""

    def __init__(self):
        self.calls: list[dict] = []

    def record(self, iteration: int, info: dict, n_examples: int) -> None:
        self.calls.append(
            {
                "iteration": int(iteration),
                "epochs": int(info["epochs"]),
                "steps": int(info["steps"]),
                "n_examples": int(n_examples),
                "holdout_loss": [float(x) for x in info["holdout_loss_history"]],
            }
        )

    @property
    def last_loss(self) -> float | None:
        return self.calls[-1]["holdout_loss"][-1] if self.calls else None

    def state(self) -> dict:
        def ints(key):
            return np.array([c[key] for c in self.calls], np.int64)

        losses = [x for c in self.calls for x in c["holdout_loss"]]
        return {
            "iteration": ints("iteration"),
            "epochs": ints("epochs"),  # splits holdout_loss into calls
            "steps": ints("steps"),
            "n_examples": ints("n_examples"),
            "holdout_loss": np.array(losses, np.float64),
        }

    def load_state(self, state: dict) -> None:
        losses = np.asarray(state["holdout_loss"], np.float64).tolist()
        bounds = np.cumsum(np.concatenate([[0], np.asarray(state["epochs"], np.int64)]))
        self.calls = [
            {
                "iteration": int(it),
                "epochs": int(ep),
                "steps": int(st),
                "n_examples": int(nx),
                "holdout_loss": losses[bounds[i] : bounds[i + 1]],
            }
            for i, (it, ep, st, nx) in enumerate(
                zip(state["iteration"], state["epochs"], state["steps"], state["n_examples"])
            )
        ]

    def summary(self) -> dict:
        return {
            "trainings": len(self.calls),
            "last_holdout_loss": self.last_loss,
            # flat, one entry per epoch of every call; epochs_per_training splits it
            "holdout_history": [x for c in self.calls for x in c["holdout_loss"]],
            "epochs_per_training": [c["epochs"] for c in self.calls],
            "steps_total": sum(c["steps"] for c in self.calls),
        }


def _info(info: dict, n_examples: int) -> dict:
    return {
        "holdout_loss": info["holdout_loss"],
        "steps": info["steps"],
        "epochs": info["epochs"],
        "n_transitions": n_examples,
    }


class _Scheduled:
    """The training schedule both surrogates share (``training_due``): a subclass
    says what it trains on (``_n_examples``, ``_fit``) and which config holds the
    schedule (``_schedule``); it keeps ``evals_since_train`` and a ``_TrainingLog``."""

    def maybe_train(self, iteration: int, archive=None) -> dict | None:
        """Train if the schedule says so and there are at least two examples.

        Args:
            iteration: The loop's iteration number.
            archive: The real archive (M-QD's direct model learns from it; the
                dynamics model ignores it and learns from its episode buffer).

        Returns:
            None if no training was due; otherwise ``holdout_loss``, ``steps``,
            ``epochs`` and ``n_transitions`` (the number of training examples).
        """
        if self._n_examples(archive) < 2 or not training_due(iteration, self.evals_since_train, self._schedule):
            return None
        info, n_examples = self._fit(archive)
        self.evals_since_train = 0
        self.log.record(iteration, info, n_examples)
        return _info(info, n_examples)


class DynamicsSurrogate(_Scheduled):
    """DA-QD: imagined rollouts of a probabilistic ensemble trained on every real transition.

    The methods are the ``daqd.qd.protocols.Surrogate`` contract's.

    Args:
        task: A task or its name (``daqd.tasks``): descriptors and fitness of a trajectory.
        start_state: The 48-D state every imagined rollout starts from.
        ensemble_cfg: The ensemble.
        training_cfg: Its training and schedule.
        aggregate: Which trajectory scores a skill: ``member0`` (the authors') or
            ``mean`` (the members' mean).
        seed: The run's seed (weights from its "torch_init" stream).
        rng: The "surrogate" stream; None draws it from ``seed``.
        replay_capacity: Control steps of real episodes the replay buffer keeps (transitions
            of a model on the control step; the same episodes on a coarser one).
        chunk: Genotypes per imagined batch (memory); None: all at once.

    Raises:
        ValueError: ``aggregate`` is neither ``member0`` nor ``mean``.
        ValueError: ``task`` names no task.
    """

    #: the format of the model file a run writes with --model-out (Table I's transfer and the model check read it)
    MODEL_FORMAT = "daqd.dynamics_model"

    def __init__(
        self,
        task,
        start_state,
        ensemble_cfg: EnsembleConfig = EnsembleConfig(),
        training_cfg: TrainingConfig = TrainingConfig(),
        aggregate: str = "member0",
        seed: int = 0,
        rng: np.random.Generator | None = None,
        replay_capacity: int = 1_000_000,
        chunk: int | None = None,
    ):
        if aggregate not in ("member0", "mean"):
            raise ValueError(f"aggregate must be 'member0' or 'mean', got {aggregate!r}")
        self.task = get_task(task) if isinstance(task, str) else task
        self.start_state = np.asarray(start_state, np.float32).reshape(STATE_DIM)
        self.training_cfg = training_cfg
        self.aggregate = aggregate
        self.chunk = chunk
        # weights and bootstrap draw from their own streams of the run's seed
        self.model = ProbabilisticEnsemble(ensemble_cfg, torch_seed(seed))
        self.optimizer = make_optimizer(self.model, training_cfg)
        step = ensemble_cfg.step
        self.buffer = ReplayBuffer(replay_capacity // step, action_dim=ACTION_DIM * step)
        self.rng = generator(seed, "surrogate") if rng is None else rng
        self.evals_since_train = 0
        self.log = _TrainingLog()

    def predict(self, genotypes):
        trajectory = imagine(self.model, genotypes, self.start_state, self.chunk)
        descriptors, fitness = aggregate(trajectory, self.task, self.aggregate)
        return descriptors, fitness, disagreement(trajectory, self.model.config.disagreement)

    def observe(self, genotypes, trajectory: Trajectory, descriptors=None, fitness=None) -> None:
        # whole episodes on the model's step (at step 1 the transitions of
        # trajectory.transitions()), so an incremental checkpoint can store each one once
        # (daqd.checkpoint)
        self.buffer.add_episodes(genotypes, *coarsen(trajectory.states, trajectory.actions, self.model.config.step))
        self.evals_since_train += len(genotypes)

    @property
    def _schedule(self) -> TrainingConfig:
        return self.training_cfg

    def _n_examples(self, archive) -> int:
        return len(self.buffer)

    def _fit(self, archive) -> tuple[dict, int]:
        info = train(self.model, self.optimizer, self.buffer, self.training_cfg, self.rng)
        return info, info["n_transitions"]

    def model_state(self) -> dict:
        """The ensemble alone (weights, normaliser, config)."""
        return self.model.state()

    def model_arrays(self) -> dict:
        return {
            "model": self.model.state(),
            "start_state": np.asarray(self.start_state, np.float64),
            "training_history": self.log.state(),
        }

    def state(self) -> dict:
        return {
            "kind": np.str_("dynamics"),
            "model": self.model.state(),
            "optimizer": optimizer_state(self.optimizer),
            # the whole ring; only its counters while a checkpoint takes it by
            # reference (daqd.checkpoint stores the episodes, once each)
            "replay": self.buffer.state(),
            "rng": rng_state(self.rng),
            "evals_since_train": np.int64(self.evals_since_train),
            "history": self.log.state(),
            "training_config": config_state(self.training_cfg),
            "aggregate": np.str_(self.aggregate),
            "start_state": self.start_state.copy(),
        }

    def load_state(self, state: dict, episodes: dict | None = None) -> None:
        self.model.load_state(state["model"])
        load_optimizer_state(self.optimizer, state["optimizer"])
        replay = state["replay"] if episodes is None else {**state["replay"], "episodes": episodes}
        self.buffer = ReplayBuffer.from_state(replay)
        self.rng = rng_from_state(state["rng"])
        self.evals_since_train = int(state["evals_since_train"])
        self.log.load_state(state["history"])

    def episode_buffer(self) -> ReplayBuffer:
        return self.buffer

    def episode_actions(self, genotypes, steps: int) -> np.ndarray | None:
        """The open-loop controller's joint targets, in float32 and in windows of the
        model's step as the buffer holds them (what imagination commands too); None for
        genotypes that are no controller parameters."""
        try:
            full = targets_batch(np.asarray(genotypes, np.float64))
        except ValueError:
            return None
        k = self.model.config.step
        if full.shape[1] < steps * k:
            return None
        return action_windows(full[:, :steps * k].astype(np.float32), k)

    def summary(self) -> dict:
        return {
            "kind": "dynamics",
            "architecture": self.model.architecture(),
            "transitions_seen": self.buffer.transitions_seen,
            "replay_size": len(self.buffer),
            "evals_since_train": self.evals_since_train,
            **self.log.summary(),
        }


class DirectSurrogate(_Scheduled):
    """M-QD: a direct genotype -> (descriptor, fitness) model fitted on the real archive.

    The methods are the ``daqd.qd.protocols.Surrogate`` contract's; it has no
    uncertainty (its disagreement is 0) and no episode buffer.

    Args:
        task: A task or its name (``daqd.tasks``): the descriptor's width.
        direct_cfg: The model, its training and schedule.
        seed: The run's seed (weights from its "torch_init" stream).
        rng: The "surrogate" stream; None draws it from ``seed``.

    Raises:
        ValueError: ``task`` names no task.
    """

    #: the format of the model file a run writes with --model-out (the model check reads it)
    MODEL_FORMAT = "daqd.direct_model"

    def __init__(self, task, direct_cfg: DirectConfig = DirectConfig(), seed: int = 0, rng: np.random.Generator | None = None):
        self.task = get_task(task) if isinstance(task, str) else task
        self.config = direct_cfg
        self.model = DirectModel(self.task.descriptor_dim, direct_cfg, torch_seed(seed))
        self.rng = generator(seed, "surrogate") if rng is None else rng
        self.evals_since_train = 0
        self.evals_seen = 0
        self.log = _TrainingLog()

    def predict(self, genotypes):
        descriptors, fitness = self.model.predict(genotypes)
        return descriptors, fitness, np.zeros(len(fitness), fitness.dtype)

    def observe(self, genotypes, trajectory=None, descriptors=None, fitness=None) -> None:
        self.evals_since_train += len(genotypes)
        self.evals_seen += len(genotypes)

    @property
    def _schedule(self) -> DirectConfig:
        return self.config

    def _n_examples(self, archive) -> int:
        return len(archive.fitness)

    def _fit(self, archive) -> tuple[dict, int]:
        info = self.model.fit(archive.genotypes, archive.descriptors, archive.fitness, self.rng)
        # n_transitions in the returned info: the training examples, here archive members
        return info, info["n_samples"]

    def model_state(self) -> dict:
        return self.model.state()

    def model_arrays(self) -> dict:
        return {"model": self.model.state(), "training_history": self.log.state()}

    def state(self) -> dict:
        return {
            "kind": np.str_("direct"),
            "model": self.model.state(),
            "rng": rng_state(self.rng),
            "evals_since_train": np.int64(self.evals_since_train),
            "evals_seen": np.int64(self.evals_seen),
            "history": self.log.state(),
        }

    def load_state(self, state: dict, episodes: dict | None = None) -> None:
        self.model.load_state(state["model"])
        self.rng = rng_from_state(state["rng"])
        self.evals_since_train = int(state["evals_since_train"])
        self.evals_seen = int(state["evals_seen"])
        self.log.load_state(state["history"])

    def episode_buffer(self) -> None:
        return None  # it learns from the archive, which the run's state holds

    def episode_actions(self, genotypes, steps: int) -> None:
        return None

    def summary(self) -> dict:
        return {
            "kind": "direct",
            "architecture": self.model.architecture(),
            "evals_seen": self.evals_seen,
            "evals_since_train": self.evals_since_train,
            **self.log.summary(),
        }
