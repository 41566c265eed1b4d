"""A discovery stage end to end: config -> evaluator (+ surrogate) -> run file.

Adds to the bare loop what a long run needs: a typed stage config, periodic
checkpoints beside the output (a killed run started again with the same
arguments continues from its last checkpoint and ends with the same bytes),
progress, and the run file (and, for DA-QD, the dynamics-model file). A checkpoint
that cannot be written is said in one line and the run goes on; the finished run is
checkpointed before its files are written, and the checkpoint removed only once they
all are, so a failed final write is redone from the finished run.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daqd import h5
from daqd.algorithms import ALGORITHMS, get_algorithm, typed_sections
from daqd.checkpoint import Checkpoint, remove_stale_temporaries
from daqd.config import ConfigError, canonical_json
from daqd.qd.discovery import CURVE_COLUMNS, METRIC_COLUMNS, Discovery, archive_arrays
from daqd.qd.emitters import SOURCES
from daqd.tasks import get_task

log = logging.getLogger(__name__)

#: seconds between progress lines in the log when the progress bar is off
LOG_EVERY_S = 30.0


@dataclass(frozen=True)
class DiscoverStage:
    """Every hyperparameter of one discovery run (the ``--config-json`` mapping):
    section name -> mapping, sections as in ``daqd.algorithms.CONFIG_SECTIONS``."""

    sections: dict = field(default_factory=dict)

    def __post_init__(self):
        from daqd.config import ConfigError

        if not isinstance(self.sections, dict):
            raise ConfigError("the discovery stage config must be a mapping of sections")
        bad = [k for k, v in self.sections.items() if v is not None and not isinstance(v, dict)]
        if bad:
            raise ConfigError(f"config section{'s' if len(bad) > 1 else ''} {bad} must be mappings")

    def typed(self, task_name: str, algo: str) -> dict:
        """Validated dataclasses of the sections ``algo`` reads; the archive's l
        defaults to the task's."""
        return typed_sections(algo, get_task(task_name), self.sections)


def resolved_config(task: str, algo: str, budget: int, seed: int, snapshots, typed: dict) -> dict:
    """The complete configuration recorded in the run file (defaults filled in);
    ``typed`` holds only the sections this algorithm reads, so that a run file
    never records (possibly stale) defaults of a model it did not use."""
    return {
        "task": task,
        "algo": algo,
        "budget": int(budget),
        "seed": int(seed),
        "snapshots": sorted(int(s) for s in snapshots),
        **{k: dataclasses.asdict(v) for k, v in typed.items()},
    }


def checkpoint_path(out: Path) -> Path:
    """The main checkpoint file of run file ``out`` (its episode store: ``daqd.checkpoint.store_path``)."""
    out = Path(out)
    return out.with_name(out.stem + ".ckpt.h5")


def build_run(algo: str, task_name: str, typed: dict, *, evaluate, start_state, seed: int, budget: int,
              snapshot_at=(), snapshot_models: bool = False) -> Discovery:
    """The loop of algorithm ``algo`` with the parts its registry entry names."""
    spec = get_algorithm(algo)
    task = get_task(task_name)
    surrogate = spec.make_surrogate(task, typed, start_state, seed) if spec.model_based else None
    return Discovery(
        task=task, evaluate=evaluate, archive=spec.make_archive(task, typed),
        emitter=spec.make_emitter(typed, surrogate), cfg=typed["discovery"], seed=seed, budget=budget,
        surrogate=surrogate, snapshot_at=tuple(snapshot_at), snapshot_models=snapshot_models, algo=algo,
    )


def _save_checkpoint(ckpt, run: Discovery) -> bool:
    """Checkpoint ``run``; False, said in one line, when a file cannot be written (a
    full disk): the run goes on in memory, the previous checkpoint stays as it was (a
    save commits nothing until its main file is in place) and the next save retries."""
    try:
        ckpt.save(run, run.model_snapshots)
    except OSError as e:
        log.warning("no checkpoint at %d evaluations: %s: %s; the run goes on, %s", run.n_evals,
                    e.filename or ckpt.path, e.strerror or e,
                    "the previous checkpoint stays" if ckpt.path.exists() else "without one")
        return False
    info = ckpt.last_save
    log.debug("checkpoint at %d evaluations: %.2f s, %d new episodes, %d + %d bytes", run.n_evals,
              info["seconds"], info["episodes"], info["main_bytes"], info["store_bytes"])
    return True


def _load_checkpoint(ckpt, run: Discovery) -> None:
    """Resume ``run`` (and the model snapshots it took) from ``ckpt`` if it holds a
    checkpoint of these arguments and this code (else remove what is there). Then
    the run's replay buffer journals its episodes for the next checkpoints."""
    if ckpt.restore(run):
        log.info("resumed from %s at %d evaluations", ckpt.path, run.n_evals)
    else:
        ckpt.discard()
    ckpt.attach(run)


def discover(
    task: str,
    algo: str,
    budget: int,
    seed: int,
    out,
    *,
    stage: DiscoverStage = DiscoverStage(),
    snapshots=(),
    workers: int = 1,
    model_out=None,
    progress: bool = True,
    checkpoint_every_s: float = 60.0,
    budget_from: dict | None = None,
) -> Path:
    """``daqd discover``: run one discovery stage to its end and write its files.

    A checkpoint beside ``out`` is kept while the run goes: the same call after a
    kill resumes from it and writes the same bytes; it is removed once every output
    is in place.

    Args:
        task: A task name (``daqd.tasks``).
        algo: An algorithm name (``daqd.algorithms.ALGORITHMS``).
        budget: Real evaluations.
        seed: The run's seed.
        out: The run file (``daqd.run``).
        stage: The config sections (validated for ``algo`` here).
        snapshots: Evaluation counts at which to keep the archive (and the model).
        workers: Simulator processes.
        model_out: The model file (a DA-QD's dynamics model, M-QD's direct model); only
            for a model-based algorithm.
        progress: Show a progress bar (else a log line every ``LOG_EVERY_S``).
        checkpoint_every_s: Seconds between checkpoints.
        budget_from: The transfer the budget came from
            (``daqd.stage_config.budget_source``), recorded as the run file's
            ``budget_from`` attribute.

    Returns:
        ``out``.

    Raises:
        ConfigError: ``model_out`` for an algorithm that trains no model, or an
            invalid config section.
        ValueError: ``task`` or ``algo`` names none.
        OSError: An output cannot be written (a failed checkpoint only logs a warning).
    """
    from daqd.hexapod.evaluator import Evaluator

    spec = get_algorithm(algo)
    if model_out is not None and not spec.model_based:
        writers = [a.name for a in ALGORITHMS.values() if a.model_based]
        raise ConfigError(f"--model-out is only meaningful for a model-based --algo ({', '.join(writers)}): "
                          f"{algo} trains no model")
    out = Path(out)
    typed = stage.typed(task, algo)
    config = resolved_config(task, algo, budget, seed, snapshots, typed)
    key = canonical_json(config)
    ckpt = Checkpoint(checkpoint_path(out), config, key, algo=algo)
    # temporaries of a run killed while writing a file (not of a run still going)
    remove_stale_temporaries([out, ckpt.path, ckpt.store_path, model_out])

    with Evaluator(workers=workers, config=typed["sim"]) as evaluator:
        run = build_run(algo, task, typed, evaluate=evaluator.evaluate, start_state=evaluator.start_state,
                        seed=seed, budget=budget, snapshot_at=config["snapshots"],
                        snapshot_models=model_out is not None)
        surrogate = run.surrogate
        run_to_end(run, ckpt, checkpoint_every_s=checkpoint_every_s, progress=progress, desc=algo,
                   postfix=lambda row: _postfix(row, algo))

    write_run(out, run, config, budget_from=budget_from)
    if model_out is not None:
        write_model(model_out, surrogate, config, seed, run.model_snapshots)
    # only now: until every output is in place the checkpoint is the run's result
    ckpt.discard()
    return out


def run_to_end(run: Discovery, ckpt: Checkpoint, *, checkpoint_every_s: float, progress: bool, desc: str,
               unit: str = "eval", what: str = "evaluations", postfix=None) -> Discovery:
    """Step ``run`` (built by :func:`build_run`) to its end, resumed from ``ckpt`` if
    that holds a checkpoint of these arguments and this code: checkpointed every
    ``checkpoint_every_s`` seconds and once more when finished. The checkpoint is
    left in place: the caller discards it once its outputs are written."""
    postfix = postfix or (lambda row: {"size": row["size"]})
    _load_checkpoint(ckpt, run)
    bar = _progress(progress, run.budget, run.n_evals, desc, unit)
    last_ckpt = last_log = time.monotonic()
    unsaved = False  # steps since the checkpoint the run was saved to or resumed from
    while not run.finished:
        before = run.n_evals
        row = run.step()
        unsaved = True
        bar.update(run.n_evals - before)
        bar.set_postfix(postfix(row), refresh=False)
        if not progress and (time.monotonic() - last_log > LOG_EVERY_S or run.finished):
            # without a bar (Snakemake logs), a line now and then shows the run is alive
            log.info("%d/%d %s: %s", run.n_evals, run.budget, what, postfix(row))
            last_log = time.monotonic()
        if time.monotonic() - last_ckpt > checkpoint_every_s and not run.finished:
            unsaved = not _save_checkpoint(ckpt, run)
            last_ckpt = time.monotonic()
    bar.close()
    if unsaved:
        # the finished run, so that a final write that fails (a full disk) is redone
        # from here, not from up to checkpoint_every_s of compute earlier
        _save_checkpoint(ckpt, run)
    return run


def _progress(enabled: bool, total: int, initial: int, desc: str, unit: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit=unit, desc=desc, disable=not enabled, dynamic_ncols=True)


def _postfix(row: dict, algo: str) -> dict:
    post = {"size": row["size"], "qd": f"{row['qd_score']:.1f}"}
    if get_algorithm(algo).model_based:
        post.update(imagined=row["n_model_evals"], img_size=row["imagined_size"])
        if np.isfinite(row["holdout_loss"]):
            post["holdout"] = f"{row['holdout_loss']:.3g}"
    return post


def write_run(out: Path, run: Discovery, config: dict, budget_from: dict | None = None) -> Path:
    arrays = {
        "archive": archive_arrays(run.archive),
        "snapshots": {f"eval_{k}": v for k, v in sorted(run.snapshots.items())},
        "metrics": run.metrics_table(),
        "curve": run.curve_table(),
    }
    if run.surrogate is not None:
        arrays["predictions"] = run.predictions_table()
        arrays["trainings"] = run.trainings_table()
    attrs = {
        "task": run.task.name,
        "algo": run.algo,
        "budget": run.budget,
        "n_evals": run.n_evals,
        "n_model_evals": run.n_model_evals,
        "iterations": run.iteration,
        "snapshot_evals": sorted(run.snapshots),
        "metric_columns": list(METRIC_COLUMNS),
        "curve_columns": list(CURVE_COLUMNS),
        "sources": list(SOURCES),
    }
    if budget_from is not None:  # discover --budget-from: the transfer it is paired with in Table I
        attrs["budget_from"] = budget_from
    return h5.write_file(out, "daqd.run", arrays, attrs=attrs, config=config, seed=run.seed)


def write_model(path, surrogate, config: dict, seed: int, snapshots: dict | None = None) -> Path:
    """The model file (the surrogate's ``MODEL_FORMAT``: ``daqd.dynamics_model`` or
    ``daqd.direct_model``): weights, normaliser, architecture, the start state (a
    dynamics model's), training history, and the model as it stood at each snapshot count."""
    summary = surrogate.summary()
    arrays = surrogate.model_arrays()
    if snapshots:
        arrays["snapshots"] = {f"eval_{k}": v for k, v in sorted(snapshots.items())}
    attrs = {
        "architecture": summary["architecture"],
        # a direct model learns from archive members, not transitions
        "transitions_seen": int(summary.get("transitions_seen", 0)),
        "trainings": int(summary["trainings"]),
        "task": config["task"],
    }
    return h5.write_file(path, surrogate.MODEL_FORMAT, arrays, attrs=attrs, config=config, seed=seed)
