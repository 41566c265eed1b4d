"""Imagination and training speed (``daqd bench imagine``), each against a ceiling
measured in the same run:

- imagined evaluations/s of :func:`imagine` (E=4, [500, 500], B=200, 300 steps)
  vs a bare loop of the same network shapes doing only the three bmm + ReLU per
  step (full 96-wide output; imagine() computes just the 48 mean columns);
- training steps/s of :func:`train_step` (bootstrap gather + NLL + Adam, batch 512
  per member) vs bare forward + backward + Adam on a fixed batch.

On a shared machine other processes steal cores, so every figure is the best of
``repeats`` interleaved timings (the least disturbed one).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from daqd.hexapod.controller import N_PARAMS
from daqd.models.ensemble import IN_DIM, EnsembleConfig, ProbabilisticEnsemble
from daqd.models.imagination import imagine
from daqd.models.training import TrainingConfig, make_optimizer, train_step
from daqd.trajectory import STATE_DIM, T

CONFIG = EnsembleConfig()  # the paper's 4 x [500, 500]
B = 200  # one generation of offspring
TRAIN_BATCH = 512
TRAIN_STEPS = 20
TRAIN_DATA = 50_000


def _rate(fn, work: float) -> float:
    t0 = time.perf_counter()
    fn()
    return work / (time.perf_counter() - t0)


def _bare_rollout(layers, x, buffers):
    with torch.inference_mode():
        for _ in range(T):
            h = x
            for i, ((w, _), buf) in enumerate(zip(layers, buffers)):
                torch.bmm(h, w, out=buf)
                if i < len(layers) - 1:
                    buf.relu_()
                h = buf


def _bare_train(model, optimizer, x, steps):
    for _ in range(steps):
        h = x
        for i, (w, b) in enumerate(model.layers()):
            h = torch.baddbmm(b, h, w)
            if i < len(model.weights) - 1:
                h = torch.relu(h)
        loss = h.square().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()


def _real_evals_per_s(n: int, seed: int) -> float | None:
    try:
        from daqd.hexapod.evaluator import Evaluator
    except ImportError:
        return None
    params = np.random.default_rng(seed).uniform(size=(n, N_PARAMS))
    with Evaluator(workers=2) as ev:
        t0 = time.perf_counter()
        ev.evaluate(params)
        return n / (time.perf_counter() - t0)


def run(threads: int = 2, real_evals_per_s: float | None = None, repeats: int = 5, seed: int = 0,
        real_episodes: int = 20) -> dict:
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        rng = np.random.default_rng(seed)
        model = ProbabilisticEnsemble(CONFIG, seed=seed)
        params = rng.uniform(size=(B, N_PARAMS))
        start = np.zeros(STATE_DIM)
        E = CONFIG.members

        # --- imagination vs bare matmul loop, interleaved ------------------------
        layers = [(w.detach(), b.detach()) for w, b in model.layers()]
        x = torch.randn(E, B, IN_DIM)
        buffers = [torch.empty(E, B, w.shape[2]) for w, _ in layers]
        imagine(model, params[:8], start)  # warm up allocator and kernels
        imagined, ceiling = [], []
        for _ in range(repeats):
            imagined.append(_rate(lambda: imagine(model, params, start), B))
            ceiling.append(_rate(lambda: _bare_rollout(layers, x, buffers), B))
        imagined_rate, ceiling_rate = max(imagined), max(ceiling)

        # --- training step vs bare forward/backward/Adam (its loss is a plain mean
        # square: the NLL's elementwise work counts against our efficiency) ------
        tcfg = TrainingConfig(batch_size=TRAIN_BATCH)
        data_x = torch.randn(TRAIN_DATA, IN_DIM)
        data_y = torch.randn(TRAIN_DATA, STATE_DIM)
        pool = torch.arange(TRAIN_DATA)
        optimizer = make_optimizer(model, tcfg)
        bare_model = ProbabilisticEnsemble(CONFIG, seed=seed + 1)
        bare_opt = make_optimizer(bare_model, tcfg)
        batch = torch.randn(E, TRAIN_BATCH, IN_DIM)

        def real_steps():
            for _ in range(TRAIN_STEPS):
                train_step(model, optimizer, data_x, data_y, pool, TRAIN_BATCH, rng)

        real_steps()
        _bare_train(bare_model, bare_opt, batch, 2)
        train_rates, bare_rates = [], []
        for _ in range(repeats):
            train_rates.append(_rate(real_steps, TRAIN_STEPS))
            bare_rates.append(_rate(lambda: _bare_train(bare_model, bare_opt, batch, TRAIN_STEPS), TRAIN_STEPS))
        train_rate, bare_train_rate = max(train_rates), max(bare_rates)
    finally:
        torch.set_num_threads(before)

    source = "argument"
    if real_evals_per_s is None:
        real_evals_per_s = _real_evals_per_s(real_episodes, seed)
        source = "measured (Evaluator, 2 workers)" if real_evals_per_s is not None else None
    return {
        "threads": threads,
        "members": E,
        "hidden": list(CONFIG.hidden),
        "batch": B,
        "steps": T,
        "repeats": repeats,
        "imagined_evals_per_s": imagined_rate,
        "ceiling_imagined_evals_per_s": ceiling_rate,
        "efficiency": imagined_rate / ceiling_rate,
        "real_evals_per_s": real_evals_per_s,
        "real_evals_source": source,
        "ratio_to_real": None if real_evals_per_s is None else imagined_rate / real_evals_per_s,
        "train_batch_per_member": TRAIN_BATCH,
        "train_steps_per_s": train_rate,
        "ceiling_train_steps_per_s": bare_train_rate,
        "train_efficiency": train_rate / bare_train_rate,
    }
