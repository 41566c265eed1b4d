"""One discovery loop for every algorithm (the registry in ``daqd.algorithms``
names them: random, qd, mqd, daqd, map-elites).

An iteration asks an emitter for genotypes, evaluates them for real, adds them
to the archive, tells the emitter what became of them, and lets the surrogate (if
any) observe and train. The loop knows neither which emitter, nor which archive,
nor which evaluator it calls (the simulator, or a frozen model in continual
acquisition), nor which robot: the task supplies the per-skill columns the archive
keeps beside descriptor and fitness. The algorithms differ only in the parts they
plug in.

Every algorithm starts alike: random genotypes in batches of ``init_batch``
while the archive holds at most ``init_threshold`` entries.

Budgets count real evaluations; the last batch is cut at the budget. The
archive takes a batch one candidate at a time, so the loop records the
repertoire after every single real evaluation (``/curve`` in the run file: size,
QD-score, max and mean fitness, coverage), and a snapshot "at 50,000
evaluations" is the archive after exactly 50,000, taken between the candidates
of the batch that crosses it. A snapshot only observes: the batch goes on, the
next one is bred from the whole, and the run is the same run with or without it.

When an emitter proposes skills with a model's predictions, the loop keeps a
prediction record per real evaluation (``/predictions`` in the run file):
predicted descriptor, fitness and disagreement beside the real ones, the
iteration and the training call whose model made the prediction; and one row
per training call (``/trainings``: its iteration, the real evaluations seen).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np

from daqd.config import check_bounds, param
from daqd.qd.emitters import SOURCES, Emitter, Proposal, RandomEmitter
from daqd.qd.metrics import repertoire_stats
from daqd.qd.protocols import Archive, Surrogate
from daqd.rng import generator, rng_from_state, rng_state
from daqd.tasks import Task
from daqd.trajectory import Trajectory

#: the loop's own per-entry column: the disagreement of the model that chose the skill
LOOP_COLUMNS = {"disagreement": 1}


def archive_columns(task: Task) -> dict[str, int]:
    """Every per-entry column of a discovery archive beside genotype, descriptor and
    fitness: the task's (the hexapod's ``outcome``), then the loop's."""
    return {**dict(task.columns), **LOOP_COLUMNS}

METRIC_COLUMNS = (
    "iteration", "n_evals", "n_model_evals", "size", "qd_score", "max_fitness",
    "mean_fitness", "coverage", "true_pos", "false_pos", "imagined_generations",
    "imagined_size", "holdout_loss", "source",
)

#: the repertoire after every real evaluation (``/curve``): row i holds it after i + 1
CURVE_COLUMNS = ("n_evals", "size", "qd_score", "max_fitness", "mean_fitness", "coverage")

#: prediction records: one row per real evaluation of a model-chosen genotype
PREDICTION_COLUMNS = ("iteration", "training_call", "status", "predicted_fitness", "fitness", "disagreement")


@dataclass(frozen=True)
class DiscoveryConfig:
    """The loop's hyperparameters (paper values as defaults)."""

    init_batch: int = param(100, ge=1, doc="random genotypes per initial batch")
    init_threshold: int = param(15, ge=0, doc="random initialisation continues while the archive holds at most this many")
    batch_size: int = param(200, ge=1, doc="offspring per (imagined) generation")
    iso_sigma: float = param(0.01, ge=0, doc="Iso+LineDD isotropic noise (sigma_1)")
    line_sigma: float = param(0.2, ge=0, doc="Iso+LineDD line noise (sigma_2)")
    min_imagined_additions: int = param(100, ge=1, doc="an imagination phase ends after this many imagined additions...")
    max_imagined_generations: int | None = param(
        1000, ge=1, doc="...or after this many imagined generations; null = no cap (the authors' code)")
    stop_on_empty_imagination: bool = param(
        False, doc="the paper's stopping rule: end the run when an imagination phase adds nothing "
                   "(false: spend one ordinary QD generation instead)")
    aggregate: Literal["member0", "mean"] = param(
        "member0", doc="imagined descriptor/fitness: member 0's trajectory (authors) or the members' mean")
    max_spread: float | None = param(
        None, gt=0, doc="imagination adds no skill whose members' final positions spread more than this "
                        "many l (needs ensemble.disagreement: position and the omni task); null = no limit "
                        "(the authors)")

    def __post_init__(self):
        check_bounds(self, "discovery")


@dataclass
class Discovery:
    """State of one run; :meth:`step` performs one iteration.

    ``archive`` is the empty archive the run starts from; ``emitter`` proposes
    every generation after the random initialisation; ``surrogate`` (model-based
    algorithms) observes every real evaluation and trains when due.
    """

    task: Task
    evaluate: Callable[[np.ndarray], Trajectory]
    archive: Archive
    emitter: Emitter
    cfg: DiscoveryConfig
    seed: int
    budget: int
    surrogate: Surrogate | None = None
    snapshot_at: tuple[int, ...] = ()
    #: also keep the surrogate's model at every snapshot count (``--model-out``)
    snapshot_models: bool = False
    #: the registry name, recorded in the run file
    algo: str = ""
    # state
    iteration: int = 0
    n_evals: int = 0
    n_model_evals: int = 0
    finished: bool = False
    metrics: list = field(default_factory=list)
    snapshots: dict = field(default_factory=dict)
    #: the surrogate's model state at each snapshot count (with ``snapshot_models``)
    model_snapshots: dict = field(default_factory=dict)
    #: (evaluations, len(CURVE_COLUMNS)) blocks, one per iteration
    curve: list = field(default_factory=list)
    last_train: dict | None = None
    predictions: list = field(default_factory=list)
    #: (iteration, real evaluations seen) of every training call of the surrogate
    trainings: list = field(default_factory=list)

    def __post_init__(self):
        if self.budget < 1:
            raise ValueError(f"budget must be >= 1 real evaluation, got {self.budget}")
        bad = [s for s in self.snapshot_at if not 0 < s <= self.budget]
        if bad:
            raise ValueError(f"snapshot counts {bad} lie outside (0, budget={self.budget}]")
        if len(self.archive):
            raise ValueError("a run starts from an empty archive")
        if self.snapshot_models and self.surrogate is None:
            raise ValueError("model snapshots need a surrogate")
        self.snapshot_at = tuple(sorted(set(self.snapshot_at)))
        self.rng = generator(self.seed, "loop")
        # the loop's own and stateless: no state of it to checkpoint
        self.init_emitter = RandomEmitter(self.archive.genotypes.shape[1])
        self.imagined_size = 0

    # -- one iteration --------------------------------------------------------------

    def _room(self) -> int:
        """Real evaluations left in the budget."""
        return self.budget - self.n_evals

    def _ask(self, room: int) -> tuple[Emitter, Proposal]:
        if len(self.archive) <= self.cfg.init_threshold:
            return self.init_emitter, self.init_emitter.ask(self.archive, min(self.cfg.init_batch, room), self.rng)
        return self.emitter, self.emitter.ask(self.archive, min(self.cfg.batch_size, room), self.rng)

    def step(self) -> dict:
        """Run one iteration; returns its metrics row."""
        room = self._room()
        # the model that proposes now is the one of the latest training call
        training_call = len(self.trainings) - 1
        emitter, proposal = self._ask(room)
        self.n_model_evals += int(proposal.stats.get("model_evals", 0))
        if "imagined_size" in proposal.stats:
            self.imagined_size = int(proposal.stats["imagined_size"])
        if len(proposal) == 0:  # an emitter that proposes nothing ends the run
            self.finished = True
            return self._record(proposal, None)
        proposal = proposal.head(room)

        traj = self.evaluate(proposal.genotypes)
        desc, fit = self.task.evaluate(traj.states)
        extra = self.task.extra(traj.states)
        if proposal.predicted is not None:
            extra["disagreement"] = proposal.predicted["disagreement"][:, None]
        status = self._add(proposal.genotypes, desc, fit, extra)
        emitter.tell(self.archive, proposal, desc, fit, status)
        self.n_evals += len(proposal)
        if proposal.predicted is not None:
            self._keep_predictions(proposal, desc, fit, status, training_call)
        if self.surrogate is not None:
            self.surrogate.observe(proposal.genotypes, traj, desc, fit)
            info = self.surrogate.maybe_train(self.iteration, self.archive)
            if info is not None:
                self.last_train = info
                self.trainings.append((self.iteration, self.n_evals))
        if self.n_evals in self.snapshot_at and self.snapshot_models:
            # at a batch's end: the model after that batch, the one that proposes the next
            self.model_snapshots[self.n_evals] = self.surrogate.model_state()
        self.finished = self.n_evals >= self.budget
        return self._record(proposal, status)

    def _add(self, genotypes, desc, fit, extra) -> np.ndarray:
        """Insert a batch one candidate at a time (an archive's batch is exactly
        that sequence), recording the repertoire after each and taking the
        snapshots whose counts fall in this batch."""
        n = len(fit)
        status = np.empty(n, np.int8)
        rows = np.empty((n, len(CURVE_COLUMNS)))
        for i in range(n):
            one = slice(i, i + 1)
            status[one] = self.archive.add(genotypes[one], desc[one], fit[one],
                                           extra={k: v[one] for k, v in extra.items()})
            count = self.n_evals + i + 1
            stats = repertoire_stats(self.task, self.archive)
            rows[i] = [count] + [stats[c] for c in CURVE_COLUMNS[1:]]
            if count in self.snapshot_at:
                self.snapshots[count] = archive_arrays(self.archive)
                if self.snapshot_models and i < n - 1:
                    # inside a batch: the model that chose it (it has not seen the batch yet)
                    self.model_snapshots[count] = self.surrogate.model_state()
        self.curve.append(rows)
        return status

    def _keep_predictions(self, proposal: Proposal, desc, fit, status, training_call: int) -> None:
        p = proposal.predicted
        n = len(proposal)
        scalars = np.stack([
            np.full(n, self.iteration), np.full(n, training_call), status,
            p["fitness"], fit, p["disagreement"],
        ], axis=1).astype(np.float64)
        self.predictions.append({
            "columns": scalars,
            "predicted_descriptors": np.asarray(p["descriptors"], np.float64),
            "descriptors": np.asarray(desc, np.float64),
        })

    def _record(self, proposal: Proposal, status) -> dict:
        holdout = (self.last_train or {}).get("holdout_loss", float("nan"))
        # true/false positives: only genotypes a model chose (not the random
        # initialisation, nor the fallback generation of an empty imagination)
        chosen = status is not None and proposal.source == "imagination"
        row = {
            "iteration": self.iteration,
            "n_evals": self.n_evals,
            "n_model_evals": self.n_model_evals,
            **repertoire_stats(self.task, self.archive),
            "true_pos": int((status > 0).sum()) if chosen else 0,
            "false_pos": int((status == 0).sum()) if chosen else 0,
            "imagined_generations": int(proposal.stats.get("imagined_generations", 0)),
            "imagined_size": self.imagined_size,
            "holdout_loss": float(holdout),
            "source": SOURCES.index(proposal.source),
        }
        self.metrics.append([row[c] for c in METRIC_COLUMNS])
        self.iteration += 1
        return row

    def metrics_table(self) -> dict[str, np.ndarray]:
        table = np.asarray(self.metrics, dtype=float).reshape(-1, len(METRIC_COLUMNS))
        return {c: table[:, i] for i, c in enumerate(METRIC_COLUMNS)}

    def curve_table(self) -> dict[str, np.ndarray]:
        """The repertoire after every real evaluation, as the run file stores it (``/curve``)."""
        table = self._curve_array()
        out = {c: table[:, i] for i, c in enumerate(CURVE_COLUMNS)}
        out["n_evals"] = out["n_evals"].astype(np.int64)
        out["size"] = out["size"].astype(np.int64)
        return out

    def _curve_array(self) -> np.ndarray:
        if not self.curve:
            return np.empty((0, len(CURVE_COLUMNS)))
        if len(self.curve) > 1:  # one block, so that state() and later calls stay cheap
            self.curve = [np.concatenate(self.curve)]
        return self.curve[0]

    def trainings_table(self) -> dict[str, np.ndarray]:
        """Per training call: its iteration and the real evaluations the model had seen."""
        t = np.asarray(self.trainings, np.int64).reshape(-1, 2)
        return {"iteration": t[:, 0].copy(), "n_evals": t[:, 1].copy()}

    def predictions_table(self) -> dict[str, np.ndarray]:
        """The prediction records as the run file stores them (``/predictions``)."""
        d = self.task.descriptor_dim
        if not self.predictions:
            cols = np.empty((0, len(PREDICTION_COLUMNS)))
            pred, real = np.empty((0, d)), np.empty((0, d))
        else:
            cols = np.concatenate([p["columns"] for p in self.predictions])
            pred = np.concatenate([p["predicted_descriptors"] for p in self.predictions])
            real = np.concatenate([p["descriptors"] for p in self.predictions])
        table = {c: cols[:, i] for i, c in enumerate(PREDICTION_COLUMNS)}
        for key in ("iteration", "training_call", "status"):
            table[key] = table[key].astype(np.int64)
        return {**table, "predicted_descriptors": pred, "descriptors": real}

    # -- resume ---------------------------------------------------------------------

    def state(self) -> dict:
        """Everything needed to continue the run exactly."""
        return {
            "archive": self.archive.state(),
            "rng": rng_state(self.rng),
            "counters": np.array([self.iteration, self.n_evals, self.n_model_evals, self.imagined_size, int(self.finished)]),
            "metrics": np.asarray(self.metrics, dtype=float).reshape(-1, len(METRIC_COLUMNS)),
            "snapshots": {f"eval_{k}": v for k, v in self.snapshots.items()},
            "curve": self._curve_array().copy(),
            "last_train": dict(self.last_train) if self.last_train else None,
            "predictions": self.predictions_table(),
            "trainings": np.asarray(self.trainings, np.int64).reshape(-1, 2),
            "surrogate": None if self.surrogate is None else self.surrogate.state(),
            "emitter": self.emitter.state(),
        }

    def load_state(self, state: dict, episodes: dict | None = None) -> None:
        """Continue from :meth:`state`; ``episodes`` for a surrogate whose episode
        buffer the state holds by reference (``daqd.checkpoint``)."""
        self.archive = self.archive.restore(state["archive"])
        self.rng = rng_from_state(state["rng"])
        it, ne, nm, isz, fin = (int(v) for v in state["counters"])
        self.iteration, self.n_evals, self.n_model_evals, self.imagined_size, self.finished = it, ne, nm, isz, bool(fin)
        self.metrics = [list(r) for r in np.asarray(state["metrics"])]
        self.snapshots = {int(k.split("_")[1]): v for k, v in state["snapshots"].items()}
        curve = np.asarray(state["curve"], float).reshape(-1, len(CURVE_COLUMNS))
        self.curve = [curve.copy()] if len(curve) else []
        self.last_train = state["last_train"]
        p = state["predictions"]
        self.predictions = [] if len(p["iteration"]) == 0 else [{
            "columns": np.stack([np.asarray(p[c], np.float64) for c in PREDICTION_COLUMNS], axis=1),
            "predicted_descriptors": np.asarray(p["predicted_descriptors"], np.float64),
            "descriptors": np.asarray(p["descriptors"], np.float64),
        }]
        self.trainings = [tuple(int(v) for v in row) for row in np.asarray(state["trainings"])]
        if self.surrogate is not None:
            self.surrogate.load_state(state["surrogate"], episodes)
        self.emitter.load_state(state["emitter"])


def archive_arrays(archive: Archive) -> dict[str, np.ndarray]:
    """The archive as the run file stores it: its state, width-1 extra columns
    flattened (``disagreement`` (N,)). Copies, so later changes don't leak."""
    return {k: (v[:, 0].copy() if v.ndim == 2 and v.shape[1] == 1 and k not in ("genotypes", "descriptors") else v.copy())
            for k, v in archive.state().items()}
