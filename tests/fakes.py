"""Cheap stand-ins for the simulator and the learned models, for loop tests.

The fake robot walks to a final position that is a smooth function of the
parameters, so archives fill, improve and replace like real ones, in
microseconds instead of seconds.
"""

from __future__ import annotations

import numpy as np

from daqd.trajectory import ACTION_DIM, POS, ROTVEC, STATE_DIM, T, Trajectory


def fake_final(params: np.ndarray) -> np.ndarray:
    p = np.asarray(params, float)
    x = 1.2 * np.sin(3 * p[:, 0] + p[:, 2]) * p[:, 4]
    y = 1.2 * np.cos(2 * p[:, 1] - p[:, 3]) * p[:, 5]
    yaw = np.pi * (2 * p[:, 6] - 1)
    return np.stack([x, y, yaw], axis=1)


def fake_states(params: np.ndarray) -> np.ndarray:
    final = fake_final(params)
    states = np.zeros((len(final), T + 1, STATE_DIM))
    frac = np.linspace(0, 1, T + 1)[None, :, None]
    states[:, :, POS.start : POS.start + 2] = frac * final[:, None, :2]
    states[:, :, ROTVEC.start + 2] = frac[..., 0] * final[:, None, 2]
    # some roll so that the forward descriptor is not constant
    states[:, :, ROTVEC.start] = 0.05 * np.sin(np.arange(T + 1) / 7.0)[None] * (params[:, 7:8] - 0.5)
    return states


class FakeEvaluator:
    """Records every genotype it evaluates, to check what reached 'reality'."""

    def __init__(self):
        self.seen: list[np.ndarray] = []

    def __call__(self, params) -> Trajectory:
        params = np.asarray(params, float)
        self.seen.append(params.copy())
        return Trajectory(fake_states(params), np.zeros((len(params), T, ACTION_DIM)))


class PerfectSurrogate:
    """Predicts exactly what the fake evaluator will return."""

    def __init__(self, task, noise: float = 0.0, seed: int = 0):
        self.task, self.noise = task, noise
        self.rng = np.random.default_rng(seed)
        self.observed = 0
        self.trainings = []

    def predict(self, genotypes):
        d, f = self.task.evaluate(fake_states(genotypes))
        if self.noise:
            d = d + self.noise * self.rng.standard_normal(d.shape)
        return d, f, np.abs(d[:, 0] - 0.5)

    def observe(self, genotypes, trajectory, descriptors, fitness):
        self.observed += len(genotypes)

    def maybe_train(self, iteration, archive):
        if iteration % 3 == 0:
            self.trainings.append(iteration)
            return {"holdout_loss": 1.0 / (1 + iteration)}
        return None

    def state(self):
        return {"rng": self.rng.bit_generator.state, "observed": self.observed, "trainings": list(self.trainings)}

    def load_state(self, state, episodes=None):
        self.rng.bit_generator.state = state["rng"]
        self.observed = state["observed"]
        self.trainings = list(state["trainings"])

    def episode_buffer(self):
        return None

    def episode_actions(self, genotypes, steps):
        return None

    def model_state(self):
        return {"observed": np.int64(self.observed)}

    def model_arrays(self):
        return {"model": self.model_state()}

    def summary(self):
        return {"kind": "perfect", "architecture": {}, "trainings": len(self.trainings)}


class CountingEmitter:
    """A stateful emitter: its mutation strength follows what it was told (the skills
    added so far), so that a run that lost its state on a resume breeds other offspring."""

    def __init__(self):
        self.tells = 0
        self.added = 0
        self.told = []  # (batch size, statuses' sum) of every tell

    def ask(self, archive, n, rng):
        from daqd.qd.emitters import Proposal
        from daqd.qd.variation import emit

        sigma = 0.005 * (1 + self.added % 7)
        return Proposal(emit(archive.genotypes, n, rng, iso_sigma=sigma, line_sigma=0.2), "variation")

    def tell(self, archive, proposal, descriptors, fitness, status):
        assert len(proposal) == len(descriptors) == len(fitness) == len(status)
        self.tells += 1
        self.added += int((status > 0).sum())
        self.told.append((len(status), int(status.sum())))

    def state(self):
        return {"counts": np.array([self.tells, self.added], np.int64)}

    def load_state(self, state):
        self.tells, self.added = (int(v) for v in state["counts"])


def fake_run(algo="qd", budget=1500, seed=0, snapshots=(), cfg=None, surrogate=None, evaluator=None, task="omni",
             archive=None):
    """A discovery run of registry entry ``algo`` on the fake robot, with the
    registry's archive and emitter (a PerfectSurrogate for model-based ones)."""
    import dataclasses

    from daqd.algorithms import get_algorithm, typed_sections
    from daqd.qd.discovery import Discovery, DiscoveryConfig
    from daqd.tasks import get_task

    task = get_task(task)
    cfg = cfg or DiscoveryConfig()
    spec = get_algorithm(algo)
    if spec.model_based and surrogate is None:
        surrogate = PerfectSurrogate(task, noise=0.01, seed=seed)
    typed = typed_sections(algo, task, {"archive": archive or {"l": 0.05}, "grid": {"cells": 20},
                                        "discovery": dataclasses.asdict(cfg)})
    return Discovery(
        task=task, evaluate=evaluator or FakeEvaluator(), archive=spec.make_archive(task, typed),
        emitter=spec.make_emitter(typed, surrogate), cfg=cfg, seed=seed, budget=budget,
        surrogate=surrogate, snapshot_at=snapshots, algo=algo,
    )
