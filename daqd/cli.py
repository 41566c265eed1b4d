"""The ``daqd`` command: one subcommand per pipeline stage, plus inspect and bench.

Every stage takes its whole hyperparameter subtree as JSON (``--config-json``)
or as a YAML/JSON file (``--config``), so Snakemake's ``params:`` reach it
unchanged; unknown keys are errors that name the key.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from pathlib import Path


def deep_merge(base: dict, override: dict) -> dict:
    """``override`` merged into ``base`` key by key at every depth (as Snakemake
    merges --configfile): a section given in both keeps the keys only one has."""
    out = dict(base)
    for key, value in override.items():
        out[key] = deep_merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _stage_config(args) -> dict:
    from daqd.config import ConfigError

    data = {}
    if getattr(args, "config", None):
        import yaml

        path = Path(args.config)
        if not path.exists():
            raise ConfigError(f"--config {path}: no such file")
        if not path.is_file():
            raise ConfigError(f"--config {path}: not a file")
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except UnicodeDecodeError as e:
            raise ConfigError(f"--config {path}: not a text file (YAML or JSON): byte {e.start} is not UTF-8") from None
        except yaml.YAMLError as e:
            where = getattr(e, "problem_mark", None)
            at = f" (line {where.line + 1}, column {where.column + 1})" if where is not None else ""
            raise ConfigError(f"--config {path}: not valid YAML{at}: {getattr(e, 'problem', e)}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"--config {path}: the stage config must be a mapping, got {type(data).__name__}")
    if getattr(args, "config_json", None):
        try:
            extra = json.loads(args.config_json)
        except json.JSONDecodeError as e:
            raise ConfigError(f"--config-json is not valid JSON: {e}") from None
        if not isinstance(extra, dict):
            raise ConfigError(f"--config-json: the stage config must be a JSON object, got {type(extra).__name__}")
        data = deep_merge(data, extra)
    return data


#: the largest seed numpy's SeedSequence and an HDF5 int64 attribute both hold
MAX_SEED = 2**63 - 1


def _integer(text: str, what: str) -> int:
    """An integer written plainly or in exponent notation (5e4); anything that is
    not a whole number (1.5e0, 1e400, nan) is refused rather than truncated."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(value) or not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r} (not a finite whole number)")
    return int(value)


def _int_in(low: int, what: str, range_text: str):
    """An argparse type: an integer (``_integer``) in [low, MAX_SEED], ``what`` and
    ``range_text`` naming it in the error."""
    def parse(text: str) -> int:
        value = _integer(text, what)
        if not low <= value <= MAX_SEED:
            raise argparse.ArgumentTypeError(f"expected {range_text}, got {text!r}")
        return value
    return parse


_positive_int = _int_in(1, "a positive integer", "a positive integer below 2^63")
_nonnegative_int = _int_in(0, "an integer >= 0", "an integer in [0, 2^63)")
_seed = _int_in(0, "a seed (an integer in [0, 2^63))", "a seed in [0, 2^63)")


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0, got {text!r}")
    return value


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _at_most_cores(what: str, why: str):
    """An argparse type: a positive integer no larger than the cores this process may use."""

    def parse(text: str) -> int:
        value = _positive_int(text)
        cores = available_cores()
        if value > cores:
            raise argparse.ArgumentTypeError(
                f"{value} {what} but this process may use {cores} core(s); give at most {cores}")
        return value

    parse.__name__ = what  # argparse names the type in its messages
    parse.__doc__ = why
    return parse


# each worker is a simulator process of ~105 MB that wants a core of its own
_workers = _at_most_cores("workers", "simulator processes")
# more torch threads than cores only makes them wait for each other
_thread_count = _at_most_cores("threads", "torch threads")


def _int_list(text: str) -> list[int]:
    if not text:
        return []
    try:
        return [_positive_int(t.strip()) for t in text.split(",") if t.strip()]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected comma-separated positive integers, got {text!r}")


def check_output(path, flag: str = "--out") -> Path:
    """Refuse, before any compute, an output the run could not write at the end:
    a directory, a path under a regular file, or one in a directory where no file can
    be created (probed by creating one)."""
    from daqd.config import ConfigError

    if not str(path).strip():  # Path("") is "." (the current directory)
        raise ConfigError(f"{flag}: an empty file name; give the file to write")
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a directory; give a file name")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: {parent} is a file, not a directory")
    _probe_directory(parent, f"{flag} {path}")
    return path


def _probe_directory(folder: Path, what: str) -> None:
    """Create and remove a temporary file in ``folder``: whether a file can be written
    there (``os.access`` says yes to root everywhere, /proc and read-only mounts included)."""
    import tempfile

    from daqd.config import ConfigError

    try:
        fd, probe = tempfile.mkstemp(prefix=".daqd-probe-", dir=folder)
    except OSError as e:
        reason = "permission denied" if isinstance(e, PermissionError) else (e.strerror or str(e))
        raise ConfigError(f"{what}: cannot create a file in {folder} ({reason})") from None
    os.close(fd)
    os.unlink(probe)


def _identity(path) -> tuple[str, tuple[int, int] | None]:
    """A file's resolved path (symlinks followed) and, where it exists, its device and
    inode (a hard link has another path but the same inode)."""
    real = os.path.realpath(path)
    try:
        st = os.stat(real)
    except OSError:
        return real, None
    return real, (st.st_dev, st.st_ino)


def check_distinct(inputs, outputs, folders=()) -> None:
    """Refuse, before any compute, an output that is an input or another output of
    the same command, or an input inside an output folder (which is emptied): each of
    ``inputs``, ``outputs`` and ``folders`` is a list of (what, path), ``what``
    naming the path in the error (``--out``, ``the checkpoint of --out``); None
    paths are skipped."""
    from daqd.config import ConfigError

    def same(a, b) -> bool:
        return a[0] == b[0] or (a[1] is not None and a[1] == b[1])

    inputs = [(what, path, _identity(path)) for what, path in inputs if path is not None]
    outputs = [(what, path, _identity(path)) for what, path in outputs if path is not None]
    for i, (what, path, ident) in enumerate(outputs):
        for other, other_path, other_ident in inputs + outputs[:i]:
            if same(ident, other_ident):
                raise ConfigError(f"{what} {path} is the same file as {other} {other_path}: "
                                  "an output may not overwrite an input or another output; give another name")
    for what, path in folders:
        if path is None:
            continue
        folder = os.path.realpath(path)
        for other, other_path, (real, _) in inputs:
            if real == folder or real.startswith(folder.rstrip(os.sep) + os.sep):
                raise ConfigError(f"{other} {other_path} lies in {what} {path}, which is replaced as a whole: "
                                  "move it out or give another folder")


def _add_worker_options(p, workers_help: str):
    """--workers (simulator processes) and --threads (torch threads), both bounded by the cores."""
    p.add_argument("--workers", type=_workers, default=1, help=workers_help)
    p.add_argument("--threads", type=_thread_count, default=None,
                   help="torch threads, at most the cores available (default: --workers)")


def _add_config_options(p):
    p.add_argument("--config", metavar="FILE", help="YAML or JSON file with the stage's hyperparameters")
    p.add_argument(
        "--config-json", metavar="JSON",
        help="the stage's hyperparameters as a JSON object (merged over --config); unknown keys are errors",
    )


def _config_inputs(args) -> list:
    return [("--config", getattr(args, "config", None))]


def _threads(n: int):
    import torch

    torch.set_num_threads(max(1, n))


# --- discover ---------------------------------------------------------------------


def cmd_discover(args):
    from daqd.algorithms import get_algorithm
    from daqd.config import ConfigError
    from daqd.experiment import DiscoverStage, discover

    if (args.budget is None) == (args.budget_from is None):
        raise ConfigError("give --budget N or --budget-from TRANSFER.h5" + (", not both" if args.budget else ""))
    stage = DiscoverStage(_stage_config(args))
    budget, budget_from = args.budget, None
    if args.budget_from:
        from daqd.transfer import budget_source

        budget_from = budget_source(args.budget_from)
        budget = budget_from["imagined_size"]
        logging.info("budget from %s: %d evaluations", args.budget_from, budget)
    if get_algorithm(args.algo).model_based:
        _threads(args.threads)
    discover(
        args.task, args.algo, budget, args.seed, args.out, stage=stage, snapshots=args.snapshots,
        workers=args.workers, model_out=args.model_out, progress=not args.no_progress,
        checkpoint_every_s=args.checkpoint_every, budget_from=budget_from,
    )
    print(args.out)


def _checkpoint_files(out) -> list:
    from daqd.checkpoint import store_path
    from daqd.experiment import checkpoint_path

    ckpt = checkpoint_path(out)
    return [("the checkpoint of --out", ckpt), ("the checkpoint's episode store", store_path(ckpt))]


def _discover_files(args):
    outputs = [("--out", args.out), ("--model-out", args.model_out), *_checkpoint_files(args.out)]
    return [("--budget-from", args.budget_from), *_config_inputs(args)], outputs


def _algorithm_help() -> str:
    from daqd.algorithms import ALGORITHMS

    return "; ".join(f"{a.name}: {a.help}" for a in ALGORITHMS.values())


def _add_discover(sub):
    from daqd.algorithms import ALGORITHMS

    p = sub.add_parser(
        "discover",
        help=f"learn a repertoire ({', '.join(a.label for a in ALGORITHMS.values())})",
        description=(
            "Learn a skill repertoire in the pybullet hexapod. Budgets count real (simulator) "
            "evaluations. A killed run started again with the same arguments resumes from its "
            "checkpoint (OUT's stem + .ckpt.h5) and ends with the same file."
        ),
    )
    from daqd.tasks import TASKS

    p.add_argument("--task", choices=list(TASKS), default="omni", help="skill space (default omni)")
    p.add_argument("--algo", choices=list(ALGORITHMS), required=True, help=_algorithm_help())
    p.add_argument("--budget", type=_positive_int, help="real evaluations (e.g. 50000 or 5e4)")
    p.add_argument("--budget-from", metavar="TRANSFER.h5",
                   help="use the imagined archive size stored in a transfer file as the budget (QD (Equivalent)); "
                        "the run file records that transfer (attribute budget_from), which Table I checks")
    p.add_argument("--seed", type=_seed, default=0, help="random seed in [0, 2^63) (default 0)")
    _add_worker_options(p, "simulator processes, at most the cores available (default 1)")
    p.add_argument("--out", required=True, help="run file to write (HDF5, format daqd.run)")
    p.add_argument("--snapshots", type=_int_list, default=[], metavar="N,N,...",
                   help="also store the archive after exactly these many real evaluations, e.g. 5000,50000; "
                        "a snapshot only observes (the run is the same run without it). With --model-out, "
                        "the model in force then: inside a batch the model that chose that batch, at a "
                        "batch's end the model trained after it")
    p.add_argument("--model-out", help="DA-QD only: write the dynamics model here (format daqd.dynamics_model); "
                                        "M-QD and DA-QD runs also keep their prediction records in OUT")
    p.add_argument("--checkpoint-every", type=_seconds, default=60.0, metavar="SECONDS",
                   help="seconds between resume checkpoints (default 60)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_config_options(p)
    p.set_defaults(func=cmd_discover, files=_discover_files)


# --- transfer ---------------------------------------------------------------------


def cmd_transfer(args):
    from daqd.config import from_dict
    from daqd.transfer import TransferStage, transfer

    stage = from_dict(TransferStage, _stage_config(args))
    _threads(args.threads)
    transfer(args.model, args.imagined, args.seed, args.out, stage=stage, workers=args.workers,
             progress=not args.no_progress, checkpoint_every_s=args.checkpoint_every)
    print(args.out)


def _add_transfer(sub):
    p = sub.add_parser(
        "transfer", help="learn a forward-gait repertoire in imagination with a DA-QD model (Table I)",
        description=(
            "Continual skill acquisition (paper §V-C): QD on the forward task purely in imagination with "
            "the frozen omni dynamics model, then every imagined skill, and the 20 lowest-disagreement "
            "skills (20-shot, 0-shot), executed in the simulator. A killed transfer started again with the "
            "same arguments resumes its imagination from its checkpoint (OUT's stem + .ckpt.h5) and ends "
            "with the same file."),
    )
    p.add_argument("--model", required=True, help="dynamics-model file of a DA-QD omni run (daqd.dynamics_model)")
    p.add_argument("--imagined", type=_positive_int, required=True, help="imagined rollouts (paper 1e5)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed in [0, 2^63) (default 0)")
    _add_worker_options(p, "simulator processes for the real evaluations")
    p.add_argument("--out", required=True, help="transfer file to write (daqd.transfer)")
    p.add_argument("--checkpoint-every", type=_seconds, default=60.0, metavar="SECONDS",
                   help="seconds between resume checkpoints of the imagination (default 60)")
    p.add_argument("--no-progress", action="store_true")
    _add_config_options(p)
    p.set_defaults(func=cmd_transfer, files=lambda args: (
        [("--model", args.model), *_config_inputs(args)], [("--out", args.out), *_checkpoint_files(args.out)]))


# --- model-check ------------------------------------------------------------------


def cmd_model_check(args):
    from daqd.model_check import ModelCheckConfig, model_check

    _threads(args.threads)
    model_check(args.model, args.run, args.out, cfg=ModelCheckConfig(offspring=args.offspring),
                workers=args.workers)
    print(args.out)


def _add_model_check(sub):
    p = sub.add_parser(
        "model-check", help="a dynamics model on skills it did not choose: error, amplification, equivariance",
        description=(
            "Breed --offspring genotypes from the run's final archive with the loop's variation (unfiltered), "
            "simulate them, and imagine them with every model snapshot of the model file and the final model. "
            "One CSV row per model: median descriptor error in l (the run's scoring, member 0, members' mean), "
            "the slope of predicted against real displacement (> 1: the model amplifies motion), the rank "
            "correlation of disagreement with error, and how far the model's prediction moves when the start "
            "is shifted by 0.3 m or turned by 90 degrees (a model of the physics: not at all, or turned)."),
    )
    p.add_argument("--model", required=True, help="the run's dynamics-model file (daqd.dynamics_model)")
    p.add_argument("--run", required=True, help="the DA-QD run file the model was learnt in (daqd.run)")
    p.add_argument("--offspring", type=_positive_int, default=300, help="genotypes to check (default 300)")
    _add_worker_options(p, "simulator processes")
    p.add_argument("--out", required=True, help="CSV to write")
    p.set_defaults(func=cmd_model_check, files=lambda args: (
        [("--model", args.model), ("--run", args.run)], [("--out", args.out)]))


# --- navigate ---------------------------------------------------------------------


def cmd_navigate(args):
    from daqd.navigation.rte import navigate

    _threads(1)
    navigate(args.repertoire, damage=args.damage, world=args.world, seed=args.seed, out=args.out,
             config=_stage_config(args), progress=not args.no_progress)
    print(args.out)


def _add_navigate(sub):
    p = sub.add_parser(
        "navigate", help="reach a goal in a maze with RTE (GP + MCTS) and a repertoire (Fig. 5)",
        description="One reset-free RTE trial in pybullet: plan with MCTS over the GP-corrected repertoire, "
                    "execute, observe, update, until the goal, a collision or the action cap.",
    )
    p.add_argument("--repertoire", required=True, metavar="RUN.h5[:EVALS]",
                   help="run file, optionally with the snapshot's evaluation count (e.g. qd/run.h5:50000)")
    p.add_argument("--damage", default="none", help="'none' or the index (0-5) of the leg to remove")
    p.add_argument("--world", choices=["sim", "reality-gap"], default="sim",
                   help="the discovery simulator, or one with perturbed physics standing in for the real robot")
    p.add_argument("--seed", type=_seed, default=0, help="random seed in [0, 2^63) (default 0)")
    p.add_argument("--out", required=True, help="trial file to write (daqd.navigation_trial)")
    p.add_argument("--no-progress", action="store_true")
    _add_config_options(p)
    p.set_defaults(func=cmd_navigate, files=lambda args: (
        [("--repertoire", _spec_file(args.repertoire)), *_config_inputs(args)], [("--out", args.out)]))


# --- aggregate / plot -------------------------------------------------------------


def _spec_file(spec):
    """The file of ``RUN.h5[:EVALS]``."""
    from daqd.h5 import parse_spec

    return None if spec is None else parse_spec(spec)[0]


def _each(flag: str, paths) -> list:
    return [(flag, p) for p in paths or ()]


def _aggregate_files(args):
    from daqd.aggregate import written_files

    if args.table == "table1":
        inputs = _each("--transfer", args.transfer) + _each("--qd-equivalent", args.qd_equivalent) + \
            _each("--qd-upper", args.qd_upper)
    else:
        inputs = _each("--" + TABLES[args.table][1], getattr(args, TABLES[args.table][1]))
    out, *beside = written_files(args.table, args.out)
    return inputs, [("--out", out)] + [("the table written beside --out", p) for p in beside]


#: table -> (writer in daqd.aggregate, the option naming its inputs); Table I apart
TABLES = {"sample-efficiency": ("write_sample_efficiency", "runs"),
          "sample-efficiency-ratio": ("write_sample_efficiency_ratio", "runs"),
          "navigation": ("write_navigation", "trials")}


def cmd_aggregate(args):
    from daqd import aggregate

    if args.table == "table1":
        print(aggregate.write_table1(args.transfer, args.qd_equivalent, args.qd_upper, args.out).to_string(index=False))
    else:
        writer, inputs = TABLES[args.table]
        getattr(aggregate, writer)(getattr(args, inputs), args.out)
        # the Markdown summary written beside the CSV: what the README quotes
        print(Path(args.out).with_suffix(".md").read_text())
    print(args.out)


def _add_aggregate(sub):
    p = sub.add_parser("aggregate", help="turn artefacts into the paper's tables (CSV)")
    t = p.add_subparsers(dest="table", required=True, metavar="TABLE")
    a = t.add_parser("table1", help="Table I from transfer files and forward QD runs (also writes .md and _long.csv)")
    a.add_argument("--transfer", nargs="+", required=True, metavar="TRANSFER.h5")
    a.add_argument("--qd-equivalent", nargs="+", required=True, metavar="RUN.h5")
    a.add_argument("--qd-upper", nargs="+", required=True, metavar="RUN.h5")
    a.add_argument("--out", required=True)
    a = t.add_parser("sample-efficiency", help="Fig. 3 curves: median and quartiles over seeds per algorithm "
                     "(also writes _final.csv, and .md: size / QD-score at every algorithm's budget)")
    a.add_argument("--runs", nargs="+", required=True, metavar="RUN.h5")
    a.add_argument("--out", required=True)
    a = t.add_parser("sample-efficiency-ratio",
                     help="for each M-QD/DA-QD run: real evaluations QD (same seed) needs to match it, / its budget "
                     "(also writes .md)")
    a.add_argument("--runs", nargs="+", required=True, metavar="RUN.h5",
                   help="the model-based runs and the QD runs of the same seeds")
    a.add_argument("--out", required=True)
    a = t.add_parser("navigation", help="one row per navigation trial (also writes .md: Fig. 5 as a table)")
    a.add_argument("--trials", nargs="+", required=True, metavar="TRIAL.h5")
    a.add_argument("--out", required=True)
    p.set_defaults(func=cmd_aggregate, files=_aggregate_files)


#: figure -> (function in daqd.plots, the option naming its input)
FIGURES = {"sample-efficiency": ("sample_efficiency", "csv"), "repertoire": ("repertoire", "run"),
           "navigation": ("navigation", "csv"), "model-accuracy": ("model_accuracy", "runs"),
           "navigation-paths": ("navigation_paths", "csv"), "model-check": ("model_check", "csvs")}


def cmd_plot(args):
    from daqd import plots

    draw, source = FIGURES[args.figure]
    plots.check_figure_path(args.out)  # before drawing
    getattr(plots, draw)(getattr(args, source), args.out)
    print(args.out)


def _plot_files(args):
    source = FIGURES[args.figure][1]
    paths = getattr(args, source)
    paths = [_spec_file(p) for p in (paths if isinstance(paths, list) else [paths])]
    return _each("--" + source, paths), [("--out", args.out)]


def _add_plot(sub):
    p = sub.add_parser("plot", help="draw the paper's figures (PNG)")
    f = p.add_subparsers(dest="figure", required=True, metavar="FIGURE")
    a = f.add_parser("sample-efficiency", help="Fig. 3B/C from results/sample_efficiency.csv")
    a.add_argument("--csv", required=True)
    a.add_argument("--out", required=True)
    a = f.add_parser("repertoire", help="Fig. 3A: one omni repertoire's final positions and headings")
    a.add_argument("--run", required=True, metavar="RUN.h5[:EVALS]")
    a.add_argument("--out", required=True)
    a = f.add_parser("navigation", help="Fig. 5 box plots from results/navigation.csv")
    a.add_argument("--csv", required=True)
    a.add_argument("--out", required=True)
    a = f.add_parser("model-accuracy", help="predicted vs real outcomes of model-chosen skills, error per training call")
    a.add_argument("--runs", nargs="+", required=True, metavar="RUN.h5",
                   help="M-QD / DA-QD run files (the first of each algorithm gives the arrow panels)")
    a.add_argument("--out", required=True)
    a = f.add_parser("model-check", help="error on unselected skills against evaluations seen (daqd model-check)")
    a.add_argument("--csvs", nargs="+", required=True, metavar="CHECK.csv", help="daqd model-check outputs")
    a.add_argument("--out", required=True)
    a = f.add_parser("navigation-paths", help="Fig. 5B: each repertoire's median trial drawn in the maze")
    a.add_argument("--csv", required=True, help="results/navigation.csv (its `source` column names the trial files)")
    a.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plot, files=_plot_files)


# --- inspect ----------------------------------------------------------------------


def cmd_inspect(args):
    from daqd.inspect import describe, render

    info = describe(args.file)
    print(json.dumps(info, indent=2, allow_nan=False) if args.json else render(info))


def _add_inspect(sub):
    p = sub.add_parser("inspect", help="describe a daqd HDF5 file",
                       description="Show what a daqd file holds: format, config, archive, snapshots, metrics, model.")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=cmd_inspect)


# --- render -----------------------------------------------------------------------


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (e.g. 320x240), got {text!r}") from None


def cmd_render(args):
    from daqd.config import from_dict
    from daqd.render import RenderConfig, render

    data = _stage_config(args)
    for key in ("camera", "fps", "count"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    if args.size is not None:
        data["width"], data["height"] = args.size
    config = from_dict(RenderConfig, data, "render")
    if args.index is not None and args.count is not None:
        raise ValueError("give --index or --count, not both")
    done = render(args.file, args.out, config, indices=args.index, damage=args.damage, world=args.world,
                  repertoire=args.repertoire, progress=not args.no_progress)
    what = f"skills {done['indices']}" if done["kind"] == "skills" else "navigation replay"
    print(f"{args.out}: {what}, {done['frames']} frames")


def _add_render(sub):
    p = sub.add_parser(
        "render", help="animate skills of a run file, or replay a navigation trial",
        description=(
            "RUN.h5[:EVALS]: replay chosen skills in pybullet (CPU renderer, no display) as a GIF, or MP4 "
            "where imageio-ffmpeg is installed; by default the best skill and the skills farthest apart "
            "in descriptor space, side by side. TRIAL.h5: a top view of the trial, one frame per action "
            "(maze, executed path, measured pose, contacts, goal; with --repertoire also the GP's "
            "prediction for each action)."))
    p.add_argument("file", metavar="FILE", help="a run file (RUN.h5 or RUN.h5:EVALS) or a navigation trial file")
    p.add_argument("--out", required=True, help="the animation to write (.gif or .mp4)")
    p.add_argument("--index", type=_nonnegative_int, nargs="+", metavar="I",
                   help="archive indices of the skills to draw (default: see --count)")
    p.add_argument("--count", type=_positive_int, help="how many skills: the best, then the farthest apart (default 4)")
    p.add_argument("--camera", choices=["follow", "fixed"], help="follow the base (default) or a fixed top view")
    p.add_argument("--size", type=_size, metavar="WxH", help="frame size in pixels (default 320x240)")
    p.add_argument("--fps", type=_positive_int, help="frames per second (default 20)")
    p.add_argument("--damage", default=None, help="'none' or the index (0-5) of a leg to remove, as in navigate")
    p.add_argument("--world", choices=["sim", "reality-gap"], default="sim", help="as in navigate")
    p.add_argument("--repertoire", metavar="RUN.h5[:EVALS]",
                   help="with a trial file: the repertoire it ran with, to draw the GP's predictions")
    p.add_argument("--no-progress", action="store_true")
    _add_config_options(p)
    p.set_defaults(func=cmd_render, files=lambda args: (
        [("FILE", _spec_file(args.file)), ("--repertoire", _spec_file(args.repertoire)), *_config_inputs(args)],
        [("--out", args.out)]))


# --- reference --------------------------------------------------------------------


def cmd_reference(args):
    from daqd.reference import quoted_tables, write_reference

    written = write_reference(
        args.results, args.folder, configs=args.config, benchmarks=args.benchmarks,
        command=args.command_line, wall_time_s=args.wall_time, rev=args.commit, readme=args.readme,
    )
    print(f"{args.folder}: {len(written)} files")
    if args.readme:
        filled = quoted_tables(Path(args.readme).read_text(encoding="utf-8"))
        print(f"{args.readme}: filled {', '.join(filled) or 'no marked table'}")


def _add_reference(sub):
    p = sub.add_parser(
        "reference", help="copy a finished run's tables and figures, with their provenance",
        description=(
            "Copy RESULTS' tables and figures (*.csv, *.md, figures/*.png; never HDF5) into OUT, "
            "with the configuration files, the time of every Snakemake job (BENCHMARKS/**/*.tsv) "
            "and PROVENANCE.md (commit, uncommitted changes, machine, command). OUT is replaced "
            "as a whole: it must be empty, absent, or an earlier reference."))
    p.add_argument("--results", default="results", help="the pipeline's results folder (default results)")
    # dest is not `out`: main() checks --out as a file to write, this one is a folder
    p.add_argument("--out", dest="folder", default="results/reference",
                   help="the reference folder (default results/reference)")
    p.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="a configuration file the run used (repeat for --configfile overlays)")
    p.add_argument("--benchmarks", default="benchmarks", help="Snakemake's benchmark folder (default benchmarks)")
    p.add_argument("--command-line", metavar="TEXT", help="the command that made the results, as run")
    p.add_argument("--wall-time", type=_seconds, metavar="SECONDS", help="its wall time")
    p.add_argument("--commit", default="HEAD", metavar="REV",
                   help="the commit the run was made at, if later commits came since (default HEAD); "
                        "pipeline files changed between it and HEAD are named")
    p.add_argument("--readme", metavar="FILE",
                   help="also copy the new tables into FILE's blocks between '<!-- reference table: NAME.md -->' "
                        "and '<!-- end reference table -->' (checked before anything is written)")
    p.set_defaults(func=cmd_reference, files=lambda args: (
        [*_each("--config", args.config), ("--readme", args.readme), ("--benchmarks", args.benchmarks)],
        [], [("--out", args.folder)]))


# --- bench ------------------------------------------------------------------------

BENCHES = ("sim", "archive", "imagine", "plan", "checkpoint")


def cmd_bench(args):
    import importlib

    module = importlib.import_module(f"daqd.benchmarks.{args.what}")
    result = module.run()
    if args.json:
        print(json.dumps(result, default=float))
    else:
        width = max(map(len, result))
        for k, v in result.items():
            print(f"{k:<{width}}  {v}")


def _add_bench(sub):
    p = sub.add_parser("bench", help="measure a speed against its ceiling",
                       description=(
                           "sim: evaluations/s vs time inside stepSimulation; archive: insertions/s; "
                           "imagine: imagined evaluations/s vs a bare batched matmul loop; "
                           "plan: MCTS seconds per real action at the paper's settings."))
    p.add_argument("what", choices=BENCHES)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    from daqd import __version__

    parser = argparse.ArgumentParser(
        prog="daqd",
        description="Dynamics-Aware Quality-Diversity (Lim et al., ICRA 2022): the pipeline's stages.",
    )
    parser.add_argument("--version", action="version", version=f"daqd {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error (also: environment variable DAQD_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


_SUBCOMMANDS = [_add_discover, _add_transfer, _add_model_check, _add_navigate, _add_aggregate, _add_plot, _add_inspect, _add_render, _add_reference, _add_bench]


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if getattr(args, "threads", "absent") is None:
        args.threads = getattr(args, "workers", 1)
    from daqd.config import ConfigError
    from daqd.h5 import FormatError

    debug = args.debug or os.environ.get("DAQD_DEBUG", "") not in ("", "0")
    try:
        for flag in ("out", "model_out"):
            if getattr(args, flag, None) is not None:
                check_output(args.out if flag == "out" else args.model_out, "--" + flag.replace("_", "-"))
        if hasattr(args, "files"):
            check_distinct(*args.files(args))
        args.func(args)
    except (ConfigError, FormatError, OSError, ValueError, KeyError, RuntimeError, TypeError) as e:
        if debug:
            raise
        print(f"daqd {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    return 0


def _one_line(e: BaseException) -> str:
    """An error as one line: a multi-line message (a worker's traceback) keeps its
    first and last lines; --debug shows everything."""
    if isinstance(e, KeyError):
        text = f"missing {e.args[0]!r}" if e.args else "missing key"
    elif isinstance(e, OSError) and e.filename is not None:
        text = f"{e.filename}: {e.strerror or e}"
    else:
        text = str(e) or type(e).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if len(lines) > 1:
        text = f"{lines[0]} ... {lines[-1]} (--debug shows the rest)"
    return text


if __name__ == "__main__":
    sys.exit(main())
