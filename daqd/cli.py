"""The ``daqd`` command: one subcommand per pipeline stage, plus inspect and bench.

A thin layer: it parses arguments, refuses outputs that could not be written (or would
overwrite an input) before any compute, and calls the package. What a stage runs with
is settled in the package (``daqd.stage_config``: the config file and JSON merged, the
budget resolved), so the run does not depend on this file. Every stage takes its whole
hyperparameter subtree as JSON (``--config-json``) or as a YAML/JSON file
(``--config``), so Snakemake's ``params:`` reach it unchanged; unknown keys are errors
that name the key.

Errors: a :class:`daqd.errors.DaqdError` (bad input) or an ``OSError`` naming a file
(missing, unreadable, a full disk) prints one line and exits 2; anything else is a bug
in daqd and shows its traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from pathlib import Path

from daqd.errors import DaqdError, WorkerDied
from daqd.stage_config import stage_config
from daqd.repertoires import NOMINAL_WORLD, WORLDS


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


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (e.g. 320x240), got {text!r}") from None


# --- options: each declared once, listed in order by every stage that has it -----------
#
# Not argparse's ``parents=``: a parent's options come first in every usage line and
# help (reordering them all), and its Action objects are shared, so a stage could not
# say what its own --out is.


def _spec_file(spec):
    """The file of ``RUN.h5[:EVALS]``."""
    from daqd.h5 import parse_spec

    return None if spec is None else parse_spec(spec)[0]


class Option:
    """One ``add_argument`` call, and what the path it names is to the checks run
    before any compute: ``role`` "in" (read), "out" (written: must be writable and no
    input or other output) or "folder" (replaced as a whole: may hold no input);
    ``spec`` for a ``RUN.h5[:EVALS]`` value. Calling it gives a copy with some keyword
    arguments changed (a stage's own help for a shared option)."""

    def __init__(self, *flags: str, role: str | None = None, spec: bool = False, **kwargs):
        self.flags, self.role, self.spec, self.kwargs = flags, role, spec, kwargs

    def __call__(self, **changes) -> "Option":
        return Option(*self.flags, role=self.role, spec=self.spec, **{**self.kwargs, **changes})

    @property
    def dest(self) -> str:
        return self.kwargs.get("dest") or self.flags[-1].lstrip("-").replace("-", "_")

    @property
    def name(self) -> str:
        """How the errors name it: the flag, or a positional's metavar."""
        return self.flags[0] if self.flags[0].startswith("-") else self.kwargs.get("metavar", self.flags[0])

    def add_to(self, parser) -> None:
        parser.add_argument(*self.flags, **self.kwargs)

    def paths(self, args) -> list[tuple[str, object]]:
        value = getattr(args, self.dest, None)
        values = value if isinstance(value, list) else [value]
        return [(self.name, _spec_file(v) if self.spec else v) for v in values if v is not None]


SEED = Option("--seed", type=_seed, default=0, help="random seed in [0, 2^63) (default 0)")
OUT = Option("--out", required=True, role="out")
NO_PROGRESS = Option("--no-progress", action="store_true", help="no progress bar")
CONFIG = (
    Option("--config", metavar="FILE", role="in", help="YAML or JSON file with the stage's hyperparameters"),
    Option("--config-json", metavar="JSON",
           help="the stage's hyperparameters as a JSON object (merged over --config); unknown keys are errors"),
)
DAMAGE = Option("--damage", default="none", help="'none' or the index (0-5) of the leg to remove")
WORLD = Option("--world", choices=list(WORLDS), default=NOMINAL_WORLD,
               help="the discovery simulator, or one with perturbed physics standing in for the real robot")


def _worker_options(workers_help: str) -> tuple[Option, Option]:
    """--workers (simulator processes) and --threads (torch threads), both bounded by the cores."""
    return (Option("--workers", type=_workers, default=1, help=workers_help),
            Option("--threads", type=_thread_count, default=None,
                   help="torch threads, at most the cores available (default: --workers)"))


def _stage(sub, name: str, options, func, *, extra_files=None, **parser_kwargs):
    """Subcommand ``name`` with ``options`` in this order; ``extra_files(args)`` gives
    (inputs, outputs) the options do not name (files written beside --out)."""
    p = sub.add_parser(name, **parser_kwargs)
    options = [o for group in options for o in (group if isinstance(group, tuple) else (group,))]
    for option in options:
        option.add_to(p)
    p.set_defaults(func=func, options=options, extra_files=extra_files)
    return p


def _named(args, role: str) -> list[tuple[str, object]]:
    """The paths the parsed command's options of ``role`` name, as (what, path)."""
    return [p for o in getattr(args, "options", []) if o.role == role for p in o.paths(args)]


def _stage_config(args) -> dict:
    return stage_config(getattr(args, "config", None), getattr(args, "config_json", None))


def _threads(n: int):
    import torch

    torch.set_num_threads(max(1, n))


# --- discover ---------------------------------------------------------------------


def cmd_discover(args):
    from daqd.algorithms import get_algorithm
    from daqd.experiment import DiscoverStage, discover
    from daqd.stage_config import resolve_budget

    budget = resolve_budget(args.budget, args.budget_from, args.snapshots)
    stage = DiscoverStage(_stage_config(args))
    if budget.source is not None:
        logging.info("budget from %s: %d evaluations", args.budget_from, budget.evaluations)
    if get_algorithm(args.algo).model_based:
        _threads(args.threads)
    discover(
        args.task, args.algo, budget.evaluations, args.seed, args.out, stage=stage, snapshots=args.snapshots,
        workers=args.workers, model_out=args.model_out, progress=not args.no_progress,
        checkpoint_every_s=args.checkpoint_every, budget_from=budget.source,
    )
    print(args.out)


def _checkpoint_files(out) -> list:
    """The checkpoint's two files beside output ``out`` (outputs too: no input may be one)."""
    from daqd.checkpoint import store_path
    from daqd.experiment import checkpoint_path

    ckpt = checkpoint_path(out)
    return [("the checkpoint of --out", ckpt), ("the checkpoint's episode store", store_path(ckpt))]


def _checkpoint_outputs(args):
    """extra_files of a stage that checkpoints beside --out: no inputs, the two files."""
    return [], _checkpoint_files(args.out)


def _algorithm_help() -> str:
    from daqd.algorithms import ALGORITHMS

    return "; ".join(f"{a.name}: {a.help}" for a in ALGORITHMS.values())


def _add_discover(sub):
    from daqd.algorithms import ALGORITHMS
    from daqd.tasks import TASKS

    _stage(sub, "discover", [
        Option("--task", choices=list(TASKS), default="omni", help="skill space (default omni)"),
        Option("--algo", choices=list(ALGORITHMS), required=True, help=_algorithm_help()),
        Option("--budget", type=_positive_int, help="real evaluations (e.g. 50000 or 5e4)"),
        Option("--budget-from", metavar="TRANSFER.h5", role="in",
               help="use the imagined archive size stored in a transfer file as the budget (QD (Equivalent)); "
                    "the run file records that transfer (attribute budget_from), which Table I checks"),
        SEED,
        _worker_options("simulator processes, at most the cores available (default 1)"),
        OUT(help="run file to write (HDF5, format daqd.run)"),
        Option("--snapshots", type=_int_list, default=[], metavar="N,N,...",
               help="also store the archive after exactly these many real evaluations, e.g. 5000,50000; "
                    "a snapshot only observes (the run is the same run without it). With --model-out, "
                    "the model in force then: inside a batch the model that chose that batch, at a "
                    "batch's end the model trained after it"),
        Option("--model-out", role="out",
               help="model-based algorithms only: write the model here (DA-QD: format "
                    "daqd.dynamics_model; M-QD: daqd.direct_model); "
                    "M-QD and DA-QD runs also keep their prediction records in OUT"),
        Option("--checkpoint-every", type=_seconds, default=60.0, metavar="SECONDS",
               help="seconds between resume checkpoints (default 60)"),
        NO_PROGRESS,
        CONFIG,
    ], cmd_discover, extra_files=_checkpoint_outputs,
        help=f"learn a repertoire ({', '.join(a.label for a in ALGORITHMS.values())})",
        description=(
            "Learn a skill repertoire in the pybullet hexapod. Budgets count real (simulator) "
            "evaluations. A killed run started again with the same arguments resumes from its "
            "checkpoint (OUT's stem + .ckpt.h5) and ends with the same file."
        ))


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
    _stage(sub, "transfer", [
        Option("--model", required=True, role="in",
               help="dynamics-model file of a DA-QD omni run (daqd.dynamics_model)"),
        Option("--imagined", type=_positive_int, required=True, help="imagined rollouts (paper 1e5)"),
        SEED,
        _worker_options("simulator processes for the real evaluations"),
        OUT(help="transfer file to write (daqd.transfer)"),
        Option("--checkpoint-every", type=_seconds, default=60.0, metavar="SECONDS",
               help="seconds between resume checkpoints of the imagination (default 60)"),
        NO_PROGRESS,
        CONFIG,
    ], cmd_transfer, extra_files=_checkpoint_outputs,
        help="learn a forward-gait repertoire in imagination with a DA-QD model (Table I)",
        description=(
            "Continual skill acquisition (paper §V-C): QD on the forward task purely in imagination with "
            "the frozen omni dynamics model, then every imagined skill, and the few_shot lowest-disagreement "
            "skills (default 20, the paper's 20-shot) and the best of them by imagined return (0-shot), "
            "executed in the simulator. A killed transfer started again with the same arguments resumes its "
            "imagination from its checkpoint (OUT's stem + .ckpt.h5) and ends with the same file."))


# --- model-check ------------------------------------------------------------------


def cmd_model_check(args):
    from daqd.model_check import ModelCheckConfig, model_check

    _threads(args.threads)
    model_check(args.model, args.run, args.out, cfg=ModelCheckConfig(offspring=args.offspring),
                workers=args.workers)
    print(args.out)


def _add_model_check(sub):
    _stage(sub, "model-check", [
        Option("--model", required=True, role="in",
               help="the run's model file (daqd.dynamics_model, or M-QD's daqd.direct_model)"),
        Option("--run", required=True, role="in", help="the DA-QD or M-QD run file the model was learnt in (daqd.run)"),
        Option("--offspring", type=_positive_int, default=300, help="genotypes to check (default 300)"),
        _worker_options("simulator processes"),
        OUT(help="CSV to write"),
    ], cmd_model_check,
        help="a dynamics model on skills it did not choose: error, amplification, equivariance",
        description=(
            "Breed --offspring genotypes from the run's final archive with the loop's variation (unfiltered), "
            "simulate them, and imagine them with every model snapshot of the model file and the final model. "
            "One CSV row per model: median descriptor error in l (the run's scoring, member 0, members' mean), "
            "the slope of predicted against real displacement (> 1: the model amplifies motion), the rank "
            "correlation of disagreement with error, and how far the model's prediction moves when the start "
            "is shifted by 0.3 m or turned by 90 degrees (a model of the physics: not at all, or turned)."))


# --- navigate ---------------------------------------------------------------------


def cmd_navigate(args):
    from daqd.navigation.rte import navigate

    # (no torch thread setting: a trial never imports torch, whose import alone is ~2 s a job)
    navigate(args.repertoire, damage=args.damage, world=args.world, seed=args.seed, out=args.out,
             config=_stage_config(args), progress=not args.no_progress)
    print(args.out)


def _add_navigate(sub):
    _stage(sub, "navigate", [
        Option("--repertoire", required=True, metavar="RUN.h5[:EVALS]", role="in", spec=True,
               help="run file, optionally with the snapshot's evaluation count (e.g. qd/run.h5:50000)"),
        DAMAGE,
        WORLD,
        SEED,
        OUT(help="trial file to write (daqd.navigation_trial)"),
        NO_PROGRESS,
        CONFIG,
    ], cmd_navigate,
        help="reach a goal in a maze with RTE (GP + MCTS) and a repertoire (Fig. 5)",
        description="One reset-free RTE trial in pybullet: plan with MCTS over the GP-corrected repertoire, "
                    "execute, observe, update, until the goal, a collision or the action cap.")


# --- aggregate / plot -------------------------------------------------------------


def _inputs(flag: str, metavar: str, **kwargs) -> Option:
    return Option(flag, nargs="+", required=True, metavar=metavar, role="in", **kwargs)


#: table -> (writer in daqd.aggregate, help, its input options in the writer's order)
TABLES = {
    "table1": ("write_table1", "Table I from transfer files and forward QD runs (also writes .md and _long.csv)",
               [_inputs("--transfer", "TRANSFER.h5"), _inputs("--qd-equivalent", "RUN.h5"),
                _inputs("--qd-upper", "RUN.h5")]),
    "sample-efficiency": ("write_sample_efficiency",
                          "Fig. 3 curves: median and quartiles over seeds per algorithm "
                          "(also writes _final.csv, and .md: size / QD-score at every algorithm's budget)",
                          [_inputs("--runs", "RUN.h5")]),
    "sample-efficiency-ratio": ("write_sample_efficiency_ratio",
                                "for each M-QD/DA-QD run: real evaluations QD (same seed) needs to match it, "
                                "/ its budget (also writes .md)",
                                [_inputs("--runs", "RUN.h5",
                                         help="the model-based runs and the QD runs of the same seeds")]),
    "navigation": ("write_navigation", "one row per navigation trial (also writes .md: Fig. 5 as a table)",
                   [_inputs("--trials", "TRIAL.h5")]),
}


def cmd_aggregate(args):
    from daqd import aggregate

    writer, _, inputs = TABLES[args.table]
    table = getattr(aggregate, writer)(*[getattr(args, o.dest) for o in inputs], args.out)
    if args.table == "table1":
        print(table.to_string(index=False))
    else:
        # the Markdown summary written beside the CSV: what the README quotes
        print(Path(args.out).with_suffix(".md").read_text())
    print(args.out)


def _beside_out(args):
    from daqd.aggregate import written_files

    _, *beside = written_files(args.table, args.out)
    return [], [("the table written beside --out", p) for p in beside]


def _add_aggregate(sub):
    p = sub.add_parser("aggregate", help="turn artefacts into the paper's tables (CSV)")
    t = p.add_subparsers(dest="table", required=True, metavar="TABLE")
    for name, (_, help_text, inputs) in TABLES.items():
        _stage(t, name, [*inputs, OUT], cmd_aggregate, extra_files=_beside_out, help=help_text)


#: figure -> (function in daqd.plots, help, the option naming its input)
FIGURES = {
    "sample-efficiency": ("sample_efficiency", "Fig. 3B/C from results/sample_efficiency.csv",
                          Option("--csv", required=True, role="in")),
    "repertoire": ("repertoire", "Fig. 3A: one omni repertoire's final positions and headings",
                   Option("--run", required=True, metavar="RUN.h5[:EVALS]", role="in", spec=True)),
    "navigation": ("navigation", "Fig. 5 box plots from results/navigation.csv",
                   Option("--csv", required=True, role="in")),
    "model-accuracy": ("model_accuracy",
                       "predicted vs real outcomes of model-chosen skills, error per training call",
                       _inputs("--runs", "RUN.h5",
                               help="M-QD / DA-QD run files (the first of each algorithm gives the arrow panels)")),
    "model-check": ("model_check", "error on unselected skills against evaluations seen (daqd model-check)",
                    _inputs("--csvs", "CHECK.csv", help="daqd model-check outputs")),
    "navigation-paths": ("navigation_paths", "Fig. 5B: each repertoire's median trial drawn in the maze",
                         Option("--csv", required=True, role="in",
                                help="results/navigation.csv (its `source` column names the trial files)")),
}


def cmd_plot(args):
    from daqd import plots

    draw, _, source = FIGURES[args.figure]
    plots.check_figure_path(args.out)  # before drawing
    getattr(plots, draw)(getattr(args, source.dest), args.out)
    print(args.out)


def _add_plot(sub):
    p = sub.add_parser("plot", help="draw the paper's figures (PNG)")
    f = p.add_subparsers(dest="figure", required=True, metavar="FIGURE")
    # in the order the help has always listed them
    for name in ("sample-efficiency", "repertoire", "navigation", "model-accuracy", "model-check",
                 "navigation-paths"):
        _, help_text, source = FIGURES[name]
        _stage(f, name, [source, OUT], cmd_plot, help=help_text)


# --- inspect ----------------------------------------------------------------------


def cmd_inspect(args):
    from daqd.inspect import describe, render

    info = describe(args.file)
    print(json.dumps(info, indent=2, allow_nan=False) if args.json else render(info))


def _add_inspect(sub):
    _stage(sub, "inspect", [
        Option("file", role="in"),
        Option("--json", action="store_true", help="print one JSON object instead of text"),
    ], cmd_inspect, help="describe a daqd HDF5 file",
        description="Show what a daqd file holds: format, config, archive, snapshots, metrics, model.")


# --- render -----------------------------------------------------------------------


def cmd_render(args):
    from daqd.config import ConfigError, from_dict
    from daqd.render import RenderConfig, render

    data = _stage_config(args)
    for key in ("camera", "count"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    config = from_dict(RenderConfig, data, "render")
    if args.index is not None and args.count is not None:
        raise ConfigError("give --index or --count, not both")
    # --size and --fps: of the skills or of the replay, whichever FILE gives
    done = render(args.file, args.out, config, indices=args.index, damage=args.damage, world=args.world,
                  repertoire=args.repertoire, progress=not args.no_progress, size=args.size, fps=args.fps)
    what = f"skills {done['indices']}" if done["kind"] == "skills" else "navigation replay"
    print(f"{args.out}: {what}, {done['frames']} frames")


def _add_render(sub):
    _stage(sub, "render", [
        Option("file", metavar="FILE", role="in", spec=True,
               help="a run file (RUN.h5 or RUN.h5:EVALS) or a navigation trial file"),
        OUT(help="the animation to write (.gif or .mp4)"),
        Option("--index", type=_nonnegative_int, nargs="+", metavar="I",
               help="archive indices of the skills to draw (default: see --count)"),
        Option("--count", type=_positive_int, help="how many skills: the best, then the farthest apart (default 4)"),
        Option("--camera", choices=["follow", "fixed"], help="follow the base (default) or a fixed top view"),
        Option("--size", type=_size, metavar="WxH",
               help="frame size in pixels (default 320x240; a replay: 480 wide, the maze's aspect)"),
        Option("--fps", type=_positive_int, help="frames per second (default 20; a replay: 4, one action a frame)"),
        DAMAGE(default=None, help="'none' or the index (0-5) of a leg to remove, as in navigate"),
        WORLD(help="as in navigate"),
        Option("--repertoire", metavar="RUN.h5[:EVALS]", role="in", spec=True,
               help="with a trial file: the repertoire it ran with, to draw the GP's predictions"),
        NO_PROGRESS,
        CONFIG,
    ], cmd_render,
        help="animate skills of a run file, or replay a navigation trial",
        description=(
            "RUN.h5[:EVALS]: replay chosen skills in pybullet (CPU renderer, no display) as a GIF, or MP4 "
            "where imageio-ffmpeg is installed; by default the best skill and the skills farthest apart "
            "in descriptor space, side by side. TRIAL.h5: a top view of the trial, one frame per action "
            "(maze, executed path, measured pose, contacts, goal; with --repertoire also the GP's "
            "prediction for each action)."))


# --- reference --------------------------------------------------------------------


def cmd_reference(args):
    from daqd.reference import quoted_tables, write_reference

    docs = _reference_docs(args)
    written = write_reference(
        args.results, args.folder, configs=args.config, benchmarks=args.benchmarks,
        command=args.command_line, wall_time_s=args.wall_time, rev=args.commit, documents=docs,
    )
    print(f"{args.folder}: {len(written)} files")
    for document in docs:
        filled = dict.fromkeys(quoted_tables(Path(document).read_text(encoding="utf-8")))
        print(f"{document}: filled {', '.join(filled) or 'no marked block'}")


def _reference_docs(args) -> list:
    """--docs FILE...; a bare --docs: the repository's documents that quote the reference."""
    from daqd.reference import documents

    if args.docs is None:
        return []
    return list(args.docs) if args.docs else documents(".")


def _add_reference(sub):
    _stage(sub, "reference", [
        Option("--results", default="results", help="the pipeline's results folder (default results)"),
        # a folder, not a file to write: dest is not `out`, and its role is "folder"
        Option("--out", dest="folder", default="results/reference", role="folder",
               help="the reference folder (default results/reference)"),
        Option("--config", action="append", default=[], metavar="FILE", role="in",
               help="a configuration file the run used (repeat for --configfile overlays)"),
        Option("--benchmarks", default="benchmarks", role="in",
               help="Snakemake's benchmark folder (default benchmarks)"),
        Option("--command-line", metavar="TEXT", help="the command that made the results, as run"),
        Option("--wall-time", type=_seconds, metavar="SECONDS", help="its wall time"),
        Option("--commit", default="HEAD", metavar="REV",
               help="the commit the run was made at, if later commits came since (default HEAD); "
                    "pipeline files changed between it and HEAD are named"),
        # --readme: the option's name while README.md held every copy; its files are inputs
        # (extra_files), since a bare --docs means the repository's documents
        Option("--docs", "--readme", dest="docs", nargs="*", metavar="FILE",
               help="also copy the new tables into the blocks between '<!-- reference table: NAME.md -->' "
                    "and '<!-- end reference table -->' (and the text under them into "
                    "'<!-- reference note: NAME.md -->' blocks) of each FILE; without FILE, of README.md "
                    "and docs/*.md (docs/results.md: the results page). Checked before anything is written"),
    ], cmd_reference, extra_files=lambda args: ([("--docs", d) for d in _reference_docs(args)], []),
        help="copy a finished run's tables and figures, with their provenance",
        description=(
            "Copy RESULTS' tables and figures (*.csv, *.md, figures/*.png, model_check/*/*.csv; never HDF5) into OUT, "
            "with the configuration files, the time of every Snakemake job (BENCHMARKS/**/*.tsv) "
            "and PROVENANCE.md (commit, uncommitted changes, machine, command). OUT is replaced "
            "as a whole: it must be empty, absent, or an earlier reference."))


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
    _stage(sub, "bench", [
        Option("what", choices=BENCHES),
        Option("--json", action="store_true", help="print one JSON object on stdout"),
    ], cmd_bench, help="measure a speed against its ceiling",
        description=(
            "sim: evaluations/s vs time inside stepSimulation; archive: insertions/s; "
            "imagine: imagined evaluations/s vs a bare batched matmul loop; "
            "plan: MCTS seconds per real action at the paper's settings."))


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


def _check_files(args) -> None:
    """Before any compute: every output named writable (first: the names beside it are
    derived from it), and no output an input or another output."""
    outputs = _named(args, "out")
    for what, path in outputs:
        check_output(path, what)
    more_in, derived = args.extra_files(args) if getattr(args, "extra_files", None) else ([], [])
    check_distinct(_named(args, "in") + more_in, outputs + derived, _named(args, "folder"))


def main(argv=None) -> int:
    """Run ``daqd ARGV``.

    Returns:
        0 when the command succeeded; 2 when it was refused: a :class:`DaqdError`
        (bad input) or an ``OSError`` naming a file, reported in one line on stderr;
        1 when a simulator worker died under it (:class:`WorkerDied`, one line too).
        Argument errors exit 2 through argparse's ``SystemExit``. Any other exception
        propagates with its traceback (Python exits 1): it is a bug in daqd, not the
        input's fault. ``--debug`` or ``DAQD_DEBUG=1`` shows the traceback of a
        refusal too.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if getattr(args, "threads", "absent") is None:
        args.threads = getattr(args, "workers", 1)
    debug = args.debug or os.environ.get("DAQD_DEBUG", "") not in ("", "0")
    try:
        _check_files(args)
        args.func(args)
    except (DaqdError, OSError) as e:
        if debug or (not isinstance(e, DaqdError) and e.filename is None):  # an OSError of no file: a bug
            raise
        print(f"daqd {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except WorkerDied as e:
        if debug:
            raise
        resumes = getattr(args, "extra_files", None) is _checkpoint_outputs
        print(f"daqd {args.command}: failed: {e}; "
              + ("rerunning the same command resumes from its last checkpoint, if it wrote one" if resumes
                 else "no output was written; rerun the command"), file=sys.stderr)
        return 1
    return 0


def _one_line(e: BaseException) -> str:
    """An error as one line: a multi-line message keeps its first and last lines;
    --debug shows everything."""
    if isinstance(e, OSError) and e.filename is not None:
        text = f"{e.filename}: {e.strerror or e}"
    else:
        text = str(e) or type(e).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if len(lines) > 1:
        text = f"{lines[0]} ... {lines[-1]} (--debug shows the rest)"
    return text


if __name__ == "__main__":
    sys.exit(main())
