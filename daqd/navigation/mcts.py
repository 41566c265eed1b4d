"""RTE's planner (docs/rte.md §2): UCT over repertoire skills with simple
progressive widening on actions and double progressive widening on sampled
outcomes, a fresh tree per real action, K root-parallel trees.

The model is the tabulated GP posterior: skill i moves the robot by
(mean[i] + std[i]·ε) in its own frame. The tree is numba code over
preallocated node arrays (each iteration adds at most one action node and one
state node), so 4 × 5,000 iterations take well under a second.

Semantics, following RTE's ``mcts`` library and ``rte_hexa.cpp``:

* descent while the state is non-terminal and visited; at a state visited N
  times with C child actions a new action is proposed when C = 0 or N^a > C
  (the A*-waypoint heuristic; a proposal equal to an existing child selects
  that child), else UCT: Q/n + 2c·sqrt(ln(N+1)/n);
* at an action visited n times with C outcomes a new outcome is sampled when
  n = 0 or n^b > C, merged into an existing child within 0.25 m and 0.3 rad,
  else an existing child is picked with probability ∝ its visits;
* reward r(s, a, s'): −1000 when s' leaves the map, collides or the move from s
  to s' sweeps through an obstacle, +100 when s' is within 0.25 m of the goal,
  0 otherwise; terminal at the goal, off the map or on an end-point collision
  (a swept-only collision is penalised but not terminal, as in RTE);
* the new leaf is valued by a rollout of ≤ 20 uniform random skills with noisy
  transitions, backed up as value ← r + γ·value (Q(s, a) = r + γV(s'));
* the final action is the root child with the best mean value with the K trees'
  sums and visits merged per skill (RTE with k = 0: no exploration bonus).

Random numbers: tree k of the planning call at step t of a trial of seed S draws from
its own MT19937 (:mod:`daqd.navigation.mt`), seeded with the k-th 32-bit integer of
stream "planner" of S keyed by t (:func:`daqd.rng.seeds32`).

Departures: outcome noise uses std = sqrt(var) (``noise="std"``, correct and
what RTE's mobile-robot code does; RTE's hexapod code passed the variance as the
standard deviation, available as ``noise="var"``); ties of the best mean value
(common far from the goal, where every safe child is worth 0) go to the most
visited child rather than the first in RTE's child order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numba import njit

from daqd.config import check_bounds, param
from daqd.navigation import mt
from daqd.navigation.maze import Maze, heuristic_target, out_of_bounds, segment_hits_grid
from daqd.navigation.pose import compose
from daqd.navigation.pose import wrap as _wrap
from daqd.rng import seeds32


@dataclass(frozen=True)
class MCTSConfig:
    """RTE's planner: UCT with progressive widening over the repertoire's skills."""

    iterations: int = param(5000, ge=2, doc="iterations per tree (RTE README: 5000)")
    trees: int = param(4, ge=1, doc="root-parallel trees, merged at the root (RTE: 4)")
    c: float = param(150.0, ge=0, doc="UCT exploration constant (RTE README: 150, matching the +100/-1000 rewards)")
    action_widening: float = param(0.5, gt=0, lt=1, doc="simple progressive widening exponent on actions")
    outcome_widening: float = param(0.6, gt=0, lt=1, doc="double progressive widening exponent on outcomes")
    gamma: float = param(0.9, gt=0, le=1, doc="discount of the backed-up value (value <- r + gamma * value)")
    rollout_depth: int = param(20, ge=0, doc="random skills of the rollout that values a new leaf")
    heuristic_samples: int = param(100, ge=1, doc="random skills the action heuristic scores against the A* waypoint")
    merge_distance: float = param(0.25, ge=0, doc="a sampled outcome within this distance (m) of a child merges into it")
    merge_angle: float = param(0.3, ge=0, doc="... and within this angle (rad)")
    goal_reward: float = param(100.0, doc="reward of reaching the goal")
    collision_reward: float = param(-1000.0, doc="reward of leaving the map or colliding")
    max_displacement: float = param(1.5, gt=0, doc="sampled dx, dy are clipped to +-this (m; RTE: 1.5)")
    noise: Literal["std", "var"] = param(
        "std", doc="std: sample with sqrt(GP var); var: RTE hexapod quirk (var used as std)")

    def __post_init__(self):
        check_bounds(self, "mcts")


class Plan(NamedTuple):
    action: int  # chosen skill index
    value: float  # its mean value over the merged trees
    visits: int
    skills: np.ndarray  # every merged root child
    values: np.ndarray  # mean value of each
    child_visits: np.ndarray


# -- the tree (numba) -----------------------------------------------------------


@njit(cache=True)
def _reward(x0, y0, x1, y1, mz, p):
    """(reward, terminal) of the move (x0, y0) -> (x1, y1); ``mz`` the maze arrays, ``p`` the float params."""
    obstacles, obstacle_id, max_r, bounds, goal, cell, robot_r, goal_tol = mz
    if out_of_bounds(x1, y1, robot_r, bounds) or segment_hits_grid(x1, y1, x1, y1, robot_r, obstacles, obstacle_id, cell, max_r, bounds):
        return p[6], True
    at_goal = (x1 - goal[0]) ** 2 + (y1 - goal[1]) ** 2 < goal_tol * goal_tol
    if segment_hits_grid(x0, y0, x1, y1, robot_r, obstacles, obstacle_id, cell, max_r, bounds):
        return p[6], at_goal
    if at_goal:
        return p[5], True
    return 0.0, False


@njit(cache=True)
def _sample_move(x, y, th, i, mean, std, max_disp, rng):
    """Noisy GP transition of skill i from (x, y, th): SE(2) composition."""
    s = std[i]
    mx = min(max_disp, max(-max_disp, mean[i, 0] + s * mt.normal(rng)))
    my = min(max_disp, max(-max_disp, mean[i, 1] + s * mt.normal(rng)))
    mc = min(1.0, max(-1.0, mean[i, 2] + s * mt.normal(rng)))
    ms = min(1.0, max(-1.0, mean[i, 3] + s * mt.normal(rng)))
    return compose(x, y, th, mx, my, math.atan2(ms, mc))


@njit(cache=True)
def _propose(x, y, th, mean, mz, dist, next_cell, n_samples, rng):
    """RTE's action heuristic: of n_samples random skills, the one whose mean
    end point is closest to the A* waypoint, skipping colliding end points."""
    obstacles, obstacle_id, max_r, bounds, goal, cell, robot_r, goal_tol = mz
    m = mean.shape[0]
    tx, ty, ok = heuristic_target(x, y, goal, cell, dist, next_cell, obstacles, obstacle_id, max_r, bounds, robot_r)
    if not ok:
        return mt.randint(rng, m)
    best, best_d2 = -1, np.inf
    for _ in range(n_samples):
        i = mt.randint(rng, m)
        ex, ey, _ = compose(x, y, th, mean[i, 0], mean[i, 1], 0.0)
        d2 = (ex - tx) ** 2 + (ey - ty) ** 2
        # collision check only for a candidate that would win
        if d2 < best_d2:
            if not out_of_bounds(ex, ey, robot_r, bounds) and not segment_hits_grid(
                ex, ey, ex, ey, robot_r, obstacles, obstacle_id, cell, max_r, bounds
            ):
                best, best_d2 = i, d2
    if best < 0:
        return mt.randint(rng, m)
    return best


@njit(cache=True)
def _rollout(x, y, th, mean, std, mz, p, depth, rng):
    gamma, max_disp = p[3], p[4]
    m = mean.shape[0]
    value, disc = 0.0, 1.0
    for _ in range(depth):
        i = mt.randint(rng, m)
        x1, y1, th1 = _sample_move(x, y, th, i, mean, std, max_disp, rng)
        r, term = _reward(x, y, x1, y1, mz, p)
        value += disc * r
        disc *= gamma
        if term:
            break
        x, y, th = x1, y1, th1
    return value


@njit(cache=True)
def search(x0, y0, th0, seed, n_iter, mean, std, mz, dist, next_cell, p, rollout_depth, n_samples):
    """One tree of ``n_iter`` iterations from (x0, y0, th0), its random numbers from
    its own generator seeded with the 32-bit ``seed`` (daqd.navigation.mt).

    ``p`` = [c, a, b, gamma, max_disp, goal_reward, collision_reward, merge_d, merge_angle].
    Returns the root's children: (skills, value sums, visits).
    """
    rng = mt.new_state(seed)
    c_uct, a_w, b_w, gamma = p[0], p[1], p[2], p[3]
    max_disp, merge_d, merge_a = p[4], p[7], p[8]
    cap = n_iter + 2
    # state nodes
    sx, sy, sth = np.empty(cap), np.empty(cap), np.empty(cap)
    s_visits = np.zeros(cap, np.int64)
    s_term = np.zeros(cap, np.bool_)
    s_reward = np.zeros(cap)
    s_first_act = np.full(cap, -1, np.int64)
    s_nact = np.zeros(cap, np.int64)
    s_next = np.full(cap, -1, np.int64)  # sibling among one action's outcomes
    # action nodes
    a_skill = np.zeros(cap, np.int64)
    a_visits = np.zeros(cap, np.int64)
    a_value = np.zeros(cap)
    a_first_out = np.full(cap, -1, np.int64)
    a_nout = np.zeros(cap, np.int64)
    a_next = np.full(cap, -1, np.int64)  # sibling among one state's actions
    path_s = np.empty(cap, np.int64)
    path_a = np.empty(cap, np.int64)
    path_c = np.empty(cap, np.int64)

    sx[0], sy[0], sth[0] = x0, y0, th0
    n_states, n_actions = 1, 0

    for _ in range(n_iter):
        s, depth = 0, 0
        while not s_term[s] and s_visits[s] > 0:
            # -- action: simple progressive widening, else UCT
            n_s, n_c = s_visits[s], s_nact[s]
            a = -1
            if n_c == 0 or n_s**a_w > n_c:
                skill = _propose(sx[s], sy[s], sth[s], mean, mz, dist, next_cell, n_samples, rng)
                k = s_first_act[s]
                while k >= 0:
                    if a_skill[k] == skill:
                        a = k
                        break
                    k = a_next[k]
                if a < 0:
                    a = n_actions
                    n_actions += 1
                    a_skill[a] = skill
                    a_next[a] = s_first_act[s]
                    s_first_act[s] = a
                    s_nact[s] += 1
            else:
                log_n = math.log(n_s + 1.0)
                best = -np.inf
                k = s_first_act[s]
                while k >= 0:
                    nv = a_visits[k] + 1e-6
                    score = a_value[k] / nv + 2.0 * c_uct * math.sqrt(log_n / nv)
                    if score > best:
                        best, a = score, k
                    k = a_next[k]
            # -- outcome: double progressive widening
            n_a, n_o = a_visits[a], a_nout[a]
            child = -1
            if n_a == 0 or n_a**b_w > n_o:
                x1, y1, th1 = _sample_move(sx[s], sy[s], sth[s], a_skill[a], mean, std, max_disp, rng)
                k = a_first_out[a]
                while k >= 0:
                    if (sx[k] - x1) ** 2 + (sy[k] - y1) ** 2 < merge_d * merge_d and abs(_wrap(sth[k] - th1)) < merge_a:
                        child = k
                        break
                    k = s_next[k]
                if child < 0:
                    child = n_states
                    n_states += 1
                    sx[child], sy[child], sth[child] = x1, y1, th1
                    r, term = _reward(sx[s], sy[s], x1, y1, mz, p)
                    s_reward[child], s_term[child] = r, term
                    s_next[child] = a_first_out[a]
                    a_first_out[a] = child
                    a_nout[a] += 1
            else:
                total = 0
                k = a_first_out[a]
                while k >= 0:
                    total += s_visits[k]
                    k = s_next[k]
                u = mt.random(rng) * total
                k = a_first_out[a]
                while k >= 0:
                    child = k
                    u -= s_visits[k]
                    if u < 0:
                        break
                    k = s_next[k]
            path_s[depth], path_a[depth], path_c[depth] = s, a, child
            depth += 1
            s = child
        # -- leaf value and backup
        value = 0.0
        if not s_term[s]:
            value = _rollout(sx[s], sy[s], sth[s], mean, std, mz, p, rollout_depth, rng)
        s_visits[s] += 1
        for d in range(depth - 1, -1, -1):
            value = s_reward[path_c[d]] + gamma * value
            a_value[path_a[d]] += value
            a_visits[path_a[d]] += 1
            s_visits[path_s[d]] += 1

    n_root = s_nact[0]
    skills = np.empty(n_root, np.int64)
    values = np.empty(n_root)
    visits = np.empty(n_root, np.int64)
    k, j = s_first_act[0], n_root - 1
    while k >= 0:  # children are prepended: fill back to front to list them in creation order
        skills[j], values[j], visits[j] = a_skill[k], a_value[k], a_visits[k]
        j -= 1
        k = a_next[k]
    return skills, values, visits


# -- Python front end --------------------------------------------------------------


def _maze_tuple(maze: Maze):
    a = maze.arrays()
    mz = (a.obstacles, a.obstacle_id, a.max_obstacle_radius, a.bounds, a.goal, a.cell, a.robot_radius, a.goal_tolerance)
    return mz, a.dist, a.next_cell


class Planner:
    """MCTS over one maze; :meth:`plan` builds K fresh trees from a pose."""

    def __init__(self, maze: Maze, config: MCTSConfig = MCTSConfig()):
        self.maze, self.config = maze, config
        self._mz, self._dist, self._next = _maze_tuple(maze)
        c = config
        self._p = np.array(
            [c.c, c.action_widening, c.outcome_widening, c.gamma, c.max_displacement, c.goal_reward, c.collision_reward, c.merge_distance, c.merge_angle],
            dtype=np.float64,
        )

    def sampling_std(self, var) -> np.ndarray:
        var = np.asarray(var, dtype=np.float64)
        return np.sqrt(var) if self.config.noise == "std" else var.copy()

    def plan(self, pose, mean, var, seed: int, step: int = 0) -> Plan:
        """Best skill from ``pose`` (x, y, yaw) under the GP posterior (mean (M, 4), var (M,)).
        The K trees draw from the "planner" stream of run ``seed`` (daqd.rng), keyed by the
        trial's ``step``: every call of a trial searches with its own numbers."""
        mean = np.ascontiguousarray(mean, dtype=np.float64)
        std = self.sampling_std(var)
        x, y, th = (float(v) for v in pose)
        c = self.config
        totals: dict[int, list] = {}
        for tree_seed in seeds32(seed, "planner", step, count=c.trees):
            skills, values, visits = search(
                x, y, th, tree_seed, c.iterations, mean, std, self._mz, self._dist, self._next, self._p, c.rollout_depth, c.heuristic_samples
            )
            for s, v, n in zip(skills.tolist(), values.tolist(), visits.tolist()):
                t = totals.setdefault(s, [0.0, 0])
                t[0] += v
                t[1] += n
        skills = np.array(list(totals), dtype=np.int64)
        sums = np.array([t[0] for t in totals.values()])
        visits = np.array([t[1] for t in totals.values()], dtype=np.int64)
        means = sums / np.maximum(visits, 1)
        # best mean value; ties to the most visited, then the lowest index
        order = np.lexsort((skills, -visits, -means))
        best = order[0]
        return Plan(int(skills[best]), float(means[best]), int(visits[best]), skills, means, visits)


def warm_up() -> float:
    """Compile (or load from the cache) the numba kernels on a tiny problem; returns seconds."""
    import time

    from daqd.navigation.maze import load_maze

    t0 = time.perf_counter()
    maze = load_maze("open")
    rng = np.random.default_rng(0)
    mean = np.zeros((8, 4))
    mean[:, 0], mean[:, 1], mean[:, 2] = rng.uniform(-0.5, 0.5, 8), rng.uniform(-0.5, 0.5, 8), 1.0
    Planner(maze, MCTSConfig(iterations=20, trees=1)).plan(maze.start, mean, np.full(8, 0.01), seed=0)
    return time.perf_counter() - t0
