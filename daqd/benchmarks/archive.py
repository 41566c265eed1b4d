"""``daqd bench archive``: insertion speed of the unstructured archive and its
share of a QD iteration.

A 5,000-entry omni-sized archive is built at the paper's l = 0.015. Random
sequential addition saturates near 3,100 entries in the unit square at that l
(disks of diameter l jam at ~55 % packing), and real omni descriptors cover
less than that (final positions within ~1 m of the start), so the archive is
built over [0, 1.5]^2: a mature archive's local density, over a larger area.
The rule's work per candidate depends on the local density and the number of
members, not on where the occupied area lies.

Timed batches are what a QD iteration inserts: 200 offspring, half landing
near a parent (offspring of iso+line are close to their parents in
descriptor space), half anywhere, each batch into a fresh copy so every batch
sees the same 5,000 entries.
"""

from __future__ import annotations

import json
import time

import numpy as np

from daqd.qd.archive import ArchiveConfig, UnstructuredArchive
from daqd.qd.variation import emit, random_genotypes

GENOTYPE_DIM = 36
EXTENT = 1.5
TARGET_SHARE = 0.05


def _build(rng, cfg: ArchiveConfig, size: int) -> UnstructuredArchive:
    archive = UnstructuredArchive.from_config(cfg, 2, GENOTYPE_DIM, extra={"disagreement": 1})
    while len(archive) < size:
        # each candidate adds at most one entry: never overshoots
        n = size - len(archive)
        archive.add(random_genotypes(n, GENOTYPE_DIM, rng), rng.uniform(0, EXTENT, (n, 2)),
                    rng.uniform(-np.pi, 0, n))
    return archive


def _offspring_descriptors(rng, archive: UnstructuredArchive, n: int, l: float) -> np.ndarray:
    near = archive.descriptors[rng.integers(len(archive), size=n // 2)] + rng.normal(0, 2 * l, (n // 2, 2))
    return np.concatenate([near, rng.uniform(0, EXTENT, (n - n // 2, 2))])


def _sim_evals_per_s(evals_per_s, sim_evals: int, workers: int, rng) -> tuple[float | None, str]:
    if evals_per_s is not None:
        return float(evals_per_s), "argument"
    try:  # another layer; the archive figures stand without it
        from daqd.hexapod.evaluator import Evaluator

        params = random_genotypes(sim_evals, GENOTYPE_DIM, rng)
        with Evaluator(workers=workers) as evaluator:
            t0 = time.perf_counter()
            evaluator.evaluate(params)
            return sim_evals / (time.perf_counter() - t0), f"measured: {sim_evals} episodes on {workers} workers"
    except Exception as e:  # noqa: BLE001 - report, do not fail the benchmark
        return None, f"unavailable: {type(e).__name__}: {e}"


def run(seed: int = 0, evals_per_s: float | None = None, size: int = 5000, batch_size: int = 200,
        repeats: int = 50, sim_evals: int = 40, workers: int = 2) -> dict:
    rng = np.random.default_rng(seed)
    cfg = ArchiveConfig()

    t0 = time.perf_counter()
    UnstructuredArchive.from_config(cfg, 2, 1).add([[0.0]], [[0.0, 0.0]], [0.0])
    first_call_s = time.perf_counter() - t0  # numba compile, or loading its cache

    t0 = time.perf_counter()
    base = _build(rng, cfg, size)
    build_s = time.perf_counter() - t0

    times, copies, statuses = [], [], []
    for _ in range(repeats):
        desc = _offspring_descriptors(rng, base, batch_size, cfg.l)
        geno = emit(base.genotypes, batch_size, rng)
        fit = rng.uniform(-np.pi, 0, batch_size)
        t0 = time.perf_counter()
        archive = base.copy()
        t1 = time.perf_counter()
        statuses.append(archive.add(geno, desc, fit, extra={"disagreement": np.zeros(batch_size)}))
        times.append(time.perf_counter() - t1)
        copies.append(t1 - t0)
    batch_s = float(np.mean(times))
    counts = (np.bincount(np.concatenate(statuses), minlength=3) / (repeats * batch_size)).tolist()

    t0 = time.perf_counter()
    for _ in range(repeats):
        emit(base.genotypes, batch_size, rng)
    variation_s = (time.perf_counter() - t0) / repeats

    sim_rate, sim_source = _sim_evals_per_s(evals_per_s, sim_evals, workers, rng)
    result = {
        "archive_size": len(base),
        "descriptor_extent": EXTENT,
        "l": cfg.l, "eps": cfg.eps, "k": cfg.k,
        "batch_size": batch_size,
        "batch_ms": 1e3 * batch_s,
        "batch_ms_median": 1e3 * float(np.median(times)),
        "batch_ms_p95": 1e3 * float(np.percentile(times, 95)),
        "candidates_per_s": batch_size / batch_s,
        "status_fractions": {"rejected": counts[0], "added": counts[1], "replaced": counts[2]},
        "copy_ms": 1e3 * float(np.mean(copies)),
        "build_s": build_s,
        "first_call_s": first_call_s,
        "variation_ms": 1e3 * variation_s,
        "sim_evals_per_s": sim_rate,
        "sim_source": sim_source,
        "qd_iteration_ms": None,
        "archive_share_of_qd_iteration": None,
        "target_share": TARGET_SHARE,
    }
    if sim_rate:
        iteration_s = batch_size / sim_rate + variation_s + batch_s
        result["qd_iteration_ms"] = 1e3 * iteration_s
        result["archive_share_of_qd_iteration"] = batch_s / iteration_s
    return result


if __name__ == "__main__":
    print(json.dumps(run()))
