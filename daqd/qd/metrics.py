"""Per-iteration statistics of a repertoire."""

from __future__ import annotations

import numpy as np

from daqd.tasks import Task

#: grid used for coverage, comparable with grid-based QD libraries (100 x 100
#: cells over the omni descriptor's unit square)
COVERAGE_CELLS = 100


def coverage(descriptors: np.ndarray, cells: int = COVERAGE_CELLS) -> float:
    """Fraction of a cells x cells grid over [0, 1]^2 holding at least one skill.

    Defined for 2-D descriptors only (the omni task); NaN otherwise.
    """
    d = np.asarray(descriptors)
    if d.ndim != 2 or d.shape[1] != 2:
        return float("nan")
    inside = np.all((d >= 0) & (d < 1), axis=1)
    idx = np.floor(d[inside] * cells).astype(np.int64)
    return len(np.unique(idx[:, 0] * cells + idx[:, 1])) / cells**2


def repertoire_stats(task: Task, archive) -> dict[str, float]:
    """Size, QD-score, max/mean fitness and coverage of an archive (anything with
    ``descriptors`` and ``fitness``: an ``Archive``, or a run file's ``RunData``)."""
    descriptors = archive["descriptors"] if isinstance(archive, dict) else archive.descriptors
    f = np.asarray(archive["fitness"] if isinstance(archive, dict) else archive.fitness, float)
    return {
        "size": int(len(f)),
        "qd_score": task.qd_score(f),
        "max_fitness": float(f.max()) if len(f) else float("nan"),
        "mean_fitness": float(f.mean()) if len(f) else float("nan"),
        "coverage": coverage(descriptors),
    }
