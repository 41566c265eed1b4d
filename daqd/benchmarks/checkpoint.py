"""``daqd bench checkpoint``: the cost of an incremental checkpoint at paper scale.

A synthetic DA-QD run in a temporary directory, as big as the paper's: 5·10^4 real
episodes seen (1.5·10^7 transitions) through a replay ring of 10^6 (the package
default), the [500, 500] x 4 ensemble with its Adam moments, an archive of ~1,000
skills, a model snapshot, a prediction record per evaluation. While it is built, a
checkpoint is taken every 2,500 episodes (as a run checkpointing along the way:
the store then holds every episode once); then 500 new evaluations arrive and one
checkpoint is timed. Episodes are random float32 states with the controller's
actions of random genotypes (derived on load, so not stored).

Reported beside the goals: seconds of that checkpoint, bytes on disk (main file,
episode store: allocated blocks, the store being a sparse file with room for the
budget), the process's peak RSS, the seconds to load the checkpoint and
rebuild the ring, and the old full rewrite for comparison (the whole state, ring
included, serialised into one dataset: its bytes, and its seconds extrapolated from
writing a 10^5-transition slice that way).
"""

from __future__ import annotations

import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

EPISODES = 50_000
NEW_EVALS = 500
CHECKPOINT_EVERY = 2_500  # episodes between checkpoints while the run is built
ARCHIVE_SIZE = 1_000
GOALS = {
    "goal_seconds_per_checkpoint_after_500_evals": 5.0,
    "goal_replay_bytes_on_disk": 4e9,
    "goal_peak_rss_bytes": 12e9,
}
_EPISODE_BYTES = 301 * 48 * 4 + 36 * 8 + 8


def _episodes(rng, n):
    from daqd.hexapod.controller import targets_batch
    from daqd.trajectory import Trajectory

    genotypes = rng.random((n, 36))
    return genotypes, Trajectory(rng.standard_normal((n, 301, 48), dtype=np.float32), targets_batch(genotypes))


def _build_run(rng, budget: int):
    import torch

    from daqd.experiment import DiscoverStage, build_run
    from daqd.models.training import train_step

    typed = DiscoverStage().typed("omni", "daqd")

    def no_simulator(params):
        raise RuntimeError("the benchmark evaluates nothing")

    run = build_run("daqd", "omni", typed, evaluate=no_simulator, start_state=np.zeros(48), seed=0, budget=budget)
    sur = run.surrogate
    # Adam moments for every parameter: one step on a small random batch
    x, y = torch.randn(1024, 66), torch.randn(1024, 48)
    train_step(sur.model, sur.optimizer, x, y, torch.arange(1024), 32, rng)
    while len(run.archive) < ARCHIVE_SIZE:
        _add_random_skills(run, rng, rng.random((200, 36)))
    return run


def _add_random_skills(run, rng, genotypes) -> None:
    """Offer the archive these genotypes with random descriptors, fitness and extras."""
    n = len(genotypes)
    run.archive.add(genotypes, rng.random((n, 2)), rng.uniform(-np.pi, 0, n),
                    extra={"outcome": rng.normal(size=(n, 3)), "disagreement": rng.random((n, 1))})


def _account(run, rng, n: int) -> None:
    """Counters, metrics and prediction records of ``n`` more evaluations."""
    from daqd.qd.discovery import METRIC_COLUMNS

    run.n_evals += n
    for _ in range(max(1, n // 200)):
        run.metrics.append([float(run.iteration), float(run.n_evals)] + [0.5] * (len(METRIC_COLUMNS) - 2))
        run.iteration += 1
    run.predictions.append({"columns": rng.random((n, 6)), "predicted_descriptors": rng.random((n, 2)),
                            "descriptors": rng.random((n, 2))})


def _old_rewrite(run, directory: Path, state_bytes: int) -> dict:
    """The former checkpoint: run.state() with the ring serialised into one dataset and
    rewritten whole (it was a pickle; timed here as the same bytes copied into one buffer,
    so that no daqd file ever holds a pickle, even for a moment)."""
    from daqd import h5

    buffer = run.surrogate.buffer
    ring_bytes = len(buffer) * (buffer._s.shape[1] * 2 + buffer._a.shape[1]) * 4
    total = state_bytes + ring_bytes
    # time the old way on a slice of the ring, extrapolate linearly
    s, a, s1 = (x[:100_000] for x in (buffer._s, buffer._a, buffer._s1))
    t0 = time.perf_counter()
    blob = b"".join(np.ascontiguousarray(x).tobytes() for x in (s, a, s1))
    h5.write_file(directory / "old.h5", "daqd.checkpoint", {"state": np.frombuffer(blob, np.uint8)})
    seconds = time.perf_counter() - t0
    (directory / "old.h5").unlink()
    return {"old_full_rewrite_bytes_estimate": int(total),
            "old_full_rewrite_seconds_estimate": seconds * total / len(blob),
            "old_full_rewrite_peak_extra_bytes_estimate": int(2 * total)}  # state copy + serialised copy


def run(episodes: int = EPISODES, new_evals: int = NEW_EVALS, directory=None, seed: int = 0) -> dict:
    from daqd import checkpoint
    from daqd.checkpoint import Checkpoint

    directory = Path(directory or tempfile.gettempdir())
    need = int(episodes * _EPISODE_BYTES * 1.3) + (2 << 30)
    free = shutil.disk_usage(directory).free
    if free < need:
        raise RuntimeError(f"{directory}: {free / 1e9:.1f} GB free, the benchmark needs {need / 1e9:.1f} GB")
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory(prefix="daqd-bench-checkpoint-", dir=directory) as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        run_ = _build_run(rng, budget=episodes + new_evals)
        sur = run_.surrogate
        config = {"bench": "checkpoint", "episodes": episodes}
        ckpt = Checkpoint(tmp / "run.ckpt.h5", config)
        ckpt.attach(run_)
        model_snapshots = {}
        initial_seconds = []
        for start in range(0, episodes, 500):
            n = min(500, episodes - start)
            g, traj = _episodes(rng, n)
            sur.observe(g, traj)
            _account(run_, rng, n)
            if run_.n_evals >= 5000 and not model_snapshots:
                model_snapshots[run_.n_evals] = sur.model_state()
            if run_.n_evals % CHECKPOINT_EVERY == 0 or run_.n_evals == episodes:
                ckpt.save(run_, model_snapshots)
                initial_seconds.append(ckpt.last_save["seconds"])
        build_seconds = time.perf_counter() - t0

        for n in (200, 200, new_evals - 400) if new_evals > 400 else (new_evals,):
            g, traj = _episodes(rng, n)
            sur.observe(g, traj)
            _add_random_skills(run_, rng, g)
            _account(run_, rng, n)
        ckpt.save(run_, model_snapshots)
        saved = dict(ckpt.last_save)
        main_bytes, store_bytes = saved["main_bytes"], saved["store_bytes"]

        t0 = time.perf_counter()
        loaded = Checkpoint(tmp / "run.ckpt.h5", config).load(sur)
        if loaded is None:
            raise RuntimeError("the benchmark's checkpoint did not load")
        from daqd.models.replay import ReplayBuffer

        ring = ReplayBuffer.from_state({**loaded[0]["surrogate"]["replay"], "episodes": loaded[2]})
        load_seconds = time.perf_counter() - t0
        if len(ring) != len(sur.buffer) or not np.array_equal(ring.arrays()[0][-1000:], sur.buffer.arrays()[0][-1000:]):
            raise RuntimeError("the reloaded replay ring differs")
        del loaded, ring

        old = _old_rewrite(run_, tmp, main_bytes)
        result = {
            "seconds_per_checkpoint_after_500_evals": saved["seconds"],
            "checkpoint_file_bytes": main_bytes + store_bytes,
            "main_file_bytes": main_bytes,
            "replay_bytes_on_disk": store_bytes,
            "replay_file_apparent_bytes": checkpoint.store_path(ckpt.path).stat().st_size,
            "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
            **GOALS,
            "meets_goals": None,
            "episodes_written_by_that_checkpoint": saved["episodes"],
            "episodes_stored": ckpt.rows,
            "actions_stored": ckpt.action_rows,
            "transitions_seen": sur.buffer.transitions_seen,
            "replay_size": len(sur.buffer),
            "replay_capacity": sur.buffer.capacity,
            "archive_size": len(run_.archive),
            "model_parameters": int(sum(p.numel() for p in sur.model.parameters())),
            "seconds_to_load_and_rebuild_ring": load_seconds,
            "seconds_per_checkpoint_while_building_median": float(np.median(initial_seconds)),
            "episodes_per_checkpoint_while_building": CHECKPOINT_EVERY,
            "build_seconds": build_seconds,
            **old,
        }
    result["meets_goals"] = bool(
        result["seconds_per_checkpoint_after_500_evals"] < GOALS["goal_seconds_per_checkpoint_after_500_evals"]
        and result["replay_bytes_on_disk"] < GOALS["goal_replay_bytes_on_disk"]
        and result["peak_rss_bytes"] < GOALS["goal_peak_rss_bytes"])
    return result


if __name__ == "__main__":
    print(json.dumps(run()))
