"""What each stage runs (daqd.stages), read from the code: the closures the rules list as
inputs and the discovery checkpoint is keyed on. No Snakemake here (see
test_workflow.py for the reruns it causes)."""

from __future__ import annotations

import ast
import re
import shutil
import textwrap
import tomllib
from pathlib import Path

import pytest

from daqd import stages
from daqd.algorithms import ALGORITHMS
from daqd.stages import STAGES, StagesError, source_hash, stage_sources

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "daqd"

#: run by no rule: the dispatcher, this machinery, `daqd inspect`, the schema generator,
#: `daqd reference` (run by hand after the workflow) and `daqd bench`
NOT_RUN = {"cli.py", "stages.py", "inspect.py", "schema.py", "reference.py"}


def copy_package(dest: Path) -> Path:
    shutil.copytree(PKG, dest, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def append(path: Path, text="\n# edited\n") -> None:
    with open(path, "a") as f:
        f.write(text)


# --- the package's stages --------------------------------------------------------------


def test_the_model_accuracy_figure_runs_accuracy_and_tasks():
    files = stage_sources("plot")
    assert {"plots.py", "accuracy.py", "tasks.py", "model_check.py", "navigation/maze.py"} <= set(files)
    # Fig. 5B draws the maze from the shipped maps
    assert {"navigation/maps/default.txt", "navigation/maps/open.txt"} <= set(files)


def test_closures_are_sorted_relative_paths_of_existing_files():
    for name, spec in STAGES.items():
        for algo in (ALGORITHMS if spec.per_algorithm else (None,)):
            files = stage_sources(name, algo)
            assert list(files) == sorted(set(files)), name
            for f in files:
                assert not Path(f).is_absolute() and (PKG / f).is_file(), (name, f)
            assert "__init__.py" in files  # the version goes into every file
            assert "cli.py" not in files and "stages.py" not in files


def test_discovery_runs_its_algorithms_parts_only():
    qd = set(stage_sources("discover", "qd"))
    assert {"experiment.py", "checkpoint.py", "algorithms.py", "qd/discovery.py", "qd/archive.py",
            "hexapod/evaluator.py"} <= qd
    # the registry builds surrogates inside its part functions: QD imports no model
    assert not {"models/ensemble.py", "models/surrogates.py", "models/direct.py", "models/replay.py"} & qd
    # the checkpoint reaches the replay ring through the surrogate's contract: DA-QD's part
    assert "models/replay.py" in set(stage_sources("discover", "daqd"))
    assert not {"plots.py", "aggregate.py", "transfer.py", "navigation/rte.py", "render/skills.py"} & qd
    daqd = set(stage_sources("discover", "daqd"))
    assert {"models/surrogates.py", "models/ensemble.py", "models/training.py"} <= daqd
    assert "models/direct.py" in stage_sources("discover", "mqd")
    assert set(stage_sources("discover")) == qd  # QD's parts import nothing beyond the loop
    # transfer builds QD by name (get_algorithm("qd")) and runs its imagination itself
    assert {"transfer.py", "models/imagination.py", "qd/emitters.py"} <= set(stage_sources("transfer"))


def test_navigation_does_not_run_the_discovery_loop():
    nav = set(stage_sources("navigate"))
    assert {"navigation/rte.py", "navigation/gp.py", "navigation/mcts.py", "navigation/maps/default.txt",
            "hexapod/sim.py"} <= nav
    assert not {f for f in nav if f.startswith(("qd/", "models/"))}


def test_every_module_is_run_by_some_stage_or_by_none_on_purpose():
    """The guard of the old hand table, now of the code: a module no stage reaches is
    one of the few run by hand, and none of those is reached."""
    expected = NOT_RUN | {p.relative_to(PKG).as_posix() for p in (PKG / "benchmarks").rglob("*.py")}
    assert set(stages.unreached()) == expected


def test_package_data_is_declared_once_and_read_by_its_stages():
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert tuple(pyproject["tool"]["setuptools"]["package-data"]["daqd"]) == stages.PACKAGE_DATA
    data = {p.relative_to(PKG).as_posix() for pattern in stages.PACKAGE_DATA for p in PKG.glob(pattern)}
    assert data
    for name in ("navigate", "render", "plot"):
        assert data <= set(stage_sources(name)), name
    assert not data & set(stage_sources("discover", "daqd"))


def test_the_registry_is_read_from_its_source():
    assert set(stages.algorithms()) == set(ALGORITHMS)


def test_each_stage_is_what_its_cli_command_calls():
    """The entries are the modules each `daqd` subcommand's function imports, and
    whatever else it imports lies in the closure (one exception, named)."""
    tree = ast.parse((PKG / "cli.py").read_text())
    commands = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("cmd_")}
    # --budget-from reads a budget out of a transfer file; it enters the run's config (and the
    # checkpoint key) as a number, so transfer.py is not code of the run
    outside = {"discover": {"transfer.py"}}
    for name, spec in STAGES.items():
        fn = commands["cmd_" + spec.command.replace("-", "_")]
        imported = set()
        for node in ast.walk(fn):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("daqd"):
                if node.module == "daqd":
                    imported |= {f"daqd.{a.name}" for a in node.names}
                else:
                    imported.add(node.module)
        assert set(spec.entries) <= imported, name
        files = set(stage_sources(name, "daqd" if spec.per_algorithm else None))
        for module in imported:
            rel = module.removeprefix("daqd.").replace(".", "/")
            rel = rel + "/__init__.py" if (PKG / rel).is_dir() else rel + ".py"
            assert rel in files or rel in outside.get(name, ()), (name, module)


def test_each_rule_lists_the_stage_of_the_command_it_runs():
    """Every rule that runs `daqd X` takes its code input from the stage of command X."""
    by_command = {spec.command: name for name, spec in STAGES.items()}
    rules = 0
    for smk in sorted((REPO / "workflow/rules").glob("*.smk")):
        for block in re.split(r"\n(?=rule )", smk.read_text())[1:]:
            command = re.search(r'"daqd ([a-z-]+) ', block)
            if command is None:
                continue
            rules += 1
            code = re.search(r'code=(?:lambda wc: )?stage_sources\("([a-z_]+)"', block)
            assert code is not None, block.splitlines()[0]
            assert code.group(1) == by_command[command.group(1)], block.splitlines()[0]
    assert rules >= 15


def test_unknown_stage_or_algorithm_is_refused():
    with pytest.raises(StagesError, match="unknown stage"):
        stage_sources("nope")
    with pytest.raises(StagesError, match="unknown algorithm 'nope'"):
        stage_sources("discover", "nope")
    with pytest.raises(StagesError, match="not run per algorithm"):
        stage_sources("plot", "qd")


# --- edits -----------------------------------------------------------------------------


def test_editing_plots_or_the_cli_keeps_the_discovery_hash(tmp_path):
    before = copy_package(tmp_path / "before" / "daqd")
    after = copy_package(tmp_path / "after" / "daqd")
    for name in ("plots.py", "cli.py", "accuracy.py", "aggregate.py", "navigation/maze.py", "render.py"):
        append(after / name)
    loop = copy_package(tmp_path / "loop" / "daqd")
    append(loop / "qd/archive.py")
    model = copy_package(tmp_path / "model" / "daqd")
    append(model / "models/ensemble.py")
    for algo in ALGORITHMS:
        assert source_hash("discover", algo, after) == source_hash("discover", algo, before), algo
        assert source_hash("discover", algo, loop) != source_hash("discover", algo, before), algo
    # a model edit throws away the checkpoints of the algorithms that train one, only
    assert source_hash("discover", "qd", model) == source_hash("discover", "qd", before)
    assert source_hash("discover", "daqd", model) != source_hash("discover", "daqd", before)
    assert source_hash("plot", None, after) != source_hash("plot", None, before)


def test_the_hash_follows_the_contents(tmp_path):
    a = copy_package(tmp_path / "a" / "daqd")
    b = copy_package(tmp_path / "b" / "daqd")
    append(b / "qd/archive.py", " ")
    assert source_hash("discover", "qd", a) != source_hash("discover", "qd", b)
    assert source_hash("discover", "qd", a) == source_hash("discover", "qd", str(a))
    assert len(source_hash("discover", "qd", a)) == 64


def test_a_new_import_joins_the_closure(tmp_path):
    """An import added inside a function of the plot stage brings its module in."""
    pkg = copy_package(tmp_path / "x" / "daqd")
    assert "inspect.py" not in stage_sources("plot", None, pkg)
    append(pkg / "plots.py", "\n\ndef _later():\n    from daqd.inspect import describe\n")
    fresh = tmp_path / "y" / "daqd"
    shutil.copytree(pkg, fresh)
    assert "inspect.py" in stage_sources("plot", None, fresh)


# --- the mechanism, on a small package ---------------------------------------------------


def write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(textwrap.dedent(text))
    return root


def toy(tmp_path, **extra) -> Path:
    """A package named daqd with the stage entry modules (most of them empty) and:
    plots -> a (relative, local) -> sub.b (from-import of a submodule) -> c (import_module),
    render -> e (f-string import_module over the package kinds/), maze data read by mapsy."""
    files = {
        "__init__.py": "",
        "experiment.py": "from daqd.algorithms import get_algorithm\n",
        "transfer.py": "from daqd.algorithms import get_algorithm\nqd = get_algorithm('qd')\n",
        "model_check.py": "", "aggregate.py": "", "cli.py": "import daqd.plots\n", "stages.py": "",
        "navigation/__init__.py": "", "navigation/rte.py": "from daqd import mapsy\n",
        "mapsy.py": "from importlib import resources\n"
                    "def load():\n    return resources.files('daqd.navigation').joinpath('maps')\n",
        "navigation/maps/m.txt": "#\n", "navigation/maps/skip.csv": "x\n",
        "plots.py": "import numpy\n\ndef f():\n    from . import a\n",
        "a.py": "from daqd.sub import b, NAME\n",
        "sub/__init__.py": "NAME = 1\n", "sub/b.py": "import importlib\nimportlib.import_module('daqd.c')\n",
        "c.py": "", "unused.py": "",
        "render.py": "import importlib\n\nclass R:\n    def m(self, k):\n"
                     "        return importlib.import_module(f'daqd.kinds.{k}')\n",
        "kinds/__init__.py": "", "kinds/one.py": "from ..c import x\n",
        "algorithms.py": """\
            from daqd.config import C

            def get_algorithm(name):
                helper()
                return name

            def helper():
                from daqd.util import U  # in no part: run by every user of the registry

            def qd_part(task):
                from daqd.heavy import H

            def da_part(task):
                from daqd.model import M
                return qd_part(task)

            ALGORITHMS = {a.name: a for a in (
                Algorithm("qd", "QD", qd_part),
                Algorithm(name="da", label="DA", make=da_part),
            )}
            """,
        "config.py": "", "util.py": "", "heavy.py": "", "model.py": "",
    }
    files.update(extra)
    return write(tmp_path / "toy" / "daqd", files)


def test_closure_follows_every_kind_of_import(tmp_path):
    root = toy(tmp_path)
    assert stage_sources("plot", None, root) == ("__init__.py", "a.py", "c.py", "plots.py",
                                                 "sub/__init__.py", "sub/b.py")
    assert stage_sources("render", None, root) == ("__init__.py", "c.py", "kinds/__init__.py", "kinds/one.py",
                                                   "render.py")
    assert stage_sources("navigate", None, root) == ("__init__.py", "mapsy.py", "navigation/__init__.py",
                                                     "navigation/maps/m.txt", "navigation/rte.py")


def test_registry_parts_belong_to_their_algorithms(tmp_path):
    root = toy(tmp_path)
    loop = ("__init__.py", "algorithms.py", "config.py", "experiment.py", "util.py")
    assert stage_sources("discover", None, root) == loop
    assert stage_sources("discover", "qd", root) == tuple(sorted(loop + ("heavy.py",)))
    # da's part calls qd's: its imports come along
    assert stage_sources("discover", "da", root) == tuple(sorted(loop + ("heavy.py", "model.py")))
    # a stage naming an algorithm by a literal runs its parts
    assert "heavy.py" in stage_sources("transfer", None, root)
    assert stages.algorithms(root) == ("da", "qd")


def test_an_import_the_closure_cannot_know_is_an_error(tmp_path):
    root = toy(tmp_path, **{"c.py": "import importlib\n\ndef f(name):\n    importlib.import_module(name)\n"})
    with pytest.raises(StagesError, match="computed name"):
        stage_sources("plot", None, root)
