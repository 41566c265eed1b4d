"""Simulation speed (``daqd bench sim``) and the random-gait plausibility study.

The ceiling is the evaluation rate if only the ``stepSimulation`` calls of the
very same episodes took time (timed inside them by :class:`HexapodSim`), so
``efficiency_1worker`` is the fraction of wall time the pool spends doing physics.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import Rotation

from daqd.hexapod.controller import N_PARAMS
from daqd.hexapod.evaluator import Evaluator
from daqd.hexapod.sim import SimConfig
from daqd.trajectory import POS, ROTVEC


def _timed(workers: int, params, config) -> dict:
    t0 = time.perf_counter()
    with Evaluator(workers, config) as ev:
        # one episode per worker first: a worker may still be building and
        # settling its world when the pool returns, which is start-up, not speed
        ev.evaluate(params[:workers])
        step0, cpu0 = ev.step_seconds, ev.cpu_seconds
        t1 = time.perf_counter()
        ev.evaluate(params)
        t2 = time.perf_counter()
        return {"wall": t2 - t1, "step": ev.step_seconds - step0, "cpu": ev.cpu_seconds - cpu0, "startup": t1 - t0}


def run(n_episodes: int = 40, seed: int = 0, config: SimConfig = SimConfig()) -> dict:
    params = np.random.default_rng(seed).uniform(size=(n_episodes, N_PARAMS))
    one, two = _timed(1, params, config), _timed(2, params, config)
    evals1, evals2 = n_episodes / one["wall"], n_episodes / two["wall"]
    ceiling = n_episodes / one["step"]
    return {
        "n_episodes": n_episodes,
        "physics_step_s": config.physics_step,
        "solver_iterations": config.solver_iterations,
        "evals_per_s_1worker": evals1,
        "evals_per_s_2workers": evals2,
        "ceiling_evals_per_s_1worker": ceiling,
        "efficiency_1worker": evals1 / ceiling,
        "scaling_2workers": evals2 / evals1,
        # what the scaling would be with a free core per worker: the workers'
        # CPU time per evaluation, 1 vs 2 workers (insensitive to other load)
        "cpu_scaling_2workers": 2 * one["cpu"] / two["cpu"],
        "worker_cpu_s_per_eval_1worker": one["cpu"] / n_episodes,
        "worker_cpu_s_per_eval_2workers": two["cpu"] / n_episodes,
        "startup_s_1worker": one["startup"],
        "startup_s_2workers": two["startup"],
    }


def plausibility(n: int = 1000, seed: int = 0, workers: int = 2, config: SimConfig = SimConfig()) -> dict:
    """How uniform random controllers behave: flips, spread of final poses."""
    params = np.random.default_rng(seed).uniform(size=(n, N_PARAMS))
    with Evaluator(workers, config) as ev:
        states = ev.evaluate(params).states
    rot = Rotation.from_rotvec(states[..., ROTVEC].reshape(-1, 3))
    body_z_up = rot.as_matrix()[:, 2, 2].reshape(n, -1)  # world z of the body z axis
    final = Rotation.from_rotvec(states[:, -1, ROTVEC]).as_matrix()
    yaw = np.arctan2(final[:, 1, 0], final[:, 0, 0])
    xy = states[:, -1, POS][:, :2]
    speed = np.linalg.norm(states[..., 27:30], axis=-1).max(axis=1)
    q = (5, 25, 50, 75, 95)

    def pct(v):
        return {f"p{k}": float(x) for k, x in zip(q, np.percentile(v, q))}

    return {
        "n": n,
        "upright_every_step": int((body_z_up > 0).all(axis=1).sum()),
        "upright_final": int((body_z_up[:, -1] > 0).sum()),
        "tilt_below_45deg_every_step": int((body_z_up > np.cos(np.pi / 4)).all(axis=1).sum()),
        "final_x": pct(xy[:, 0]),
        "final_y": pct(xy[:, 1]),
        "final_yaw": pct(yaw),
        "final_distance": {**pct(np.linalg.norm(xy, axis=1)), "max": float(np.linalg.norm(xy, axis=1).max())},
        "max_base_speed": {**pct(speed), "max": float(speed.max())},
        "min_base_height_rel": float(states[..., POS.start + 2].min()),
    }
