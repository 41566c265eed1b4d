"""Tables -> figures (matplotlib, headless). Figures read only the CSVs and run
files of earlier stages, so editing this module reruns nothing but figures."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from daqd import atomic  # noqa: E402
from daqd.aggregate import scenarios  # noqa: E402
from daqd.algorithms import ALGORITHMS  # noqa: E402
from daqd.errors import InputError  # noqa: E402
from daqd.repertoires import REPERTOIRES  # noqa: E402

LABELS = {name: a.label for name, a in ALGORITHMS.items()}
COLOURS = {name: a.colour for name, a in ALGORITHMS.items()}
#: line and marker per seed where one panel draws several seeds of one algorithm
SEED_STYLES = ("-o", "--s", ":^", "-.D")


def check_figure_path(out) -> Path:
    """Refuse, before drawing, a figure name whose format matplotlib cannot write."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    out = Path(out)
    formats = FigureCanvasAgg.get_supported_filetypes()
    if out.suffix.lower().lstrip(".") not in formats:
        raise InputError(f"{out}: unknown figure format {out.suffix!r}; use .png (or one of "
                         f"{', '.join('.' + f for f in sorted(formats))})")
    return out


def _save(fig, out):
    out = check_figure_path(out)
    try:
        # written atomically (the temporary's name says nothing of the format: given here);
        # no timestamp in the PNG metadata: the figure is a pure function of its data
        with atomic.replacing(out) as tmp:
            fig.savefig(tmp, dpi=150, format=out.suffix.lower().lstrip("."), metadata={"Software": None})
    finally:
        plt.close(fig)
    return out


def read_table(csv, columns, made_by: str) -> pd.DataFrame:
    """A CSV of an earlier stage, refused with one line naming the file when it
    lacks the columns this figure reads."""
    try:
        df = pd.read_csv(csv)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise InputError(f"{csv}: not a CSV table ({e})") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"{csv}: lacks columns {missing}; expected the output of `{made_by}`")
    return df


NAVIGATION_NEEDS = ("repertoire", "damage", "world", "seed", "success", "actions", "source")


def sample_efficiency(csv, out):
    """Fig. 3B/C: repertoire size and QD-score against real evaluations,
    median and interquartile band over seeds."""
    df = read_table(csv, ("algorithm", "n_evals", "n_seeds", "size_median", "qd_score_median"),
                    "daqd aggregate sample-efficiency")
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained")
    for ax, metric, title in zip(axes, ("size", "qd_score"), ("Repertoire size", "QD-score")):
        for algo in [a for a in LABELS if a in set(df.algorithm)]:
            d = df[df.algorithm == algo]
            ax.plot(d.n_evals, d[f"{metric}_median"], color=COLOURS[algo], label=f"{LABELS[algo]} (n={d.n_seeds.iloc[0]})")
            ax.fill_between(d.n_evals, d[f"{metric}_q25"], d[f"{metric}_q75"], color=COLOURS[algo], alpha=0.2, lw=0)
        ax.set_xlabel("real evaluations")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend(frameon=False, fontsize=8)
    return _save(fig, out)


def repertoire(run_path, out):
    """Fig. 3A: each skill's final position coloured by fitness, with an arrow
    for its final heading."""
    from daqd import h5

    run = h5.read_run(run_path)
    x, y, yaw = run.outcome[:, 0], run.outcome[:, 1], run.outcome[:, 2]
    fig, ax = plt.subplots(figsize=(4.6, 4), layout="constrained")
    sc = ax.scatter(x, y, c=run.fitness, cmap="viridis", vmin=-np.pi, vmax=0, s=8)
    # zoom to the repertoire (the descriptor space spans +-1.5 m), arrows a
    # twentieth of the view long so headings stay readable at any budget
    half = float(np.clip(1.15 * np.abs(run.outcome[:, :2]).max(initial=0.1), 0.25, 1.5))
    ax.quiver(x, y, np.cos(yaw), np.sin(yaw), angles="xy", scale_units="xy", scale=20 / (2 * half),
              width=0.004, color="0.25", zorder=1)
    sc.set_zorder(2)
    fig.colorbar(sc, ax=ax, label="fitness (−|heading error|, rad)")
    ax.set_aspect("equal")
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_xlabel("final x (m)")
    ax.set_ylabel("final y (m)")
    ax.set_title(f"{LABELS.get(run.algo, run.algo)}: {len(run.fitness)} skills, {run.n_evals:,} evals")
    return _save(fig, out)


def _scenario_panels(df: pd.DataFrame, panel_size: tuple[float, float]):
    """Fig. 5's layout: one panel per damage (rows, "none" first) x world
    (columns, "sim" first). Returns the figure, the repertoires present (in
    label order) and (ax, damage, world, that panel's trials) per panel."""
    damages, worlds, reps = scenarios(df)
    fig, axes = plt.subplots(len(damages), len(worlds), figsize=(panel_size[0] * len(worlds), panel_size[1] * len(damages)),
                             squeeze=False, layout="constrained")
    panels = [
        (axes[i][j], damage, world, df[(df.damage.astype(str) == damage) & (df.world == world)])
        for i, damage in enumerate(damages)
        for j, world in enumerate(worlds)
    ]
    return fig, reps, panels


def navigation(csv, out):
    """Fig. 5: actions to reach the goal per repertoire; failed trials are drawn
    as crosses at the action cap and counted in the labels."""
    fig, reps, panels = _scenario_panels(read_table(csv, NAVIGATION_NEEDS, "daqd aggregate navigation"), (3.4, 3.2))
    for ax, damage, world, cell in panels:
        data, labels = [], []
        for k, rep in enumerate(reps):
            trials = cell[cell.repertoire == rep]
            ok = trials[trials.success.astype(bool)]
            failed = trials[~trials.success.astype(bool)]
            data.append(ok.actions.to_numpy())
            labels.append(f"{REPERTOIRES[rep].label}\n{len(failed)}/{len(trials)} fail")
            if len(failed):
                ax.scatter(np.full(len(failed), k + 1), failed.actions, marker="x", color="tab:red", zorder=3)
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(reps) + 1), labels, fontsize=7)
        ax.set_title(f"damage: {damage}, world: {world}", fontsize=9)
        ax.set_ylabel("actions to goal")
        ax.grid(alpha=0.3, axis="y")
    return _save(fig, out)


def median_trial(trials: pd.DataFrame) -> pd.Series:
    """The trial whose action count is nearest the median of its group (failures
    count with the actions they took; ties go to the lowest seed), i.e. the
    example the paper's Fig. 5B draws."""
    gap = (trials.actions - trials.actions.median()).abs()
    return trials.assign(_gap=gap).sort_values(["_gap", "seed"]).iloc[0]


def _trial_path(source, csv: Path) -> Path:
    # the workflow writes sources relative to its directory, whose results/ holds
    # the CSV; `daqd aggregate` run by hand writes them relative to its cwd
    path = Path(source)
    if path.is_absolute():
        return path
    beside = csv.resolve().parent.parent / path
    return beside if beside.exists() else path


def navigation_paths(csv, out):
    """Fig. 5B: in the maze, the path of each repertoire's median trial, one
    panel per damage x world; a failed trial ends in a cross."""
    from daqd import h5
    from daqd.navigation.maze import load_maze

    csv = Path(csv)
    fig, reps, panels = _scenario_panels(read_table(csv, NAVIGATION_NEEDS, "daqd aggregate navigation"), (3.8, 3.4))
    mazes = {}
    for ax, damage, world, cell in panels:
        maze = None
        for rep in reps:
            trials = cell[cell.repertoire == rep]
            if trials.empty:
                continue
            row = median_trial(trials)
            content = h5.read_file(_trial_path(row.source, csv), "daqd.navigation_trial")
            maze_name = h5.attr_json(content.attrs, "summary")["maze"]
            if maze_name not in mazes:
                mazes[maze_name] = load_maze(maze_name)
            maze = mazes[maze_name]
            poses = content.data["poses"]
            ok = bool(row.success)
            kind = REPERTOIRES[rep]
            ax.plot(poses[:, 0], poses[:, 1], "-o", ms=2, lw=1, color=kind.colour,
                    label=f"{kind.label} seed {row.seed}: {row.actions}{'' if ok else ' (fail)'}")
            if not ok:
                ax.plot(*poses[-1, :2], "x", ms=8, mew=2, color=kind.colour)
        if maze is None:  # no trial in this damage x world combination
            ax.set_axis_off()
            continue
        for x, y, r in maze.obstacles:
            ax.add_patch(plt.Circle((x, y), r, color="0.35", lw=0))
        ax.plot(*maze.start[:2], "k^", ms=7)
        ax.add_patch(plt.Circle(maze.goal, maze.goal_tolerance, fill=False, color="k", lw=1.2))
        xmin, xmax, ymin, ymax = maze.bounds
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal")
        ax.set_title(f"damage: {damage}, world: {world}", fontsize=9)
        # below the map, where it hides neither the path nor the goal
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False,
                  title="median trial: actions", title_fontsize=6)
    return _save(fig, out)


def _prediction_records(run_path):
    from daqd import h5

    content = h5.read_file(run_path, "daqd.run")
    if "predictions" not in content.data:
        raise InputError(f"{run_path}: {content.attrs['algo']} run without prediction records (not model-based)")
    return content


def model_accuracy(runs, out, example: dict | None = None):
    """Where the model said a skill would end vs where it did: for one run per
    model-based algorithm (``example``: algorithm -> run file; default the first
    of each), arrows from predicted to real final positions of the skills of its
    first and last model-chosen iterations; then, over every run, the median
    descriptor error per training call against the real evaluations the model
    had seen (x 300 transitions for DA-QD)."""
    from daqd.accuracy import descriptor_error
    from daqd.tasks import OMNI_HALF_RANGE

    contents = [_prediction_records(r) for r in runs]
    by_algo: dict[str, list] = {}
    for c in contents:
        by_algo.setdefault(c.attrs["algo"], []).append(c)
    algos = [a for a in LABELS if a in by_algo]
    example = example or {}
    fig, axes = plt.subplots(len(algos), 3, figsize=(11, 3.6 * len(algos)), squeeze=False, layout="constrained")
    for i, algo in enumerate(algos):
        chosen = next((c for c in by_algo[algo] if str(c.path) == str(example.get(algo))), by_algo[algo][0])
        p = chosen.data["predictions"]
        l = (chosen.config.get("archive") or {}).get("l") or float("nan")
        iterations = np.unique(p["iteration"])
        for j, label in enumerate(("first", "last")):
            ax = axes[i][j]
            if len(iterations) == 0:
                ax.set_axis_off()
                continue
            it = iterations[0] if label == "first" else iterations[-1]
            m = p["iteration"] == it
            # omni descriptor (x + 1.5) / 3 back to metres
            pred = p["predicted_descriptors"][m] * 2 * OMNI_HALF_RANGE - OMNI_HALF_RANGE
            real = p["descriptors"][m] * 2 * OMNI_HALF_RANGE - OMNI_HALF_RANGE
            ax.quiver(pred[:, 0], pred[:, 1], real[:, 0] - pred[:, 0], real[:, 1] - pred[:, 1], angles="xy",
                      scale_units="xy", scale=1, width=0.003, color="0.5", zorder=1)
            ax.scatter(*pred.T, s=7, color=COLOURS[algo], alpha=0.5, label="predicted", zorder=2)
            ax.scatter(*real.T, s=7, color="k", label="real", zorder=3)
            err = np.median(descriptor_error({k: v[m] for k, v in p.items()}))
            ax.set_title(f"{LABELS[algo]} seed {chosen.seed}, {label} model-chosen iteration ({int(it)}):\n"
                         f"{int(m.sum())} skills, median error {err / l:.1f} l", fontsize=8)
            ax.set_aspect("equal")
            ax.set_xlabel("final x (m)")
            ax.set_ylabel("final y (m)")
            ax.grid(alpha=0.3)
            if j == 0:
                ax.legend(fontsize=7, frameon=False)
        ax = axes[i][2]
        # one colour per algorithm (as in the other figures), so seeds differ by line and marker
        for k_seed, c in enumerate(by_algo[algo]):
            p, trainings = c.data["predictions"], c.data["trainings"]
            l = (c.config.get("archive") or {}).get("l") or float("nan")
            err = descriptor_error(p)
            calls = np.unique(p["training_call"])
            seen = np.asarray(trainings["n_evals"])[calls]
            med = [np.median(err[p["training_call"] == k]) / l for k in calls]
            ax.plot(seen, med, SEED_STYLES[k_seed % len(SEED_STYLES)], ms=4, color=COLOURS[algo], alpha=0.8,
                    label=f"seed {c.seed}")
        # the dynamics model learns from transitions: one per control step of each episode
        # (a run made without the simulator, e.g. by a test's fake robot, has no sim section)
        steps = sorted({int(s) for c in by_algo[algo] if (s := (c.config.get("sim") or {}).get("episode_steps"))})
        per_eval = f"\n({'/'.join(map(str, steps))} transitions each)" if algo == "daqd" and steps else ""
        ax.set_xlabel("real evaluations seen by the model" + per_eval)
        ax.set_ylabel("median descriptor error (units of l)")
        ax.set_title(f"{LABELS[algo]}: error per training call", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, frameon=False)
    return _save(fig, out)


def model_check(csvs, out):
    """Error on skills the model did not choose (``daqd model-check``) against the real
    evaluations each model had seen, one line per run, one colour per algorithm; beside
    it the slope of predicted against real displacement (1: no amplification)."""
    from daqd.model_check import COLUMNS

    df = pd.concat([read_table(c, COLUMNS, "daqd model-check") for c in csvs], ignore_index=True)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    markers = "osd^v<>"
    for algo in [a for a in LABELS if a in set(df.algorithm)]:
        for k, (seed, g) in enumerate(df[df.algorithm == algo].groupby("seed")):
            g = g.sort_values("n_evals")
            style = dict(color=COLOURS[algo], marker=markers[k % len(markers)], ms=4, lw=1)
            label = f"{LABELS[algo]} seed {seed}"
            axes[0].plot(g.n_evals, g.error_median_l, label=label, **style)
            axes[1].plot(g.n_evals, g.slope, **style)
            axes[2].plot(g.n_evals, g.turn_violation_median_l, **style)
    axes[0].set_ylabel("median descriptor error (l)")
    axes[0].set_title("unselected offspring: imagined vs real", fontsize=9)
    axes[1].axhline(1.0, color="0.6", lw=0.8, ls="--")
    axes[1].set_ylabel("slope, predicted vs real displacement")
    axes[1].set_title("> 1: the model amplifies motion", fontsize=9)
    axes[2].set_ylabel("median violation (l)")
    axes[2].set_title("start turned by 90 degrees: prediction not turned with it\n(dynamics models; M-QD's has no start)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("real evaluations seen by the model")
    axes[0].legend(fontsize=7)
    _save(fig, out)
    return Path(out)
