# Helpers shared by the rules: the output paths (written once, here), config lookups,
# the config subtrees each stage receives (the sections the algorithm registry
# daqd.algorithms names), and the daqd sources each stage runs (computed by daqd.stages
# and listed as inputs, so that an edit reruns exactly the stages it affects; see
# notes/workflow.md).

import importlib.util
import json
import re
from pathlib import Path
from types import SimpleNamespace

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from daqd import stages as daqd_stages
from daqd.algorithms import ALGORITHMS, sections_of
from daqd.repertoires import REPERTOIRES, WORLDS


def _validate_config(schema):
    """validate() (which also fills in the schema's defaults), its error cut to the key,
    the value and the schema's check it fails (jsonschema's message quotes the schema of
    the whole section, 1,000 lines for a key at the top level)."""
    from jsonschema.exceptions import ValidationError

    try:
        validate(config, schema)
    except WorkflowError as e:
        cause = e.__context__  # validate() raises its WorkflowError while handling the ValidationError
        if not isinstance(cause, ValidationError):
            raise
        key = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in cause.absolute_path)[1:] or "(top level)"
        check = f"{cause.validator}: {cause.validator_value!r}"
        message = cause.message if len(cause.message) <= 300 else cause.message[:300] + " ..."
        raise WorkflowError(f"Error validating config file: {key}: {message} "
                            f"(schema check {check if len(check) <= 120 else cause.validator})") from None


# before anything below reads the config (validation fills in the defaults)
_validate_config("../schemas/config.schema.yaml")

# Every result path, once. Rules use these patterns as outputs; inputs and targets
# fill them in with expand() or .format().
PATH = SimpleNamespace(
    omni_run="results/discovery/omni/{algo}/seed{seed}/run.h5",
    model="results/discovery/omni/{algo}/seed{seed}/model.h5",
    forward_run="results/discovery/forward/{baseline}/seed{seed}/run.h5",
    transfer="results/transfer/{algo}/seed{seed}/transfer.h5",
    trial="results/navigation/{repertoire}/{damage}/{world}/seed{seed}/trial.h5",
    model_check="results/model_check/{algo}/seed{seed}.csv",
)

SEEDS = [int(s) for s in config["seeds"]]
WORKERS = int(config["workers"])
OMNI_ALGOS = list(config["sample_efficiency"]["algorithms"])
BUDGET = config["sample_efficiency"]["budget"]
# the algorithms whose job also writes a dynamics model (DA-QD: Table I reuses it)
MODEL_WRITERS = [name for name, a in ALGORITHMS.items() if a.writes_model]
# the algorithms whose job writes a model file (the dynamics models, M-QD's direct model)
MODEL_FILES = [name for name, a in ALGORITHMS.items() if a.model_based]
CONTINUAL = config["continual"]
# Table I: a transfer (and its QD (Equivalent)) per dynamics model of Fig. 3, the
# authors' DA-QD when Fig. 3 lists none
TABLE1_MODELS = [a for a in OMNI_ALGOS if ALGORITHMS[a].writes_model] or ["daqd"]
NAV = config["navigation"]
NAV_REPERTOIRES = list(NAV["repertoires"])
NAV_DAMAGES = [str(d) for d in NAV["damages"]]
NAV_WORLDS = list(NAV["worlds"])
# the omni runs the listed repertoire kinds are read from (daqd.repertoires)
NAV_ALGOS = sorted({REPERTOIRES[r].algorithm for r in NAV_REPERTOIRES})
# B of the kinds that are a snapshot ("at_b"; QD@B: of the long omni QD run, not another run)
QD_SNAPSHOT = int(NAV["qd_snapshot"] or BUDGET.get("daqd", 0))
# the seed whose runs the single-seed figures draw (repertoire map, skill sheet, replays)
FIGURE_SEED = int(config["sample_efficiency"]["repertoire_figure"]["seed"])
# the model-based algorithms of Fig. 3 (M-QD, the DA-QDs): the ratio, the model-accuracy
# figure, and daqd model-check of each model at these counts (and at its end)
MODEL_CHECK = config["model_check"]
MODEL_BASED = [a for a in OMNI_ALGOS if ALGORITHMS[a].model_based]


def _check_config():
    """Cross-field checks the JSON schema cannot express."""
    # daqd's seeds: numpy's SeedSequence and an HDF5 int64 attribute (daqd.cli.MAX_SEED)
    big = [s for s in SEEDS if not 0 <= s < 2**63]
    if big:
        raise WorkflowError(f"seeds: {big} outside [0, 2^63): daqd's seeds are integers in [0, 2^63)")
    needed = set(OMNI_ALGOS) | set(TABLE1_MODELS) | set(NAV_ALGOS)
    missing = sorted(needed - set(BUDGET))
    if missing:
        raise WorkflowError(
            f"sample_efficiency.budget has no entry for {missing}: give each algorithm in "
            f"sample_efficiency.algorithms (and daqd, qd, which Table I and navigation use) a budget"
        )
    for kind in (REPERTOIRES[r] for r in NAV_REPERTOIRES):
        if kind.snapshot == "at_b" and QD_SNAPSHOT > BUDGET[kind.algorithm]:
            raise WorkflowError(
                f"navigation.qd_snapshot ({kind.label}, B = {QD_SNAPSHOT}) exceeds "
                f"sample_efficiency.budget.{kind.algorithm} = {BUDGET[kind.algorithm]}: "
                f"{kind.label} is a snapshot of that run"
            )
    fig = config["sample_efficiency"]["repertoire_figure"]
    if fig["seed"] not in SEEDS:
        raise WorkflowError(
            f"sample_efficiency.repertoire_figure.seed = {fig['seed']} is not in seeds {SEEDS}"
        )


def _check_with_package():
    """Every config section a job will receive, built by the package's own typed
    configs now, so that a value the schema lets through but the package refuses
    (e.g. sim.physics_step 0.003, not a divisor of the 10 ms control step) stops the
    workflow before any job starts."""
    from daqd.config import ConfigError, from_dict
    from daqd.navigation.rte import NavigationConfig, parse_damage
    from daqd.tasks import get_task
    from daqd.transfer import TransferStage
    from daqd.algorithms import typed_sections

    try:
        for algo in sorted(set(OMNI_ALGOS) | set(TABLE1_MODELS) | {"qd"} | set(NAV_ALGOS)):
            typed_sections(algo, get_task("omni"), discovery_config("omni", algo))
        typed_sections("qd", get_task("forward"), discovery_config("forward", "qd"))
        from_dict(TransferStage, transfer_config())
        for damage in NAV_DAMAGES:
            from_dict(NavigationConfig, {**navigation_config(), "damage": list(parse_damage(damage))})
        maze = from_dict(NavigationConfig, navigation_config()).maze
    except ConfigError as e:
        raise WorkflowError(f"config: {e}") from None
    if NAV_REPERTOIRES:
        from daqd.navigation.maze import MazeError, load_maze

        try:
            load_maze(maze)  # a shipped map's name or a map file (relative to the working directory)
        except (MazeError, OSError) as e:
            raise WorkflowError(f"config: navigation.trial.maze: {e}") from None




def _one_of(names):
    return "|".join(re.escape(n) for n in sorted(names, key=len, reverse=True))


wildcard_constraints:
    seed=r"\d+",
    damage=r"none|[0-5]",
    world=_one_of(WORLDS),
    repertoire=_one_of(REPERTOIRES),


# --------------------------------------------------------------------------------------
# Package sources as inputs
# --------------------------------------------------------------------------------------


def _daqd_dir():
    """The daqd package directory: ./daqd in a checkout, else the installed package
    (for a copy of the workflow run against an installed daqd)."""
    local = Path("daqd")
    if (local / "__init__.py").is_file():
        return local
    spec = importlib.util.find_spec("daqd")
    if spec is None or not spec.submodule_search_locations:
        raise WorkflowError(
            "the daqd package is neither in ./daqd nor importable: run `pip install -e .`"
        )
    return Path(list(spec.submodule_search_locations)[0])


DAQD_DIR = _daqd_dir()


def stage_sources(stage, algo=None):
    """The daqd files stage `stage` runs (a discovery job: with its algorithm's parts),
    as computed from the code by daqd.stages, read from DAQD_DIR itself (a copy of the
    package is judged by its own imports)."""
    try:
        return [str(DAQD_DIR / f) for f in daqd_stages.stage_sources(stage, algo, DAQD_DIR)]
    except daqd_stages.StagesError as e:
        raise WorkflowError(f"daqd.stages: {e}") from None


# --------------------------------------------------------------------------------------
# Config subtrees passed to the CLI (params: -> --config-json)
# --------------------------------------------------------------------------------------


def to_json(obj):
    """Canonical JSON: the same config always gives the same string (stable params)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def section_config(section, task):
    """A config section as the CLI receives it; the archive is per task."""
    if section == "archive":
        return config["tasks"][task]["archive"]
    return config.get(section) or {}


def discovery_config(task, algo):
    """Only the sections `algo` reads (its registry entry), so that e.g. an ensemble
    edit reruns DA-QD only."""
    return {section: section_config(section, task) for section in sections_of(algo)}


def transfer_config():
    # QD in imagination: the sections QD reads, on the forward task
    return {**discovery_config("forward", "qd"), "few_shot": CONTINUAL["few_shot"]}


def navigation_config():
    return {**NAV["trial"], "sim": config["sim"]}


def omni_snapshot_args(algo):
    """A run that a listed repertoire kind reads at B (QD@B: the long omni QD run)
    stores that snapshot; a model-based run keeps its model at the model-check counts
    below its budget (a snapshot only observes: the run is the same without it)."""
    counts = []
    if ALGORITHMS[algo].model_based:
        counts = [int(n) for n in MODEL_CHECK["snapshots"] if int(n) < int(BUDGET[algo])]
    if any(REPERTOIRES[r].algorithm == algo and REPERTOIRES[r].snapshot == "at_b" for r in NAV_REPERTOIRES):
        counts += [QD_SNAPSHOT] if QD_SNAPSHOT not in counts else []
    return "--snapshots " + ",".join(str(n) for n in counts) if counts else ""


def model_checks():
    return [PATH.model_check.format(algo=a, seed=s) for a in MODEL_BASED for s in SEEDS]


# --------------------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------------------


def omni_run(algo, seed):
    return PATH.omni_run.format(algo=algo, seed=seed)


def transfer_file(algo, seed):
    return PATH.transfer.format(algo=algo, seed=seed)


def forward_run(baseline, seed):
    return PATH.forward_run.format(baseline=baseline, seed=seed)


#: QD (Equivalent) of Table I that takes its budget from the transfer of model `algo`
EQUIVALENT_OF = "qd_equivalent-"


#: every forward run's name the rule accepts
FORWARD_BASELINES = ["qd_upper", "qd_equivalent"] + [EQUIVALENT_OF + a for a in MODEL_WRITERS]


def equivalent_baselines():
    """The forward QD (Equivalent) runs' names: one per Table I model when the budget is
    each transfer's imagined size (`qd_equivalent: imagined`), else one fixed-budget set."""
    if CONTINUAL["qd_equivalent"] == "imagined":
        return [EQUIVALENT_OF + a for a in TABLE1_MODELS]
    return ["qd_equivalent"]


def equivalent_model(wildcards):
    """The model whose transfer a QD (Equivalent) run takes its budget from (None: fixed)."""
    if wildcards.baseline.startswith(EQUIVALENT_OF):
        return wildcards.baseline[len(EQUIVALENT_OF):]
    return None


def forward_inputs(wildcards):
    """QD (Equivalent) with `qd_equivalent: imagined` reads its budget from the transfer
    of its model and seed (the imagined repertoire size)."""
    algo = equivalent_model(wildcards)
    return {"transfer": transfer_file(algo, wildcards.seed)} if algo else {}


def forward_budget_args(wildcards):
    # (from wildcards, not `input`: Snakemake does not record params that take `input`,
    # so a budget change would not rerun the job)
    if wildcards.baseline == "qd_upper":
        return f"--budget {CONTINUAL['qd_upper']}"
    algo = equivalent_model(wildcards)
    if algo:
        return f"--budget-from {transfer_file(algo, wildcards.seed)}"
    return f"--budget {CONTINUAL['qd_equivalent']}"


def repertoire_algo(repertoire):
    """The omni run a repertoire kind is read from (QD@B and QD@upper: the long QD run)."""
    return REPERTOIRES[repertoire].algorithm


def repertoire_run(wildcards):
    return omni_run(repertoire_algo(wildcards.repertoire), wildcards.seed)


def repertoire_snapshot(wildcards):
    return f":{QD_SNAPSHOT}" if REPERTOIRES[wildcards.repertoire].snapshot == "at_b" else ""


def model_based_runs():
    """The omni runs of the model-based algorithms of Fig. 3, the figure's seed first
    (its runs give the arrow panels of the model-accuracy figure)."""
    seeds = [FIGURE_SEED] + [s for s in SEEDS if s != FIGURE_SEED]
    return [omni_run(a, s) for a in MODEL_BASED for s in seeds]


def navigation_trials():
    return expand(PATH.trial, repertoire=NAV_REPERTOIRES, damage=NAV_DAMAGES, world=NAV_WORLDS, seed=SEEDS)


def replay_trial(wildcards):
    """The trial a navigation replay draws: the first damage and world, the figure's seed."""
    return PATH.trial.format(repertoire=wildcards.repertoire, damage=NAV_DAMAGES[0], world=NAV_WORLDS[0],
                             seed=FIGURE_SEED)


def replay_repertoire(wildcards):
    """The run whose repertoire that trial used (its snapshot: repertoire_snapshot)."""
    return omni_run(repertoire_algo(wildcards.repertoire), FIGURE_SEED)


_check_config()
_check_with_package()
