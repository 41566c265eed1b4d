"""Planning speed (``daqd bench plan``): MCTS seconds per real action at the
paper's settings (4 trees × 5,000 iterations, one core), against the 1 s target.

The cost of a planning call depends on the GP: with untested skills (σ² = σ_f²)
most noisy rollouts crash into a wall within a few steps; with a confident
model they run the full 20 steps. So three numbers are reported: a short
navigation in the default maze with the GP learning a mildly "damaged" robot
(the realistic figure, ``seconds_per_action``), the untested prior, and a
zero-variance model (the slowest case). The numba kernels are compiled (or
loaded from numba's cache) first and timed separately.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from daqd.navigation import mcts
from daqd.navigation.gp import RepertoireGP, outcome_to_prior, relative_outcome
from daqd.navigation.maze import load_maze
from daqd.navigation.mcts import MCTSConfig, Planner
from daqd.navigation.pose import compose

TARGET_S_PER_ACTION = 1.0


def synthetic_repertoire(m: int = 1500, seed: int = 0):
    """(descriptors, outcome) of m skills shaped like an omni repertoire: end
    points spread over a 1 m disc, arriving roughly tangent to a circular arc."""
    rng = np.random.default_rng(seed)
    r = np.sqrt(rng.uniform(0, 1, m))
    a = rng.uniform(-np.pi, np.pi, m)
    x, y = r * np.cos(a), r * np.sin(a)
    yaw = np.angle(np.exp(1j * (2 * np.arctan2(y, x) + rng.normal(0, 0.3, m))))
    outcome = np.stack([x, y, yaw], 1)
    return (outcome[:, :2] + 1.5) / 3.0, outcome


def _navigation_times(planner, maze, desc, outcome, steps: int):
    """Plan-and-move on kinematics: the true skills are the repertoire's turned
    by 0.3 rad and shortened by 20 %, so the GP keeps learning."""
    gp = RepertoireGP(desc, outcome_to_prior(outcome))
    c, s = np.cos(0.3), np.sin(0.3)
    truth = np.stack([0.8 * (c * outcome[:, 0] - s * outcome[:, 1]), 0.8 * (s * outcome[:, 0] + c * outcome[:, 1]), outcome[:, 2]], 1)
    pose, times = maze.start, []
    for step in range(steps):
        t0 = time.perf_counter()
        plan = planner.plan(pose, gp.mean, gp.var, seed=0, step=step)
        times.append(time.perf_counter() - t0)
        new = compose(*pose, *truth[plan.action])
        gp.observe(plan.action, relative_outcome(pose, new))
        pose = new
        if maze.at_goal(*pose[:2]) or maze.collides_point(*pose[:2]):
            break
    return times


def _gp_update_seconds(desc, outcome, n_before: int = 99, repeats: int = 5) -> float:
    rng = np.random.default_rng(1)
    gp = RepertoireGP(desc, outcome_to_prior(outcome))
    for i in rng.integers(0, len(desc), n_before):
        gp.observe(i, outcome_to_prior(outcome[i : i + 1])[0] + rng.normal(0, 0.05, 4))
    times = []
    for _ in range(repeats):
        g = copy.deepcopy(gp)
        i = int(rng.integers(0, len(desc)))
        t0 = time.perf_counter()
        g.observe(i, outcome_to_prior(outcome[i : i + 1])[0])
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run(n_skills: int = 1500, steps: int = 6, seed: int = 0, config: MCTSConfig = MCTSConfig()) -> dict:
    compile_s = mcts.warm_up()
    maze = load_maze("default")
    desc, outcome = synthetic_repertoire(n_skills, seed)
    planner = Planner(maze, config)
    prior = outcome_to_prior(outcome)

    nav = _navigation_times(planner, maze, desc, outcome, steps)
    t0 = time.perf_counter()
    planner.plan(maze.start, prior, np.full(n_skills, 0.5), seed=seed)
    prior_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    planner.plan(maze.start, prior, np.zeros(n_skills), seed=seed)
    certain_s = time.perf_counter() - t0

    per_action = float(np.mean(nav))
    iterations = config.trees * config.iterations
    return {
        "n_skills": n_skills,
        "maze": maze.name,
        "trees": config.trees,
        "iterations_per_tree": config.iterations,
        "seconds_per_action": per_action,
        "seconds_per_action_max": float(np.max(nav)),
        "seconds_per_action_untested_gp": prior_s,
        "seconds_per_action_zero_variance": certain_s,
        "iterations_per_s": iterations / per_action,
        "target_seconds_per_action": TARGET_S_PER_ACTION,
        "within_target": bool(max(per_action, certain_s) <= TARGET_S_PER_ACTION),
        "gp_update_s": _gp_update_seconds(desc, outcome),
        "gp_update_at_observations": 100,
        "compile_s": compile_s,
    }
