"""One discovery loop for every algorithm: ``random``, ``qd``, ``mqd``, ``daqd``.

The loop only knows two evaluators: ``evaluate`` (the real simulator, params ->
Trajectory) and, for the model-based algorithms, a ``Surrogate`` that predicts
descriptors and fitness (``daqd.models.surrogates``). M-QD and DA-QD differ only
in the surrogate they plug in.

Budgets count real evaluations. Batches are cut at every snapshot count and at
the budget, so a snapshot "at 50,000 evaluations" holds exactly 50,000.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Callable, Literal, Protocol

import numpy as np

from daqd.config import require
from daqd.hexapod.controller import N_PARAMS
from daqd.qd.archive import ArchiveConfig, UnstructuredArchive
from daqd.qd.metrics import repertoire_stats
from daqd.qd.variation import emit, random_genotypes
from daqd.tasks import Task, final_outcome
from daqd.trajectory import Trajectory

ALGORITHMS = ("random", "qd", "mqd", "daqd")
MODEL_BASED = ("mqd", "daqd")

#: per-entry columns carried by every archive beside genotype, descriptor, fitness
EXTRA_COLUMNS = {"outcome": 3, "disagreement": 1}

METRIC_COLUMNS = (
    "iteration", "n_evals", "n_model_evals", "size", "qd_score", "max_fitness",
    "mean_fitness", "coverage", "true_pos", "false_pos", "imagined_generations",
    "imagined_size", "holdout_loss",
)


@dataclass(frozen=True)
class DiscoveryConfig:
    """The loop's hyperparameters (paper values as defaults)."""

    init_batch: int = 100
    #: random initialisation continues while the archive holds at most this many
    init_threshold: int = 15
    batch_size: int = 200
    iso_sigma: float = 0.01
    line_sigma: float = 0.2
    #: an imagination phase ends after this many additions to the imagined archive...
    min_imagined_additions: int = 100
    #: ...or after this many imagined generations (the authors had no cap)
    max_imagined_generations: int = 1000
    #: the paper's stopping rule: end the run when an imagination phase adds nothing
    stop_on_empty_imagination: bool = False
    #: imagined descriptor/fitness: member 0's trajectory (authors) or the members' mean
    aggregate: Literal["member0", "mean"] = "member0"

    def __post_init__(self):
        require(self.init_batch >= 1, f"discovery.init_batch must be >= 1, got {self.init_batch}")
        require(self.init_threshold >= 0, f"discovery.init_threshold must be >= 0, got {self.init_threshold}")
        require(self.batch_size >= 1, f"discovery.batch_size must be >= 1, got {self.batch_size}")
        require(self.iso_sigma >= 0, f"discovery.iso_sigma must be >= 0, got {self.iso_sigma}")
        require(self.line_sigma >= 0, f"discovery.line_sigma must be >= 0, got {self.line_sigma}")
        require(self.min_imagined_additions >= 1, "discovery.min_imagined_additions must be >= 1")
        require(self.max_imagined_generations >= 1, "discovery.max_imagined_generations must be >= 1")


class Surrogate(Protocol):
    """What a model-based algorithm plugs into the loop (``daqd.models.surrogates``)."""

    def predict(self, genotypes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Imagined descriptors (B, D), fitness (B,) and disagreement (B,)."""

    def observe(self, genotypes, trajectory: Trajectory, descriptors, fitness) -> None:
        """Every real evaluation, in order."""

    def maybe_train(self, iteration: int, archive) -> dict | None:
        """Train if due; return what happened (``holdout_loss``, ...) or None."""

    def state(self) -> dict:
        """Everything needed to resume bit for bit (picklable)."""

    def load_state(self, state: dict) -> None: ...

    def summary(self) -> dict:
        """For inspect and progress: architecture, transitions seen, losses."""


def new_archive(task: Task, cfg: ArchiveConfig) -> UnstructuredArchive:
    return UnstructuredArchive(cfg.l, cfg.eps, cfg.k, task.descriptor_dim, N_PARAMS, extra=EXTRA_COLUMNS)


@dataclass
class Discovery:
    """State of one run; :meth:`step` performs one iteration."""

    task: Task
    algo: str
    evaluate: Callable[[np.ndarray], Trajectory]
    archive_cfg: ArchiveConfig
    cfg: DiscoveryConfig
    seed: int
    budget: int
    surrogate: Surrogate | None = None
    snapshot_at: tuple[int, ...] = ()
    # state
    iteration: int = 0
    n_evals: int = 0
    n_model_evals: int = 0
    finished: bool = False
    metrics: list = field(default_factory=list)
    snapshots: dict = field(default_factory=dict)
    last_train: dict | None = None

    def __post_init__(self):
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; choose one of {list(ALGORITHMS)}")
        if (self.algo in MODEL_BASED) != (self.surrogate is not None):
            raise ValueError(f"algorithm {self.algo!r} {'needs' if self.algo in MODEL_BASED else 'takes no'} surrogate")
        if self.budget < 1:
            raise ValueError(f"budget must be >= 1 real evaluation, got {self.budget}")
        bad = [s for s in self.snapshot_at if not 0 < s <= self.budget]
        if bad:
            raise ValueError(f"snapshot counts {bad} lie outside (0, budget={self.budget}]")
        self.snapshot_at = tuple(sorted(set(self.snapshot_at)))
        self.rng = np.random.default_rng(self.seed)
        self.archive = new_archive(self.task, self.archive_cfg)
        self.imagined_size = 0

    # -- one iteration --------------------------------------------------------------

    def _room(self) -> int:
        """Real evaluations allowed before the next snapshot or the budget."""
        nxt = [s for s in self.snapshot_at if s > self.n_evals] + [self.budget]
        return min(nxt) - self.n_evals

    def _offspring(self, archive: UnstructuredArchive, n: int) -> np.ndarray:
        return emit(archive.genotypes, n, self.rng, iso_sigma=self.cfg.iso_sigma, line_sigma=self.cfg.line_sigma)

    def _imagine(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Imagined QD from a copy of the real archive until enough additions.

        Returns every genotype ever accepted into the imagined archive (also
        those replaced later in imagination: the authors evaluate them all),
        their predicted disagreement, and the number of imagined generations.
        """
        imagined = self.archive.copy()
        added, disagreement = [], []
        n_added, generations = 0, 0
        while n_added < self.cfg.min_imagined_additions and generations < self.cfg.max_imagined_generations:
            offspring = self._offspring(imagined, self.cfg.batch_size)
            desc, fit, dis = self.surrogate.predict(offspring)
            outcome = np.full((len(offspring), 3), np.nan)
            status = imagined.add(offspring, desc, fit, extra={"outcome": outcome, "disagreement": dis[:, None]})
            keep = status > 0
            added.append(offspring[keep])
            disagreement.append(dis[keep])
            n_added += int(keep.sum())
            generations += 1
            self.n_model_evals += len(offspring)
        self.imagined_size = len(imagined)
        return np.concatenate(added), np.concatenate(disagreement), generations

    def step(self) -> dict:
        """Run one iteration; returns its metrics row."""
        room = self._room()
        stats = {"true_pos": 0, "false_pos": 0, "imagined_generations": 0}
        predicted_dis = None
        if len(self.archive) <= self.cfg.init_threshold:
            genotypes = random_genotypes(min(self.cfg.init_batch, room), N_PARAMS, self.rng)
        elif self.algo == "random":
            genotypes = random_genotypes(min(self.cfg.batch_size, room), N_PARAMS, self.rng)
        elif self.algo == "qd":
            genotypes = self._offspring(self.archive, min(self.cfg.batch_size, room))
        else:
            genotypes, predicted_dis, stats["imagined_generations"] = self._imagine()
            if len(genotypes) == 0:
                if self.cfg.stop_on_empty_imagination:
                    self.finished = True
                    return self._record(stats)
                # Nothing looked promising within the generation cap: spend one
                # ordinary QD generation for real rather than stall the budget.
                genotypes = self._offspring(self.archive, min(self.cfg.batch_size, room))
                predicted_dis = None
            genotypes = genotypes[:room]
            if predicted_dis is not None:
                predicted_dis = predicted_dis[:room]

        traj = self.evaluate(genotypes)
        desc, fit = self.task.evaluate(traj.states)
        dis = np.zeros(len(genotypes)) if predicted_dis is None else predicted_dis
        status = self.archive.add(
            genotypes, desc, fit, extra={"outcome": final_outcome(traj.states), "disagreement": dis[:, None]}
        )
        self.n_evals += len(genotypes)
        if self.surrogate is not None:
            if stats["imagined_generations"]:
                stats["true_pos"] = int((status > 0).sum())
                stats["false_pos"] = int((status == 0).sum())
            self.surrogate.observe(genotypes, traj, desc, fit)
            info = self.surrogate.maybe_train(self.iteration, self.archive)
            if info is not None:
                self.last_train = info
        if self.n_evals in self.snapshot_at:
            self.snapshots[self.n_evals] = archive_arrays(self.archive)
        self.finished = self.n_evals >= self.budget
        return self._record(stats)

    def _record(self, stats: dict) -> dict:
        holdout = (self.last_train or {}).get("holdout_loss", float("nan"))
        row = {
            "iteration": self.iteration,
            "n_evals": self.n_evals,
            "n_model_evals": self.n_model_evals,
            **repertoire_stats(self.task, self.archive.descriptors, self.archive.fitness),
            **stats,
            "imagined_size": self.imagined_size,
            "holdout_loss": float(holdout),
        }
        self.metrics.append([row[c] for c in METRIC_COLUMNS])
        self.iteration += 1
        return row

    def metrics_table(self) -> dict[str, np.ndarray]:
        table = np.asarray(self.metrics, dtype=float).reshape(-1, len(METRIC_COLUMNS))
        return {c: table[:, i] for i, c in enumerate(METRIC_COLUMNS)}

    # -- resume ---------------------------------------------------------------------

    def state(self) -> dict:
        """Everything needed to continue the run exactly."""
        return {
            "archive": self.archive.state(),
            "rng": json.dumps(self.rng.bit_generator.state),
            "counters": np.array([self.iteration, self.n_evals, self.n_model_evals, self.imagined_size, int(self.finished)]),
            "metrics": np.asarray(self.metrics, dtype=float).reshape(-1, len(METRIC_COLUMNS)),
            "snapshots": {f"eval_{k}": v for k, v in self.snapshots.items()},
            "last_train": json.dumps(self.last_train),
            "surrogate": None if self.surrogate is None else self.surrogate.state(),
        }

    def load_state(self, state: dict) -> None:
        c = self.archive_cfg
        self.archive = UnstructuredArchive.from_state(state["archive"], c.l, c.eps, c.k)
        self.rng.bit_generator.state = json.loads(state["rng"])
        it, ne, nm, isz, fin = (int(v) for v in state["counters"])
        self.iteration, self.n_evals, self.n_model_evals, self.imagined_size, self.finished = it, ne, nm, isz, bool(fin)
        self.metrics = [list(r) for r in np.asarray(state["metrics"])]
        self.snapshots = {int(k.split("_")[1]): v for k, v in state["snapshots"].items()}
        self.last_train = json.loads(state["last_train"])
        if self.surrogate is not None:
            self.surrogate.load_state(state["surrogate"])


def archive_arrays(archive: UnstructuredArchive) -> dict[str, np.ndarray]:
    """The archive as the run file stores it (copies, so later changes don't leak)."""
    return {
        "genotypes": archive.genotypes.copy(),
        "descriptors": archive.descriptors.copy(),
        "fitness": archive.fitness.copy(),
        "outcome": archive.extra["outcome"].copy(),
        "disagreement": archive.extra["disagreement"][:, 0].copy(),
    }
