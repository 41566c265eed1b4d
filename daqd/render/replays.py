"""Trial replays: a navigation trial drawn from its trial file (``daqd render TRIAL.h5``).

A top view (matplotlib), one frame per action; given the repertoire the trial was run
with, the GP's prediction for each chosen skill is drawn too, recomputed by replaying the
trial's observations through the same GP.
"""

from __future__ import annotations

import math

import numpy as np

from daqd.navigation.pose import compose
from daqd.render.config import RenderConfig, ReplayConfig
from daqd.render.files import write_animation
from daqd.errors import InputError

def _gp_predictions(trial, repertoire) -> np.ndarray:
    """(n, 3) world poses the GP predicted for each chosen skill, from the measured pose
    it was planned from: the trial's observations replayed through the same GP."""
    from daqd.config import from_dict
    from daqd.navigation.gp import RepertoireGP, outcome_to_prior
    from daqd.navigation.rte import NavigationConfig

    config = from_dict(NavigationConfig, trial.config)
    gp = RepertoireGP.from_config(repertoire.descriptors, outcome_to_prior(repertoire.outcome), config.gp)
    measured, skills, outcomes = trial.data["measured_poses"], trial.data["skills"], trial.data["outcomes"]
    if len(repertoire.genotypes) <= (skills.max() if len(skills) else -1):
        raise InputError(f"{repertoire.path}: {len(repertoire.genotypes)} skills, but the trial chose skill "
                         f"{int(skills.max())}: not the repertoire of this trial")
    out = np.empty((len(skills), 3))
    for k, (skill, seen) in enumerate(zip(skills, outcomes)):
        dx, dy, c, s = gp.mean[skill]
        out[k] = compose(*measured[k], dx, dy, math.atan2(s, c))
        gp.observe(int(skill), seen)
    return out


def navigation_frames(trial_path, repertoire=None, config: ReplayConfig = ReplayConfig()) -> np.ndarray:
    """One top-view frame per action of a trial (and the start): the maze, the
    executed path so far (true poses), the pose the robot measured, the GP's predicted
    end of the current action (given the repertoire), contacts, the goal and the end.
    Frames are ``config.width`` wide and ``config.height`` high (None: the maze's aspect)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from daqd import h5
    from daqd.navigation.maze import load_maze

    trial = h5.read_file(trial_path, "daqd.navigation_trial")
    summary = h5.attr_json(trial.attrs, "summary")
    maze = load_maze(summary["maze"])
    poses, measured = trial.data["poses"], trial.data["measured_poses"]
    contact = trial.data["contact"].astype(bool)
    planned = None
    if repertoire is not None:
        planned = _gp_predictions(trial, h5.read_run(repertoire) if not hasattr(repertoire, "outcome") else repertoire)
    n = len(poses) - 1
    dpi = 100
    xmin, xmax, ymin, ymax = maze.bounds
    width = config.width
    # the map's aspect, and room for the two title lines
    height = config.height if config.height is not None else width * (ymax - ymin) / (xmax - xmin) + 40
    fig, ax = plt.subplots(figsize=(width / dpi, height / dpi), dpi=dpi)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.86)
    frames = []
    try:
        for k in range(n + 1):
            ax.clear()
            for x, y, r in maze.obstacles:
                ax.add_patch(plt.Circle((x, y), r, color="0.35", lw=0))
            ax.plot(*maze.start[:2], "k^", ms=6)
            ax.add_patch(plt.Circle(maze.goal, maze.goal_tolerance, fill=False, color="g", lw=1.5))
            ax.plot(poses[: k + 1, 0], poses[: k + 1, 1], "-", color="tab:blue", lw=1.2, label="executed")
            ax.plot(measured[k, 0], measured[k, 1], "o", ms=3, color="tab:blue", mfc="none", label="measured")
            hits = np.flatnonzero(contact[:k]) + 1
            if len(hits):
                ax.plot(poses[hits, 0], poses[hits, 1], "o", ms=5, color="tab:orange", label="contact")
            if planned is not None and k < n:
                ax.annotate("", xy=planned[k, :2], xytext=measured[k, :2],
                            arrowprops=dict(arrowstyle="->", color="tab:purple", lw=1.2, ls="--"))
                ax.plot([], [], "--", color="tab:purple", label="GP prediction")
            x, y, th = poses[k]
            ax.arrow(x, y, 0.12 * math.cos(th), 0.12 * math.sin(th), width=0.012, color="k", lw=0)
            status = ""
            if k == n:
                status = {"goal": ": goal", "collision": ": collision", "out_of_map": ": out of map",
                          "cap": ": action cap"}[summary["termination"]]
                if summary["termination"] in ("collision", "out_of_map", "cap"):
                    ax.plot(x, y, "x", ms=10, mew=2.5, color="tab:red")
            ax.set_title(f"{summary['repertoire']} seed {summary['seed']}, damage {summary['damage']}, "
                         f"{summary['world']}\naction {k}/{n}{status}", fontsize=7)
            ax.set_xlim(xmin, xmax)
            ax.set_ylim(ymin, ymax)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            ax.legend(fontsize=5, loc="lower right", framealpha=0.8)
            fig.canvas.draw()
            frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    finally:
        plt.close(fig)
    return np.stack(frames)


def render_replay(path, out, config: RenderConfig = RenderConfig(), repertoire=None) -> dict:
    """The replay of trial file ``path`` at ``config.replay``'s size and frame rate (one
    frame per action). Returns what was drawn (for the log)."""
    frames = navigation_frames(path, repertoire, config.replay)
    write_animation(frames, out, fps=config.replay.fps)
    return {"kind": "navigation", "frames": len(frames)}
