"""``daqd inspect``: what a daqd HDF5 file holds, as a dict or as text."""

from __future__ import annotations

import json

import numpy as np

from daqd import h5


def _archive_summary(archive: dict, task_name: str) -> dict:
    from daqd.qd.metrics import repertoire_stats
    from daqd.tasks import get_task

    stats = repertoire_stats(get_task(task_name), archive)
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in stats.items()}


def _finite(value):
    """NaN/inf -> None, recursively, so that --json prints strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _history(loss) -> dict:
    loss = np.asarray(loss, float)
    if loss.size == 0:
        return {"epochs": 0}
    return {"epochs": int(loss.size), "first": float(loss[0]), "last": float(loss[-1]), "best": float(loss.min())}


def _run(c: h5.H5Contents) -> dict:
    a, task = c.attrs, c.attrs["task"]
    metrics = c.data.get("metrics", {})
    info = {
        "task": task,
        "algo": a["algo"],
        "budget": int(a["budget"]),
        "n_evals": int(a["n_evals"]),
        "n_model_evals": int(a["n_model_evals"]),
        "iterations": int(a["iterations"]),
        "archive": _archive_summary(c.data["archive"], task),
        "snapshots": {
            k: _archive_summary(v, task) for k, v in sorted(c.data.get("snapshots", {}).items(), key=lambda kv: int(kv[0].split("_")[1]))
        },
    }
    if metrics:
        last = {k: float(v[-1]) for k, v in metrics.items() if len(v)}
        info["metrics"] = {"rows": int(len(next(iter(metrics.values())))), "columns": sorted(metrics), "last": last}
        from daqd.algorithms import ALGORITHMS

        if a["algo"] in ALGORITHMS and ALGORITHMS[a["algo"]].model_based:
            info["metrics"]["true_pos_total"] = int(np.sum(metrics["true_pos"]))
            info["metrics"]["false_pos_total"] = int(np.sum(metrics["false_pos"]))
    curve = c.data.get("curve", {})
    if curve:
        info["curve"] = {"rows": int(len(curve["n_evals"])), "columns": sorted(curve)}
    if "predictions" in c.data:
        from daqd.accuracy import per_training_call

        l = (c.config.get("archive") or {}).get("l")
        info["predictions"] = per_training_call(c.data["predictions"], l)
    return info


def _model(c: h5.H5Contents) -> dict:
    return {
        "architecture": h5.attr_json(c.attrs, "architecture", {}),
        "transitions_seen": int(c.attrs.get("transitions_seen", 0)),
        "trainings": int(c.attrs.get("trainings", 0)),
        "holdout_loss": _history(c.data.get("training_history", {}).get("holdout_loss", [])),
        "snapshots": sorted(c.data.get("snapshots", {})),
    }


def describe(path) -> dict:
    c = h5.read_file(path)
    info = {
        "file": str(path),
        "format": c.format,
        "format_version": c.attrs["format_version"],
        "daqd_version": c.attrs["daqd_version"],
        "seed": c.seed,
        "config": c.config,
    }
    if c.format == "daqd.run":
        info.update(_run(c))
    elif c.format in h5.MODEL_FORMATS:
        info.update(_model(c))
    else:
        summary = h5.attr_json(c.attrs, "summary")
        if summary is not None:
            info["summary"] = summary
        info["groups"] = sorted(c.data)
    return _finite(info)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


def render(info: dict) -> str:
    lines = [f"{info['file']}: {info['format']} v{info['format_version']} (daqd {info['daqd_version']}), seed {info['seed']}"]
    skip = {"file", "format", "format_version", "daqd_version", "seed", "config"}
    for key, value in info.items():
        if key in skip:
            continue
        if key == "predictions":
            lines.append("predictions (per training call: records, iterations, median descriptor error in l, "
                         "median |fitness error|, true-positive rate, Spearman rho(disagreement, error)):")
            for c in value:
                lines.append(
                    f"  call {c['training_call']}: {c['records']} records, iterations {c['iterations'][0]}-"
                    f"{c['iterations'][1]}, error {_fmt(c.get('descriptor_error_median_l'))} l, "
                    f"fitness {_fmt(c['fitness_error_median'])}, TP {_fmt(c['true_positive_rate'])}, "
                    f"rho {_fmt(c['disagreement_error_rho'])}")
            continue
        if isinstance(value, dict):
            lines.append(f"{key}:")
            for k, v in value.items():
                lines.append(f"  {k}: {json.dumps(v, default=float) if isinstance(v, (dict, list)) else _fmt(v)}")
        else:
            lines.append(f"{key}: {_fmt(value)}")
    lines.append("config: " + json.dumps(info["config"], sort_keys=True))
    return "\n".join(lines)
