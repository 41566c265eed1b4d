"""A discovery stage end to end: config -> evaluator (+ surrogate) -> run file.

Adds to the bare loop what a long run needs: a typed stage config, periodic
checkpoints beside the output (a killed run started again with the same
arguments continues from its last checkpoint and ends with the same bytes),
progress, and the run file (and, for DA-QD, the dynamics-model file).
"""

from __future__ import annotations

import dataclasses
import logging
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daqd import h5
from daqd.config import canonical_json, from_dict
from daqd.hexapod.sim import SimConfig
from daqd.models.config import DirectConfig, EnsembleConfig, TrainingConfig
from daqd.qd.archive import ArchiveConfig
from daqd.qd.discovery import ALGORITHMS, METRIC_COLUMNS, Discovery, DiscoveryConfig, archive_arrays
from daqd.tasks import get_task

log = logging.getLogger(__name__)

#: seconds between progress lines in the log when the progress bar is off
LOG_EVERY_S = 30.0


@dataclass(frozen=True)
class DiscoverStage:
    """Every hyperparameter of one discovery run (the ``--config-json`` subtree)."""

    sim: dict = field(default_factory=dict)
    archive: dict = field(default_factory=dict)
    discovery: dict = field(default_factory=dict)
    ensemble: dict = field(default_factory=dict)
    training: dict = field(default_factory=dict)
    direct: dict = field(default_factory=dict)

    def typed(self, task_name: str) -> dict:
        """Validated dataclasses; archive defaults depend on the task (l)."""
        task = get_task(task_name)
        return {
            "sim": from_dict(SimConfig, self.sim, "sim"),
            "archive": from_dict(ArchiveConfig, {"l": task.archive_l, **self.archive}, "archive"),
            "discovery": from_dict(DiscoveryConfig, self.discovery, "discovery"),
            "ensemble": from_dict(EnsembleConfig, self.ensemble, "ensemble"),
            "training": from_dict(TrainingConfig, self.training, "training"),
            "direct": from_dict(DirectConfig, self.direct, "direct"),
        }


MODEL_SECTIONS = {"daqd": ("ensemble", "training"), "mqd": ("direct",)}


def resolved_config(task: str, algo: str, budget: int, seed: int, snapshots, typed: dict) -> dict:
    """The complete configuration recorded in the run file (defaults filled in);
    ``typed`` is :meth:`DiscoverStage.typed`."""
    # only the sections this algorithm reads, so that a run file never records
    # (possibly stale) defaults of a model it did not use
    used = {"sim", "archive", "discovery"} | set(MODEL_SECTIONS.get(algo, ()))
    return {
        "task": task,
        "algo": algo,
        "budget": int(budget),
        "seed": int(seed),
        "snapshots": sorted(int(s) for s in snapshots),
        **{k: dataclasses.asdict(v) for k, v in typed.items() if k in used},
    }


def checkpoint_path(out: Path) -> Path:
    return out.with_name(out.stem + ".ckpt.h5")


def build_surrogate(algo: str, task, typed: dict, start_state: np.ndarray, seed: int):
    if algo == "daqd":
        from daqd.models.surrogates import DynamicsSurrogate

        return DynamicsSurrogate(
            task, start_state, typed["ensemble"], typed["training"],
            aggregate=typed["discovery"].aggregate, seed=seed,
        )
    if algo == "mqd":
        from daqd.models.surrogates import DirectSurrogate

        return DirectSurrogate(task, typed["direct"], seed=seed)
    return None


def _save_checkpoint(path: Path, run: Discovery, key: str):
    blob = pickle.dumps(run.state(), protocol=pickle.HIGHEST_PROTOCOL)
    h5.write_file(path, "daqd.checkpoint", {"state": np.frombuffer(blob, np.uint8)}, attrs={"key": key})


def _load_checkpoint(path: Path, key: str) -> dict | None:
    if not path.exists():
        return None
    try:
        content = h5.read_file(path, "daqd.checkpoint")
    except (h5.FormatError, OSError) as e:
        log.warning("ignoring unreadable checkpoint %s: %s", path, e)
        return None
    if content.attrs.get("key") != key:
        log.warning("checkpoint %s belongs to other arguments; starting afresh", path)
        return None
    return pickle.loads(content.data["state"].tobytes())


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
) -> Path:
    """Run one discovery stage and write ``out`` (and ``model_out`` for DA-QD)."""
    from daqd.hexapod.evaluator import Evaluator

    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {list(ALGORITHMS)}")
    if model_out is not None and algo != "daqd":
        raise ValueError("--model-out is only meaningful for --algo daqd (the dynamics model)")
    out = Path(out)
    typed = stage.typed(task)
    config = resolved_config(task, algo, budget, seed, snapshots, typed)
    key = canonical_json(config)
    ckpt = checkpoint_path(out)
    task_obj = get_task(task)

    with Evaluator(workers=workers, config=typed["sim"]) as evaluator:
        surrogate = build_surrogate(algo, task_obj, typed, evaluator.start_state, seed)
        run = Discovery(
            task=task_obj, algo=algo, evaluate=evaluator.evaluate, archive_cfg=typed["archive"],
            cfg=typed["discovery"], seed=seed, budget=budget, surrogate=surrogate,
            snapshot_at=tuple(config["snapshots"]),
        )
        state = _load_checkpoint(ckpt, key)
        if state is not None:
            run.load_state(state)
            log.info("resumed %s from %s at %d evaluations", out, ckpt, run.n_evals)
        model_snapshots = {}
        bar = _progress(progress, budget, run.n_evals, algo)
        last_ckpt = last_log = time.monotonic()
        while not run.finished:
            before = run.n_evals
            row = run.step()
            if model_out is not None and run.n_evals in run.snapshot_at and run.n_evals != before:
                model_snapshots[run.n_evals] = surrogate.model.state()
            bar.update(run.n_evals - before)
            bar.set_postfix(_postfix(row, algo), refresh=False)
            if not progress and (time.monotonic() - last_log > LOG_EVERY_S or run.finished):
                # without a bar (Snakemake logs), a line now and then shows the run is alive
                log.info("%d/%d evaluations: %s", run.n_evals, budget, _postfix(row, algo))
                last_log = time.monotonic()
            if time.monotonic() - last_ckpt > checkpoint_every_s and not run.finished:
                _save_checkpoint(ckpt, run, key)
                last_ckpt = time.monotonic()
        bar.close()

    write_run(out, run, config)
    if model_out is not None:
        write_model(model_out, surrogate, config, seed, model_snapshots)
    if ckpt.exists():
        ckpt.unlink()
    return out


def _progress(enabled: bool, total: int, initial: int, algo: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="eval", desc=algo, disable=not enabled, dynamic_ncols=True)


def _postfix(row: dict, algo: str) -> dict:
    post = {"size": row["size"], "qd": f"{row['qd_score']:.1f}"}
    if algo in ("mqd", "daqd"):
        post.update(imagined=row["n_model_evals"], img_size=row["imagined_size"])
        if np.isfinite(row["holdout_loss"]):
            post["holdout"] = f"{row['holdout_loss']:.3g}"
    return post


def write_run(out: Path, run: Discovery, config: dict) -> Path:
    arrays = {
        "archive": archive_arrays(run.archive),
        "snapshots": {f"eval_{k}": v for k, v in sorted(run.snapshots.items())},
        "metrics": run.metrics_table(),
    }
    attrs = {
        "task": run.task.name,
        "algo": run.algo,
        "budget": run.budget,
        "n_evals": run.n_evals,
        "n_model_evals": run.n_model_evals,
        "iterations": run.iteration,
        "snapshot_evals": sorted(run.snapshots),
        "metric_columns": list(METRIC_COLUMNS),
    }
    return h5.write_file(out, "daqd.run", arrays, attrs=attrs, config=config, seed=run.seed)


def write_model(path, surrogate, config: dict, seed: int, snapshots: dict | None = None) -> Path:
    """The dynamics-model file: weights, normaliser, architecture, start state,
    training history, and the model as it stood at each snapshot count."""
    summary = surrogate.summary()
    arrays = {
        "model": surrogate.model.state(),
        "start_state": np.asarray(surrogate.start_state, np.float64),
        "training_history": surrogate.log.state(),
    }
    if snapshots:
        arrays["snapshots"] = {f"eval_{k}": v for k, v in sorted(snapshots.items())}
    attrs = {
        "architecture": summary["architecture"],
        "transitions_seen": int(summary["transitions_seen"]),
        "trainings": int(summary["trainings"]),
        "task": config["task"],
    }
    return h5.write_file(path, "daqd.dynamics_model", arrays, attrs=attrs, config=config, seed=seed)
