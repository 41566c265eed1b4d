# Helpers shared by the rules: config lookups, the config subtrees each stage receives,
# and the daqd sources each stage runs (listed as inputs so that an edit reruns exactly
# the stages it affects; see notes/workflow.md).

import importlib.util
import json
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.logging import logger

SEEDS = [int(s) for s in config["seeds"]]
WORKERS = int(config["workers"])
OMNI_ALGOS = list(config["sample_efficiency"]["algorithms"])
BUDGET = config["sample_efficiency"]["budget"]
CONTINUAL = config["continual"]
NAV = config["navigation"]
NAV_REPERTOIRES = list(NAV["repertoires"])
NAV_DAMAGES = [str(d) for d in NAV["damages"]]
NAV_WORLDS = list(NAV["worlds"])
# QD@B: the snapshot of the long omni QD run at B real evaluations (not another run).
QD_SNAPSHOT = int(NAV["qd_snapshot"] or BUDGET["daqd"])


def _check_config():
    """Cross-field checks the JSON schema cannot express."""
    if "qd" in NAV_REPERTOIRES and QD_SNAPSHOT > BUDGET["qd"]:
        raise WorkflowError(
            f"navigation.qd_snapshot (QD@B, B = {QD_SNAPSHOT}) exceeds "
            f"sample_efficiency.budget.qd = {BUDGET['qd']}: QD@B is a snapshot of that run"
        )
    fig = config["sample_efficiency"]["repertoire_figure"]
    if fig["seed"] not in SEEDS:
        raise WorkflowError(
            f"sample_efficiency.repertoire_figure.seed = {fig['seed']} is not in seeds {SEEDS}"
        )


_check_config()


wildcard_constraints:
    seed=r"\d+",
    damage=r"none|[0-5]",
    world=r"sim|reality-gap",
    repertoire=r"daqd|qd_upper|qd",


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
MISSING_SOURCES = set()


def sources(*parts):
    """Sorted files of daqd/<part> for each part (a module file or a subpackage,
    recursively, without caches). Parts not written yet are skipped with a warning."""
    files = set()
    for part in parts:
        path = DAQD_DIR / part
        if path.is_dir():
            files.update(
                p
                for p in path.rglob("*")
                if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
            )
        elif path.is_file():
            files.add(path)
        elif part not in MISSING_SOURCES:
            MISSING_SOURCES.add(part)
            logger.warning(f"daqd source not found (not an input yet): {path}")
    return sorted(str(f) for f in files)


# What each stage runs. The shared core: version (written into every file), the typed
# config machinery and the HDF5 layer. Not listed on purpose (UNTRACKED_SOURCES): cli.py
# only parses arguments, and listing it would rerun every stage for a change to one
# subcommand (after changing what a stage's options mean, use `-R <rule>`); inspect.py
# and benchmarks/ are not run by any rule.
CORE = ("__init__.py", "config.py", "h5.py")
SIMULATION = ("hexapod", "tasks.py", "trajectory.py")
STAGE_SOURCES = {
    # random / QD: no model code (M-QD and DA-QD add models/)
    "discover": CORE + SIMULATION + ("qd", "experiment.py"),
    "discover_model": CORE + SIMULATION + ("qd", "experiment.py", "models"),
    "transfer": CORE + SIMULATION + ("qd", "models", "transfer.py"),
    "navigate": CORE + SIMULATION + ("qd", "navigation"),
    "aggregate": CORE + ("aggregate.py",),
    "table1": CORE + ("aggregate.py", "transfer.py"),  # Table I rows come from transfer.py
    "plot": CORE + ("plots.py",),
    "plot_paths": CORE + ("plots.py", "navigation/__init__.py", "navigation/maze.py", "navigation/maps"),  # draws the maze
}
UNTRACKED_SOURCES = ("cli.py", "inspect.py", "benchmarks")


def stage_sources(stage):
    return sources(*STAGE_SOURCES[stage])


# --------------------------------------------------------------------------------------
# Config subtrees passed to the CLI (params: -> --config-json)
# --------------------------------------------------------------------------------------


def to_json(obj):
    """Canonical JSON: the same config always gives the same string (stable params)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def discovery_config(task, algo):
    """Only the subtrees `algo` reads, so that e.g. an ensemble edit reruns DA-QD only."""
    cfg = {
        "sim": config["sim"],
        "archive": config["tasks"][task]["archive"],
        "discovery": config["discovery"],
    }
    if algo == "daqd":
        cfg["ensemble"] = config["ensemble"]
        cfg["training"] = config["training"]
    elif algo == "mqd":
        cfg["direct"] = config["direct"]
    return cfg


def transfer_config():
    return {
        "sim": config["sim"],
        "archive": config["tasks"]["forward"]["archive"],
        "discovery": config["discovery"],
        "few_shot": CONTINUAL["few_shot"],
    }


def navigation_config():
    return {**NAV["trial"], "sim": config["sim"]}


def omni_snapshot_args(algo):
    """The long omni QD run stores the QD@B snapshot navigation reads."""
    if algo == "qd" and "qd" in NAV_REPERTOIRES:
        return f"--snapshots {QD_SNAPSHOT}"
    return ""


# --------------------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------------------


def omni_run(algo, seed):
    return f"results/discovery/omni/{algo}/seed{seed}/run.h5"


def daqd_model(seed):
    return f"results/discovery/omni/daqd/seed{seed}/model.h5"


def transfer_file(seed):
    return f"results/transfer/seed{seed}/transfer.h5"


def forward_run(baseline, seed):
    return f"results/discovery/forward/{baseline}/seed{seed}/run.h5"


def forward_inputs(wildcards):
    """QD (Equivalent) with `qd_equivalent: imagined` reads its budget from the transfer
    file of the same seed (the imagined repertoire size)."""
    if wildcards.baseline == "qd_equivalent" and CONTINUAL["qd_equivalent"] == "imagined":
        return {"transfer": transfer_file(wildcards.seed)}
    return {}


def forward_budget_args(wildcards):
    # (from wildcards, not `input`: Snakemake does not record params that take `input`,
    # so a budget change would not rerun the job)
    if wildcards.baseline == "qd_upper":
        return f"--budget {CONTINUAL['qd_upper']}"
    if CONTINUAL["qd_equivalent"] == "imagined":
        return f"--budget-from {transfer_file(wildcards.seed)}"
    return f"--budget {CONTINUAL['qd_equivalent']}"


def repertoire_run(wildcards):
    """DA-QD@B is the DA-QD run; QD@B and QD@upper are the long omni QD run."""
    algo = "daqd" if wildcards.repertoire == "daqd" else "qd"
    return omni_run(algo, wildcards.seed)


def repertoire_snapshot(wildcards):
    return f":{QD_SNAPSHOT}" if wildcards.repertoire == "qd" else ""


def navigation_trials():
    return [
        f"results/navigation/{rep}/{damage}/{world}/seed{seed}/trial.h5"
        for rep in NAV_REPERTOIRES
        for damage in NAV_DAMAGES
        for world in NAV_WORLDS
        for seed in SEEDS
    ]
