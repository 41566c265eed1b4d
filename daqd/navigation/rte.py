"""Reset-free Trial-and-Error (Chatzilygeroudis et al. 2018) in the pybullet
hexapod: the paper's navigation experiment (§V-D, Fig. 5).

The robot is placed at the maze start once. Each step: measure the pose, plan
with MCTS over the GP-corrected repertoire, execute the skill (3 s gait + zero
posture) from wherever the robot stands, observe the outcome in the frame of
the pose before the action, update the GP. A trial ends at the goal (within
0.25 m), on a collision, or at the action cap; the GP is never reset.

Departures from RTE (docs/rte.md §1.3, §4; docs/decisions.md §7):

* one goal per trial (the paper's maze task), not a chain of 50 random targets;
* a collision is, by default, RTE's criterion: the measured centre within
  obstacle + robot radius of an obstacle centre (``failure_on="geometry"``).
  ``failure_on="contact"`` instead fails on any physical contact between robot
  and obstacle in the simulator; both counts are recorded either way. The
  planner's robot disc stays RTE's 0.125 m, smaller than the hexapod's ~0.27 m
  leg span, so a leg can brush a post that the planner's geometry clears
  (the default keeps RTE's semantics; contacts are reported, not fatal);
* a goal reached on the last allowed action is a success (RTE counts it a failure).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Literal

import numpy as np

from daqd.config import ConfigError, check_bounds, from_dict, param, require
from daqd.errors import InputError
from daqd.hexapod.sim import Perturbation, SimConfig
from daqd.navigation.gp import GPConfig, RepertoireGP, outcome_to_prior, relative_outcome
from daqd.navigation.maze import ROBOT_RADIUS, load_maze
from daqd.navigation.mcts import MCTSConfig, Planner
from daqd.repertoires import NOMINAL_WORLD, WORLDS, repertoire_name
from daqd.rng import child_seed

TRIAL_FORMAT = "daqd.navigation_trial"
N_LEGS = 6
#: the registry's worlds, as the Literal that from_dict checks and the schema states
WorldName = Literal[tuple(WORLDS)]


log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NavigationConfig:
    """One RTE navigation trial: maze, action cap, damage, world, GP and planner."""

    maze: str = param("default", doc="a shipped map name (default, open) or a map file path")
    max_actions: int = param(100, ge=1, doc="cap on actions per trial")
    zero_posture_s: float = param(1.0, ge=0, doc="zero-controller time (s) after each 3-s skill "
                                                 "(RTE: 1 s \"stabilise\")")
    damage: tuple[int, ...] = param((), doc="removed legs (0-5); the repertoire was learnt intact")
    world: WorldName = param(NOMINAL_WORLD, doc="the nominal simulator or the reality-gap world")
    robot_radius: float = param(ROBOT_RADIUS, gt=0, doc="the planner's robot disc (m; RTE: 0.125)")
    failure_on: Literal["contact", "geometry"] = param(
        "geometry", doc="collision criterion: geometry (RTE's: the measured centre within obstacle + robot "
                        "radius of an obstacle) or any physical robot-obstacle contact")
    gp: GPConfig = field(default_factory=GPConfig)
    mcts: MCTSConfig = field(default_factory=MCTSConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self):
        check_bounds(self, "navigation")
        # from_dict checks the Literal; this also catches a world given to the constructor
        # or through dataclasses.replace (navigate(world=...))
        require(self.world in WORLDS, f"navigation.world: unknown world {self.world!r}; choose one of {list(WORLDS)}")
        legs = tuple(self.damage)
        require(all(0 <= leg < N_LEGS for leg in legs),
                f"navigation.damage: leg indices must be in 0..{N_LEGS - 1}, got {list(legs)}")
        require(len(set(legs)) == len(legs), f"navigation.damage: repeated leg index in {list(legs)}")
        require(len(legs) < N_LEGS, f"navigation.damage: removing all {N_LEGS} legs leaves no robot to walk")
        object.__setattr__(self, "damage", tuple(sorted(int(leg) for leg in legs)))

    @property
    def perturbation(self) -> Perturbation:
        return WORLDS[self.world].perturbation()


@dataclass
class TrialResult:
    success: bool
    #: "goal", "collision", "out_of_map" or "cap"
    termination: str
    n_actions: int
    #: steps with a physical robot-obstacle contact / with the measured pose in planner collision
    contacts: int
    geometric_collisions: int
    final_distance: float  # true pose to goal (m)
    poses: np.ndarray  # (n+1, 3) true world poses, start first
    measured_poses: np.ndarray  # (n+1, 3) what the robot planned from
    skills: np.ndarray  # (n,) chosen repertoire indices
    outcomes: np.ndarray  # (n, 4) observed (dx, dy, cos, sin) given to the GP
    # (n,) wall time of each planning call: logged, never written to the trial
    # file, which must be a pure function of code, config and seed
    planning_s: np.ndarray
    plan_values: np.ndarray  # (n,) mean root value of each chosen skill
    contact: np.ndarray  # (n,) bool

    @property
    def collisions(self) -> int:
        """Steps that count as a collision (the trial stops at the first)."""
        return int(self.termination == "collision")

    def summary(self) -> dict:
        return {
            "success": bool(self.success),
            "termination": self.termination,
            "actions": int(self.n_actions),
            "collisions": self.collisions,
            "contacts": int(self.contacts),
            "geometric_collisions": int(self.geometric_collisions),
            "final_distance": float(self.final_distance),
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "poses": self.poses,
            "measured_poses": self.measured_poses,
            "skills": self.skills,
            "outcomes": self.outcomes,
            "plan_values": self.plan_values,
            "contact": self.contact.astype(np.uint8),
        }


def _repertoire_arrays(repertoire):
    """(genotypes, descriptors, outcome) from a tuple or a RunData-like object."""
    if isinstance(repertoire, (tuple, list)):
        genotypes, descriptors, outcome = repertoire
    else:
        genotypes, descriptors, outcome = repertoire.genotypes, repertoire.descriptors, repertoire.outcome
    g, d, o = (np.asarray(a, dtype=np.float64) for a in (genotypes, descriptors, outcome))
    if g.ndim != 2 or len(g) == 0:
        raise InputError(f"the repertoire is empty or malformed: genotypes {g.shape}")
    if d.shape[0] != len(g) or o.shape != (len(g), 3):
        raise InputError(f"repertoire arrays disagree: genotypes {g.shape}, descriptors {d.shape}, outcome {o.shape} (want (M, 3))")
    return g, d, o


def _default_sim(config: NavigationConfig, obstacles, seed: int):
    from daqd.hexapod.sim import HexapodSim

    # the measurement noise of the reality-gap world draws from its own stream
    return HexapodSim(config.sim, removed_legs=config.damage, perturbation=config.perturbation, obstacles=obstacles,
                      seed=child_seed(seed, "world_noise"))


def run_trial(
    repertoire,
    config: NavigationConfig = NavigationConfig(),
    seed: int = 0,
    progress: bool = True,
    make_sim: Callable[[NavigationConfig, Any, int], Any] | None = None,
) -> TrialResult:
    """One reset-free RTE trial: plan, execute, update the GP, until the goal, a
    failure or ``config.max_actions``.

    Args:
        repertoire: ``(genotypes (M, 36), descriptors (M, d), outcome (M, 3))`` or a
            ``daqd.h5.RunData``.
        config: Maze, damage, world, planner, GP and stopping rules.
        seed: The trial's seed (planner and the world's measurement noise).
        progress: Show a progress bar.
        make_sim: ``make_sim(config, obstacles, seed)`` builds the world (default:
            ``daqd.hexapod.sim.HexapodSim``); tests pass a fake.

    Returns:
        The :class:`TrialResult`.

    Raises:
        InputError: The repertoire is empty or its arrays disagree.
        MazeError: ``config.maze`` is no shipped map or map file.
    """
    from tqdm import tqdm

    genotypes, descriptors, outcome = _repertoire_arrays(repertoire)
    maze = load_maze(config.maze, robot_radius=config.robot_radius)
    planner = Planner(maze, config.mcts)
    gp = RepertoireGP.from_config(descriptors, outcome_to_prior(outcome), config.gp)

    poses, measured, skills, outcomes, plan_s, values, contact = [], [], [], [], [], [], []
    termination, geometric = "cap", 0
    sim = (make_sim or _default_sim)(config, maze.obstacles, seed)
    try:
        sim.place(*maze.start)
        poses.append(sim.pose())
        measured.append(sim.measured_pose())
        bar = tqdm(total=config.max_actions, desc=f"RTE {maze.name}", unit="action", disable=not progress, leave=False)
        for step in range(config.max_actions):
            before = measured[-1]
            t0 = time.perf_counter()
            plan = planner.plan(before, gp.mean, gp.var, seed=seed, step=step)
            plan_s.append(time.perf_counter() - t0)
            result = sim.run_skill(genotypes[plan.action], zero_posture_s=config.zero_posture_s)
            poses.append(sim.pose())
            measured.append(sim.measured_pose())
            observed = relative_outcome(before, measured[-1])
            gp.observe(plan.action, observed)
            skills.append(plan.action)
            outcomes.append(observed)
            values.append(plan.value)
            contact.append(bool(result.collided))
            x, y = measured[-1][:2]
            hit_geometry = maze.collides_point(x, y)
            geometric += hit_geometry
            bar.update(1)
            bar.set_postfix(skill=plan.action, dist=f"{math.dist((x, y), maze.goal):.2f}", plan_s=f"{plan_s[-1]:.2f}")
            xmin, xmax, ymin, ymax = maze.bounds
            if (result.collided if config.failure_on == "contact" else hit_geometry):
                termination = "collision"
            elif not (xmin < x < xmax and ymin < y < ymax):
                termination = "out_of_map"
            elif maze.at_goal(x, y):
                termination = "goal"
            if termination != "cap":
                break
        bar.close()
    finally:
        sim.close()

    n = len(skills)
    return TrialResult(
        success=termination == "goal",
        termination=termination,
        n_actions=n,
        contacts=int(sum(contact)),
        geometric_collisions=int(geometric),
        final_distance=float(math.dist(poses[-1][:2], maze.goal)),
        poses=np.array(poses, dtype=np.float64).reshape(n + 1, 3),
        measured_poses=np.array(measured, dtype=np.float64).reshape(n + 1, 3),
        skills=np.array(skills, dtype=np.int64),
        outcomes=np.array(outcomes, dtype=np.float64).reshape(n, 4),
        planning_s=np.array(plan_s, dtype=np.float64),
        plan_values=np.array(values, dtype=np.float64),
        contact=np.array(contact, dtype=bool),
    )


def parse_damage(damage) -> tuple[int, ...]:
    """Removed legs from a CLI or config value: ``"none"``/None/"" -> ();
    ``"1"``, 1 -> (1,); ``"1,4"``, (1, 4) -> (1, 4). Leg ranges are checked by
    :class:`NavigationConfig`.

    Raises:
        ConfigError: A string that is neither ``none`` nor comma-separated integers.
    """
    if damage is None:
        return ()
    if isinstance(damage, int):
        return (damage,)
    if isinstance(damage, str):
        text = damage.strip().lower()
        if text in ("", "none"):
            return ()
        try:
            return tuple(int(t) for t in text.split(","))
        except ValueError:
            raise ConfigError(f"damage must be 'none' or leg indices like '1' or '1,4', got {damage!r}") from None
    return tuple(int(t) for t in damage)


def damage_label(legs: tuple[int, ...]) -> str:
    return ",".join(map(str, legs)) if legs else "none"


def repertoire_label(algo: str, snapshot: int | None) -> str:
    """The workflow's repertoire name (daqd.repertoires) of a run of ``algo`` read at
    ``snapshot`` (None: its final archive)."""
    return repertoire_name(algo, snapshot)


def navigate(
    repertoire,
    snapshot: int | None = None,
    config: NavigationConfig | dict | None = None,
    seed: int = 0,
    out=None,
    *,
    damage=None,
    world: str | None = None,
    label: str | None = None,
    progress: bool = True,
) -> TrialResult:
    """``daqd navigate``: one RTE trial with a repertoire, written as a trial file.

    Args:
        repertoire: A run file, or ``RUN.h5:EVALS`` for one of its snapshots.
        snapshot: The snapshot's evaluation count; overrides one in ``repertoire``.
        config: The navigation config, or its mapping (validated here).
        seed: The trial's seed.
        out: The trial file to write (format ``daqd.navigation_trial``).
        damage: Overrides the config's removed legs (as :func:`parse_damage` reads).
        world: Overrides the config's world (a name of ``daqd.repertoires.WORLDS``).
        label: The repertoire's name in the summary; None: the workflow's name for
            ``algo`` at ``snapshot``.
        progress: Show a progress bar.

    Returns:
        The :class:`TrialResult` (also in ``out``, its summary as an attribute).

    Raises:
        ValueError: No ``out`` (a caller's bug).
        ConfigError: The config, ``damage`` or ``world`` is invalid.
        FileNotFoundError: The run file does not exist.
        FormatError: As ``daqd.h5.read_run``.
        InputError: The repertoire is empty or malformed.
        MazeError: The config's maze is unknown.
        OSError: ``out`` cannot be written.
    """
    from daqd import h5

    if out is None:
        raise ValueError("navigate: give out= (the trial file to write)")
    if not isinstance(config, NavigationConfig):
        config = from_dict(NavigationConfig, config or {})
    if damage is not None:
        config = replace(config, damage=parse_damage(damage))
    if world is not None:
        config = replace(config, world=world)
    run = h5.read_run(repertoire, snapshot)
    head, sep, tail = str(repertoire).rpartition(":")
    snap = snapshot if snapshot is not None else (int(tail) if sep and tail.isdigit() else None)
    result = run_trial(run, config, seed=seed, progress=progress)
    summary = {
        "repertoire": label or repertoire_label(run.algo, snap),
        "repertoire_algo": run.algo,
        "repertoire_evals": int(run.n_evals),
        "repertoire_size": int(len(run.genotypes)),
        "damage": damage_label(config.damage),
        "world": config.world,
        "maze": config.maze,
        "seed": int(seed),
        **result.summary(),
    }
    h5.write_file(out, TRIAL_FORMAT, result.to_arrays(), attrs={"summary": summary}, config=asdict(config), seed=seed)
    times = result.planning_s
    log.info("%s: %s after %d actions; planning %.3f s/action (max %.3f s)", out, result.termination,
             result.n_actions, times.mean() if len(times) else 0.0, times.max() if len(times) else 0.0)
    # the per-action record the trial file leaves out (it must stay byte-identical across reruns)
    log.info("planning seconds per action: %s", " ".join(f"{t:.3f}" for t in times))
    return result
