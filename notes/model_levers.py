"""How accurate can the invariant (heading-frame) model get, and with what? (notes/learner.md,
session 14.) A controlled measurement outside the loop: no selection, no schedule.

Offspring are bred from a run's final archive with the loop's variation (``daqd.model_check.breed``),
simulated once, and split: the model check's own 300 test offspring (the run's seed, so the
numbers compare with ``results/model_check``), and training episodes from other streams.
An ensemble of ``daqd-inv``'s configuration (heading state, holdout of whole episodes, early
stopping, no step cap below 10^5) is fitted on the first N training episodes, once, from fresh
weights, and imagines the test offspring; the row is the median descriptor error in l of
member 0 and of the members' mean.

The lever measured here is the model's time step: ``--k K`` predicts the change over K control
steps from the state and the K actions of that window (18 K inputs), so that a 300-step
episode is 300 / K compounding predictions instead of 300. K = 1 is ``daqd-inv``'s model.

    python notes/model_levers.py simulate RUN.h5 CACHE.npz --train 1000
    python notes/model_levers.py fit CACHE.npz --k 10 --n 250 500 1000 >> levers.csv

The cache is a plain ``.npz`` (no pickle): genotypes, states and actions of every episode.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def simulate(run_path: str, cache: str, n_train: int, n_test: int, workers: int) -> None:
    from daqd import h5
    from daqd.hexapod.evaluator import Evaluator
    from daqd.hexapod.sim import SimConfig
    from daqd.model_check import breed

    run = h5.read_run(run_path)
    test = breed(run, n_test, run.seed)  # the model check's offspring
    train = breed(run, n_train, 10_000 + run.seed)
    genotypes = np.concatenate([test, train])
    with Evaluator(workers=workers, config=SimConfig(**(run.config.get("sim") or {}))) as ev:
        traj = ev.evaluate(genotypes)
    np.savez(cache, genotypes=genotypes, states=traj.states.astype(np.float32),
             actions=traj.actions.astype(np.float32), n_test=n_test,
             l=float(run.config["archive"]["l"]), run=str(run_path))


def fit(cache: str, k: int, sizes: list[int], seed: int, max_steps: int) -> list[dict]:
    from daqd.models.config import EnsembleConfig, TrainingConfig
    from daqd.models.ensemble import ProbabilisticEnsemble
    from daqd.models.frames import coarsen
    from daqd.models.imagination import imagine
    from daqd.models.replay import ReplayBuffer
    from daqd.models.training import make_optimizer, train
    from daqd.tasks import get_task

    data = np.load(cache)
    n_test, l = int(data["n_test"]), float(data["l"])
    model_cfg = EnsembleConfig(state="heading", disagreement="position", step=k)  # checks that k divides 300
    states, actions = coarsen(data["states"], data["actions"], k)
    genotypes = data["genotypes"][:n_test]
    task = get_task("omni")
    real_desc = task.descriptor(states[:n_test])
    start = data["states"][0, 0].astype(np.float64)  # every episode starts from the same settled state
    cfg = TrainingConfig(holdout_split="episode", max_steps=max_steps)
    rows = []
    for n in sizes:
        if n_test + n > len(states):
            raise SystemExit(f"the cache holds {len(states) - n_test} training episodes, asked for {n}")
        model = ProbabilisticEnsemble(model_cfg, seed=seed)
        buffer = ReplayBuffer(capacity=n * states.shape[1], action_dim=actions.shape[-1])
        buffer.add_episodes(None, states[n_test:n_test + n], actions[n_test:n_test + n])
        t0 = time.perf_counter()
        info = train(model, make_optimizer(model, cfg), buffer, cfg, np.random.default_rng(seed))
        seconds = time.perf_counter() - t0
        imagined = imagine(model, genotypes, start).states  # (E, B, T+1, 48), the end exact
        row = {"k": k, "n_train": n, "steps": info["steps"], "epochs": info["epochs"],
               "train_seconds": round(seconds, 1), "holdout_loss": round(info["holdout_loss"], 3)}
        for mode, s in (("member0", imagined[0]), ("mean", imagined.mean(axis=0))):
            err = np.linalg.norm(task.descriptor(s) - real_desc, axis=-1) / l
            row[f"error_{mode}_median_l"] = round(float(np.median(err)), 2)
        pred = imagined[0, :, -1, 3:5] - imagined[0, :, 0, 3:5]
        real = states[:n_test, -1, 3:5] - states[:n_test, 0, 3:5]
        row["slope_member0"] = round(float(np.sum(pred * real) / np.sum(real * real)), 2)
        rows.append(row)
        if len(rows) == 1:
            print(",".join(row))
        print(",".join(str(v) for v in row.values()), flush=True)
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("simulate", help="breed and simulate the test and training offspring")
    s.add_argument("run")
    s.add_argument("cache")
    s.add_argument("--train", type=int, default=1000)
    s.add_argument("--test", type=int, default=300)
    s.add_argument("--workers", type=int, default=1)
    f = sub.add_parser("fit", help="fit one model per training size and print a CSV row each")
    f.add_argument("cache")
    f.add_argument("--k", type=int, default=1)
    f.add_argument("--n", type=int, nargs="+", default=[250, 500, 1000])
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--max-steps", type=int, default=100_000)
    f.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    if args.cmd == "simulate":
        simulate(args.run, args.cache, args.train, args.test, args.workers)
    else:
        import torch

        torch.set_num_threads(args.threads)
        fit(args.cache, args.k, args.n, args.seed, args.max_steps)


if __name__ == "__main__":
    sys.exit(main())
