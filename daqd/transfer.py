"""Continual skill acquisition (paper §V-C, Table I).

The dynamics model learnt by DA-QD on the omni task is reused, frozen, to learn
a forward-walking repertoire (6-D orientation descriptor) purely in
imagination. The imagined repertoire is then executed in the simulator:

- **DA-QD**: every imagined skill is evaluated for real and added to a real
  forward archive (evaluations = imagined repertoire size);
- **DA-QD (20-shot)**: the 20 imagined skills with the lowest disagreement,
  executed: best and mean real return;
- **DA-QD (0-shot)**: of those 20, the one with the best imagined return.

The imagined run is the ordinary discovery loop (``algo="qd"``, built and run as
the discovery stage builds and runs it, checkpoints and resume included) whose
evaluator is the model: one code path, a Trajectory either way.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daqd import h5
from daqd.algorithms import get_algorithm, typed_sections
from daqd.checkpoint import Checkpoint, remove_stale_temporaries
from daqd.config import canonical_json, require
from daqd.experiment import build_run, checkpoint_path, run_to_end
from daqd.stage_config import file_sha256
from daqd.qd.discovery import archive_arrays
from daqd.tasks import get_task
from daqd.trajectory import Trajectory

TASK = "forward"


@dataclass(frozen=True)
class TransferStage:
    """The transfer stage's config: the ``sim``, ``archive`` and ``discovery``
    sections of its imagined QD run (QD's), and Table I's few-shot count.

    Raises:
        ConfigError: ``few_shot`` is below 1.
    """

    sim: dict = field(default_factory=dict)
    archive: dict = field(default_factory=dict)
    discovery: dict = field(default_factory=dict)
    few_shot: int = 20

    def __post_init__(self):
        require(self.few_shot >= 1, f"few_shot must be >= 1, got {self.few_shot}")


class ImaginedEvaluator:
    """The real evaluator's interface, answered by a frozen dynamics model.

    Returns the Trajectory the descriptor and fitness are read from: member 0's
    or the members' mean (``aggregate``), shape (B, T+1, 48).
    """

    def __init__(self, model, start_state: np.ndarray, aggregate: str):
        self.model, self.start_state, self.aggregate = model, start_state, aggregate

    def rollouts(self, genotypes: np.ndarray) -> Trajectory:
        from daqd.models.imagination import imagine

        return imagine(self.model, genotypes, self.start_state)

    def __call__(self, genotypes: np.ndarray) -> Trajectory:
        from daqd.models.imagination import aggregate_states

        traj = self.rollouts(genotypes)
        return Trajectory(aggregate_states(traj, self.aggregate).astype(np.float64), traj.actions[0])

    def disagreement(self, genotypes: np.ndarray) -> np.ndarray:
        from daqd.models.imagination import disagreement

        return disagreement(self.rollouts(genotypes), self.model.config.disagreement).astype(np.float64)


def load_model(path):
    """The ensemble, its start state and the file's contents from a
    ``daqd.dynamics_model`` file.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        FormatError: It is no dynamics model file of this version.
        ConfigError: Its model config is not a valid ``EnsembleConfig``.
    """
    from daqd.models.ensemble import ProbabilisticEnsemble

    content = h5.read_file(path, "daqd.dynamics_model")
    return ProbabilisticEnsemble.from_state(content.data["model"]), np.asarray(content.data["start_state"], float), content


def select_few_shot(disagreement: np.ndarray, imagined_return: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """Indices of the ``n`` lowest-disagreement skills (ties by index), and the
    one among them with the best imagined return (the 0-shot choice)."""
    order = np.lexsort((np.arange(len(disagreement)), disagreement))
    chosen = order[: min(n, len(order))]
    zero_shot = int(chosen[np.argmax(imagined_return[chosen])])
    return chosen, zero_shot


def _summary(fitness: np.ndarray) -> dict:
    return {"best_return": float(np.max(fitness)), "mean_return": float(np.mean(fitness))}


def transfer(model_path, imagined: int, seed: int, out, *, stage: TransferStage = TransferStage(),
             workers: int = 1, progress: bool = True, checkpoint_every_s: float = 60.0) -> Path:
    """``daqd transfer``: Table I's DA-QD rows of one seed, written to ``out`` (``daqd.transfer``).

    QD in imagination runs through the discovery stage's builder and loop, with its
    checkpoints beside ``out`` (``OUT.stem + ".ckpt.h5"``): a killed transfer started
    again with the same arguments and model file resumes where its imagination was
    (at its end, once it was over) and writes the same bytes.

    Args:
        model_path: The dynamics model file DA-QD's discovery wrote.
        imagined: Imagined evaluations of QD in imagination.
        seed: The seed of the imagined run.
        out: The transfer file.
        stage: Its ``sim``, ``archive``, ``discovery`` sections and few-shot count;
            ``discovery.aggregate`` defaults to the model's own algorithm's.
        workers: Simulator processes for the real evaluation of the imagined archive.
        progress: Show a progress bar.
        checkpoint_every_s: Seconds between checkpoints of the imagination.

    Returns:
        ``out``.

    Raises:
        FileNotFoundError: ``model_path`` does not exist.
        FormatError: It is no dynamics model file of this version.
        ConfigError: An invalid config section.
        OSError: ``out`` cannot be written.
    """
    from daqd.hexapod.evaluator import Evaluator

    out = Path(out)
    task = get_task(TASK)
    # the imagined run is QD's loop: QD's sections, QD's parts
    qd = get_algorithm("qd")
    typed = typed_sections(qd.name, task, {"sim": stage.sim, "archive": stage.archive, "discovery": stage.discovery})
    archive_cfg, loop_cfg, sim_cfg = typed["archive"], typed["discovery"], typed["sim"]
    model, start_state, model_file = load_model(model_path)
    # imagined skills are scored as the model's own algorithm scores them (member 0 for
    # the authors' DA-QD, the members' mean for the invariant one), unless given here
    if "aggregate" not in (stage.discovery or {}):
        own = (model_file.config.get("discovery") or {}).get("aggregate", loop_cfg.aggregate)
        loop_cfg = typed["discovery"] = dataclasses.replace(loop_cfg, aggregate=own)
    imagined_eval = ImaginedEvaluator(model, start_state, loop_cfg.aggregate)
    config = {
        "task": TASK, "imagined": int(imagined), "seed": int(seed), "model": str(model_path),
        "model_config": model_file.config, "few_shot": stage.few_shot,
        "sim": dataclasses.asdict(sim_cfg), "archive": dataclasses.asdict(archive_cfg),
        "discovery": dataclasses.asdict(loop_cfg),
    }
    # keyed on the model's bytes too: a model retrained under the same name is another run
    ckpt = Checkpoint(checkpoint_path(out), config, canonical_json({**config, "model_sha256": file_sha256(model_path)}),
                      stage="transfer")
    remove_stale_temporaries([out, ckpt.path, ckpt.store_path])

    # 1. QD in imagination, model frozen, from random initialisation
    run = build_run(qd.name, TASK, typed, evaluate=imagined_eval, start_state=start_state, seed=seed,
                    budget=imagined)
    run_to_end(run, ckpt, checkpoint_every_s=checkpoint_every_s, progress=progress, desc="imagine forward",
               unit="imagined", what="imagined evaluations")
    imagined_archive = archive_arrays(run.archive)
    imagined_archive["disagreement"] = imagined_eval.disagreement(imagined_archive["genotypes"])
    n = len(imagined_archive["fitness"])

    # 2. every imagined skill in the simulator, into a real forward archive
    with Evaluator(workers=workers, config=sim_cfg) as evaluator:
        traj = evaluator.evaluate(imagined_archive["genotypes"])
    real_desc, real_fit = task.evaluate(traj.states)
    real = qd.make_archive(task, typed)
    real.add(imagined_archive["genotypes"], real_desc, real_fit,
             extra={**task.extra(traj.states), "disagreement": imagined_archive["disagreement"][:, None]})
    real_archive = archive_arrays(real)

    # 3. zero- and few-shot selection by lowest disagreement; the chosen skills
    #    were among those just executed (episodes are deterministic), so their
    #    real returns are read, not re-simulated.
    chosen, zero = select_few_shot(imagined_archive["disagreement"], imagined_archive["fitness"], stage.few_shot)
    rows = {
        "DA-QD": {"evaluations": n, **_summary(real_archive["fitness"]), "repertoire_size": len(real)},
        "DA-QD (20-shot)": {"evaluations": len(chosen), **_summary(real_fit[chosen]), "repertoire_size": None},
        "DA-QD (0-shot)": {"evaluations": 1, "best_return": float(real_fit[zero]), "mean_return": None,
                           "repertoire_size": None},
    }
    arrays = {
        "imagined_archive": imagined_archive,
        "imagined_metrics": run.metrics_table(),
        "real_evaluation": {"descriptors": real_desc, "fitness": real_fit},
        "real_archive": real_archive,
        "few_shot": {"indices": chosen.astype(np.int64), "zero_shot_index": np.int64(zero)},
    }
    attrs = {"imagined_size": n, "summary": rows, "n_model_evals": run.n_evals}
    h5.write_file(out, "daqd.transfer", arrays, attrs=attrs, config=config, seed=seed)
    ckpt.discard()  # only now: until the file is in place the checkpoint is the imagination's result
    return out


def imagined_archive_size(path) -> int:
    """The imagined repertoire size of a transfer file (the "QD (Equivalent)" budget)."""
    content = h5.read_file(path, "daqd.transfer")
    return int(content.attrs["imagined_size"])


def table_rows(path) -> tuple[int, dict[str, dict]]:
    """(seed, this seed's rows of Table I) stored in a transfer file."""
    content = h5.read_file(path, "daqd.transfer")
    return content.seed, h5.attr_json(content.attrs, "summary")
