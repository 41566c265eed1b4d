"""What each pipeline stage runs: the package files a stage's output depends on.

One answer, computed from the code, for everything that needs it: the Snakemake rules
list a stage's files as inputs (so an edit reruns exactly the stages that run the edited
file), and a discovery checkpoint is keyed on the hash of the discovery stage's files
(so an edit elsewhere keeps a day-long checkpoint).

A stage's files are the import closure of its entry modules, read with :mod:`ast`
(nothing is imported): ``import daqd.x``, ``from daqd.x import y`` (``y`` a
submodule or a name), relative imports, ``importlib.import_module("daqd.x")``, at
module level and inside functions alike, with every parent package's ``__init__.py``
(importing ``daqd.a.b`` runs ``daqd/a/__init__.py``). A module that reads package
data through ``importlib.resources.files("daqd.p")`` adds the files of
:data:`PACKAGE_DATA` under ``p/``.

The one exception is the algorithm registry (``daqd/algorithms.py``): its parts
import their models inside the part functions, so that QD does not depend on torch
models it never builds. Imports inside a function that an ``Algorithm(...)`` entry
names belong to the algorithms naming it: a discovery job adds the parts of its own
algorithm, and a stage adds those of every algorithm its code names by a literal
(``get_algorithm("qd")``).
"""

from __future__ import annotations

import ast
import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

PACKAGE = "daqd"
#: package data shipped with the sources (as [tool.setuptools.package-data] in pyproject.toml)
PACKAGE_DATA = ("navigation/maps/*.txt",)
#: the algorithm registry, and the dataclass whose calls are its entries
REGISTRY_MODULE, REGISTRY_ENTRY = "daqd.algorithms", "Algorithm"
#: functions that look an algorithm up by name: a literal argument names an algorithm whose parts run
_LOOKUPS = ("get_algorithm",)


@dataclass(frozen=True)
class Stage:
    #: the ``daqd`` subcommand that runs it (each rule's shell command)
    command: str
    #: the modules implementing it: what the subcommand's ``cmd_*`` function in cli.py calls
    entries: tuple[str, ...]
    #: one job per algorithm of the registry: the job adds its algorithm's parts
    per_algorithm: bool = False


# The entries are the stage modules, not cli.py. The CLI is the layer that parses
# arguments and dispatches to them; as code of every stage, an edit to one subcommand
# would rerun every stage and throw away every discovery checkpoint. What it still
# works out itself (the stage config merged from --config and --config-json, the budget
# of --budget-from) reaches the stage as values (and the checkpoint key through the
# resolved config); after changing what an option means, force the stage
# (`snakemake -R <rule>`). Nor is this module code of a stage: it decides which files
# are inputs, not what a stage computes (the checkpoint imports it to hash them).
STAGES = {
    "discover": Stage("discover", ("daqd.experiment",), per_algorithm=True),
    "transfer": Stage("transfer", ("daqd.transfer",)),
    "model_check": Stage("model-check", ("daqd.model_check",)),
    "navigate": Stage("navigate", ("daqd.navigation.rte",)),
    "aggregate": Stage("aggregate", ("daqd.aggregate",)),
    "plot": Stage("plot", ("daqd.plots",)),
    "render": Stage("render", ("daqd.render",)),
}
#: modules never followed: the dispatcher and this module (see above)
NOT_STAGE_CODE = ("daqd.cli", "daqd.stages")
#: what the CLI runs for every stage before the stage's own code: the stage config merged
#: from --config and --config-json, and the budget (a stage's code in all but name)
CLI_PARTS = ("daqd.stage_config",)


class StagesError(ValueError):
    """A stage, algorithm or import the closure cannot resolve."""


# -- modules and files ---------------------------------------------------------------


def package_root() -> Path:
    """The directory of the daqd package this module belongs to."""
    return Path(__file__).resolve().parent


def _root(root) -> Path:
    return package_root() if root is None else Path(root).resolve()


def _module_file(root: Path, module: str) -> str | None:
    """The file of ``module`` (``daqd.a.b``) relative to ``root``, or None if it is
    not a module of the package (a name inside one, or outside daqd)."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    rel = PurePosixPath(*parts[1:]) if len(parts) > 1 else PurePosixPath()
    if (root / rel / "__init__.py").is_file():
        return str(rel / "__init__.py")
    if len(parts) > 1 and (root / rel.with_suffix(".py")).is_file():
        return str(rel.with_suffix(".py"))
    return None


def _module_name(rel: str) -> str:
    parts = PurePosixPath(rel).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join((PACKAGE, *parts))


def _with_parents(module: str) -> list[str]:
    """``daqd.a.b`` and the packages importing it runs first: daqd, daqd.a."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _data_files(root: Path, package: str) -> set[str]:
    """The package data under ``package``'s directory."""
    base = _module_file(root, package)
    if base is None or not base.endswith("__init__.py"):
        raise StagesError(f"resources.files({package!r}): {package} is no package of {root}")
    prefix = str(PurePosixPath(base).parent)
    prefix = "" if prefix == "." else prefix + "/"
    return {p.relative_to(root).as_posix() for pattern in PACKAGE_DATA for p in root.glob(pattern)
            if p.is_file() and p.relative_to(root).as_posix().startswith(prefix)}


# -- one module's imports ---------------------------------------------------------------


@dataclass(frozen=True)
class _Imports:
    #: modules (or module.name candidates) imported anywhere except inside registry parts
    modules: frozenset[str]
    #: package data files read
    data: frozenset[str]
    #: algorithms named by a literal in a lookup (get_algorithm("qd"))
    algorithms: frozenset[str]
    #: registry modules only: algorithm -> the modules its parts import
    parts: tuple[tuple[str, frozenset[str]], ...] = ()


def _literal(node) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _package_prefix(node) -> str | None:
    """``daqd.x`` of an f-string ``f"daqd.x.{name}"``, else None."""
    if not isinstance(node, ast.JoinedStr) or not node.values:
        return None
    head = _literal(node.values[0])
    return head.rstrip(".") if head is not None and head.startswith(PACKAGE + ".") else None


def _call_name(node: ast.Call) -> str | None:
    f = node.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


class _Reader(ast.NodeVisitor):
    """The package imports of one module, each with the top-level function holding it
    (``top``, set by the caller for each statement of the module's body)."""

    def __init__(self, module: str, is_package: bool, where: str):
        self.package = module if is_package else module.rpartition(".")[0]
        self.where = where
        self.found: list[tuple[str | None, str]] = []  # (top-level function or None, module)
        self.resources: list[tuple[str | None, str]] = []
        self.algorithms: set[str] = set()
        self.calls: dict[str, set[str]] = {}  # top-level function -> names it calls
        self.top: str | None = None

    def _add(self, module: str) -> None:
        if module == PACKAGE or module.startswith(PACKAGE + "."):
            self.found.append((self.top, module))

    def visit_Import(self, node):
        for alias in node.names:
            self._add(alias.name)

    def visit_ImportFrom(self, node):
        if node.level:
            base = self.package.split(".")
            if node.level - 1 > len(base) - 1:
                raise StagesError(f"{self.where}: relative import beyond the package")
            base = base[: len(base) - (node.level - 1)]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
        self._add(module)
        for alias in node.names:
            if alias.name != "*":
                self._add(f"{module}.{alias.name}")  # kept only if it is a submodule

    def visit_Call(self, node):
        name = _call_name(node)
        if self.top is not None and isinstance(node.func, ast.Name):
            self.calls.setdefault(self.top, set()).add(node.func.id)
        first = node.args[0] if node.args else None
        if name == "import_module" and first is not None:
            text = _literal(first)
            if text is not None:
                if text.startswith("."):
                    raise StagesError(f"{self.where}: import_module({text!r}): give the absolute name")
                self._add(text)
            elif _package_prefix(first) is not None:
                # f"daqd.benchmarks.{name}": any module of that package may run
                self.found.append((self.top, _package_prefix(first) + ".*"))
            else:
                raise StagesError(f"{self.where}:{node.lineno}: import_module of a computed name: "
                                  "the closure cannot know which module runs")
        elif name == "files" and first is not None and (_literal(first) or "").split(".")[0] == PACKAGE:
            self.resources.append((self.top, _literal(first)))
        elif name in _LOOKUPS and first is not None and _literal(first) is not None:
            self.algorithms.add(_literal(first))
        self.generic_visit(node)

    def visit_Subscript(self, node):
        # ALGORITHMS["qd"]: a registry entry named by a literal
        if isinstance(node.value, ast.Name) and node.value.id == "ALGORITHMS" and _literal(node.slice):
            self.algorithms.add(_literal(node.slice))
        self.generic_visit(node)


def _registry_parts(tree: ast.Module, where: str) -> dict[str, set[str]]:
    """Algorithm name -> the top-level functions its ``Algorithm(...)`` entry names,
    with those they call in turn."""
    functions = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    parts = {}
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == REGISTRY_ENTRY):
            continue
        name = _literal(node.args[0]) if node.args else None
        name = name or next((_literal(k.value) for k in node.keywords if k.arg == "name"), None)
        if name is None:
            raise StagesError(f"{where}:{node.lineno}: a registry entry whose name is no literal")
        values = list(node.args) + [k.value for k in node.keywords]
        parts[name] = {n.id for v in values for n in ast.walk(v) if isinstance(n, ast.Name) and n.id in functions}
    return parts


@functools.lru_cache(maxsize=None)
def _read(root: Path, rel: str) -> _Imports:
    path = root / rel
    where = f"{PACKAGE}/{rel}"
    module = _module_name(rel)
    tree = ast.parse(path.read_bytes(), filename=str(path))
    reader = _Reader(module, rel.endswith("__init__.py"), where)
    for statement in tree.body:
        # a method's imports belong to no registry part: they count for every user
        reader.top = statement.name if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef)) else None
        reader.visit(statement)

    def resolve(found) -> set[str]:
        out = set()
        for _, target in found:
            if target.endswith(".*"):
                package = target[:-2]
                base = _module_file(root, package)
                if base is None:
                    raise StagesError(f"{where}: import_module of {target}: {package} is no package")
                folder = root / PurePosixPath(base).parent
                out |= {_module_name(p.relative_to(root).as_posix()) for p in folder.rglob("*.py")
                        if "__pycache__" not in p.parts}
            else:
                out.add(target)
        return out

    parts, lazy = (), set()
    if module == REGISTRY_MODULE:
        registry = _registry_parts(tree, where)
        lazy = set().union(*registry.values()) if registry else set()
        functions = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}

        def reached(start: set[str]) -> set[str]:
            seen, todo = set(), list(start)
            while todo:
                f = todo.pop()
                if f not in seen:
                    seen.add(f)
                    todo.extend(reader.calls.get(f, set()) & functions)
            return seen

        parts = tuple(sorted(
            (algo, frozenset(resolve([(top, m) for top, m in reader.found if top in reached(fns)])))
            for algo, fns in registry.items()))
    general = [(top, m) for top, m in reader.found if top not in lazy]
    data = set()
    for top, package in reader.resources:
        if top not in lazy:
            data |= _data_files(root, package)
            general.append((top, package))  # resources.files imports the package
    return _Imports(frozenset(resolve(general)), frozenset(data), frozenset(reader.algorithms), parts)


def _closure(root: Path, modules, algorithms) -> set[str]:
    """The files ``modules`` run, with the parts of ``algorithms`` and of every
    algorithm their code names."""
    files, seen, todo = set(), set(), list(modules)
    algorithms, added = set(algorithms), set()
    while True:
        while todo:
            module = todo.pop()
            for m in _with_parents(module):
                if m in seen or m in NOT_STAGE_CODE:
                    continue
                seen.add(m)
                rel = _module_file(root, m)
                if rel is None:
                    continue  # a name imported from a module (from daqd.x import f), not a module
                files.add(rel)
                info = _read(root, rel)
                files |= info.data
                algorithms |= info.algorithms
                todo.extend(info.modules)
        pending = algorithms - added
        if not pending:
            return files
        registry = _registry(root)
        unknown = sorted(pending - set(registry))
        if unknown:
            raise StagesError(f"unknown algorithm {unknown[0]!r}; "
                              f"the registry ({REGISTRY_MODULE}) has {sorted(registry)}")
        for algo in pending:
            todo.extend(registry[algo])
        added |= pending
        todo.append(REGISTRY_MODULE)


def _registry(root: Path) -> dict[str, frozenset[str]]:
    rel = _module_file(root, REGISTRY_MODULE)
    if rel is None:
        raise StagesError(f"{root}: no {REGISTRY_MODULE}")
    return dict(_read(root, rel).parts)


# -- the answer ---------------------------------------------------------------------------


def algorithms(root=None) -> tuple[str, ...]:
    """The algorithm names of the registry, as its source defines them."""
    return tuple(sorted(_registry(_root(root))))


@functools.lru_cache(maxsize=None)
def stage_sources(stage: str, algorithm: str | None = None, root=None) -> tuple[str, ...]:
    """The package files stage ``stage`` runs, as sorted paths relative to the package
    directory (``qd/archive.py``, ``navigation/maps/maze.txt``).

    Args:
        stage: a key of :data:`STAGES`.
        algorithm: for a per-algorithm stage (``discover``), the job's algorithm; its
            registry entry's parts are added. None: the stage's own code only.
        root: the package directory to read (default: this package's); a copy of the
            package (a workflow run against ``./daqd``) is read from its own files.

    Returns:
        The files, each once, sorted.

    Raises:
        StagesError: an unknown stage or algorithm, an algorithm given to a stage
            that is not per algorithm, or an import the closure cannot resolve.

    Cached per process: the answer for files as they were at the first call.
    """
    if stage not in STAGES:
        raise StagesError(f"unknown stage {stage!r}; the stages are {sorted(STAGES)}")
    spec = STAGES[stage]
    if algorithm is not None and not spec.per_algorithm:
        raise StagesError(f"stage {stage!r} is not run per algorithm")
    base = _root(root)
    for entry in spec.entries:
        if _module_file(base, entry) is None:
            raise StagesError(f"stage {stage!r}: entry module {entry} not found in {base}")
    return tuple(sorted(_closure(base, spec.entries + CLI_PARTS, () if algorithm is None else (algorithm,))))


@functools.lru_cache(maxsize=None)
def source_hash(stage: str, algorithm: str | None = None, root=None) -> str:
    """SHA-256 over the files of :func:`stage_sources` (same arguments), each file's
    relative path and contents, in sorted order."""
    base = _root(root)
    digest = hashlib.sha256()
    for rel in stage_sources(stage, algorithm, root):
        for part in (rel.encode(), (base / rel).read_bytes()):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)
    return digest.hexdigest()


def unreached(root=None) -> tuple[str, ...]:
    """The package's Python files no stage runs (with any algorithm)."""
    base = _root(root)
    run = set()
    for name, spec in STAGES.items():
        for algo in (algorithms(base) if spec.per_algorithm else (None,)):
            run |= set(stage_sources(name, algo, base))
    every = {p.relative_to(base).as_posix() for p in base.rglob("*.py") if "__pycache__" not in p.parts}
    return tuple(sorted(every - run))
