"""How well a run's model predicted what the simulator then did.

Reads a run file's prediction records (``/predictions``: one row per real
evaluation of a model-chosen skill; see ``daqd.qd.discovery``) and summarises
them per training call, i.e. per model version: how far the predicted
descriptor was from the real one (in units of the archive's novelty distance
``l``, the scale at which the archive tells skills apart), how far the
predicted fitness was, what fraction entered the real archive, and whether the
model's disagreement ranks its errors (Spearman's rho; DA-QD relies on low
disagreement meaning low error for its few-shot choice).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr


def descriptor_error(predictions: dict) -> np.ndarray:
    """Euclidean distance between predicted and real descriptors, per record."""
    return np.linalg.norm(np.asarray(predictions["predicted_descriptors"]) - np.asarray(predictions["descriptors"]), axis=1)


def _rho(x: np.ndarray, y: np.ndarray) -> float | None:
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None  # undefined: too few records, or a constant (M-QD's disagreement is 0)
    return float(spearmanr(x, y).statistic)


def per_training_call(predictions: dict, l: float | None = None) -> list[dict]:
    """One summary per training call whose model chose skills: records,
    iterations, median descriptor error (and in units of ``l`` when given),
    median absolute fitness error, true-positive rate, and Spearman's rho
    between disagreement and descriptor error."""
    calls = np.asarray(predictions["training_call"], np.int64)
    if len(calls) == 0:
        return []
    err = descriptor_error(predictions)
    fit_err = np.abs(np.asarray(predictions["predicted_fitness"]) - np.asarray(predictions["fitness"]))
    status = np.asarray(predictions["status"])
    dis = np.asarray(predictions["disagreement"], float)
    iterations = np.asarray(predictions["iteration"], np.int64)
    rows = []
    for call in np.unique(calls):
        m = calls == call
        row = {
            "training_call": int(call),
            "records": int(m.sum()),
            "iterations": [int(iterations[m].min()), int(iterations[m].max())],
            "descriptor_error_median": float(np.median(err[m])),
            "fitness_error_median": float(np.median(fit_err[m])),
            "true_positive_rate": float(np.mean(status[m] > 0)),
            "disagreement_error_rho": _rho(dis[m], err[m]),
        }
        if l:
            row["descriptor_error_median_l"] = row["descriptor_error_median"] / float(l)
        rows.append(row)
    return rows
