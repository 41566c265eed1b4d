"""What a stage runs with, from what its command line gives: the config subtree and the budget.

A stage's hyperparameters arrive as one mapping: a YAML/JSON file (``--config``), a JSON
object (``--config-json``), or both, merged key by key at every depth with the JSON
winning, as Snakemake merges ``--configfile`` overlays. A discovery budget is a count
(``--budget``) or the imagined repertoire size of a transfer file (``--budget-from``,
QD (Equivalent)). Both are settled here, before any compute, and every refusal is a
:class:`~daqd.config.ConfigError` naming the option. This module is the package's, not
the command's, so that what a run file records does not depend on code outside the
stages that wrote it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from daqd.config import ConfigError


def deep_merge(base: dict, override: dict) -> dict:
    """``override`` merged into ``base`` key by key at every depth (as Snakemake merges
    ``--configfile``): a section given in both keeps the keys only one of them has.

    Args:
        base: the mapping merged into (not modified).
        override: the mapping whose values win.

    Returns:
        A new mapping.
    """
    out = dict(base)
    for key, value in override.items():
        out[key] = deep_merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def read_config_file(path, flag: str = "--config") -> dict:
    """A stage config from a YAML or JSON file (JSON is YAML); an empty file is ``{}``.

    Args:
        path: the file.
        flag: the option that named it, for the messages.

    Returns:
        The mapping the file holds.

    Raises:
        ConfigError: no such file, not a regular file, not UTF-8 text, not valid YAML,
            or not a mapping.
    """
    import yaml

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{flag} {path}: no such file")
    if not path.is_file():
        raise ConfigError(f"{flag} {path}: not a file")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except UnicodeDecodeError as e:
        raise ConfigError(f"{flag} {path}: not a text file (YAML or JSON): byte {e.start} is not UTF-8") from None
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f" (line {where.line + 1}, column {where.column + 1})" if where is not None else ""
        raise ConfigError(f"{flag} {path}: not valid YAML{at}: {getattr(e, 'problem', e)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{flag} {path}: the stage config must be a mapping, got {type(data).__name__}")
    return data


def parse_config_json(text: str, flag: str = "--config-json") -> dict:
    """A stage config from a JSON object (``Infinity`` and ``NaN`` parse, and the typed
    configs refuse them by key).

    Raises:
        ConfigError: not valid JSON, or not an object.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"{flag} is not valid JSON: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{flag}: the stage config must be a JSON object, got {type(data).__name__}")
    return data


def stage_config(config_file=None, config_json: str | None = None) -> dict:
    """A stage's hyperparameter mapping: ``config_file`` (``--config``), with
    ``config_json`` (``--config-json``) merged over it by :func:`deep_merge`; ``{}``
    when neither is given. Unknown keys are left for the stage's typed config to refuse.

    Raises:
        ConfigError: as :func:`read_config_file` and :func:`parse_config_json`.
    """
    data = read_config_file(config_file) if config_file else {}
    if config_json:
        data = deep_merge(data, parse_config_json(config_json))
    return data


@dataclass(frozen=True)
class Budget:
    """A discovery run's budget of real evaluations, and where it came from.

    Attributes:
        evaluations: the budget.
        source: None for a fixed budget; for one read from a transfer file, what the
            run file records of that transfer (``budget_source``: file,
            seed, imagined size, SHA-256), by which Table I pairs the two.
    """

    evaluations: int
    source: dict | None = None


def resolve_budget(budget: int | None = None, budget_from=None, snapshots=()) -> Budget:
    """The budget from exactly one of ``budget`` (``--budget``) and ``budget_from``
    (``--budget-from``, a transfer file), with ``snapshots`` (``--snapshots``)
    checked against it, so that a snapshot the run would never reach stops the
    command before the simulator starts.

    Args:
        budget: a fixed number of real evaluations (>= 1), or None.
        budget_from: a ``daqd.transfer`` file whose imagined repertoire size is the
            budget, or None.
        snapshots: evaluation counts at which the run stores its archive.

    Returns:
        The :class:`Budget`.

    Raises:
        ConfigError: neither or both given, a budget below 1, or a snapshot outside
            (0, budget].
        daqd.h5.FormatError: ``budget_from`` is not a transfer file (or of another version).
        FileNotFoundError: ``budget_from`` does not exist (the error names it).
    """
    if (budget is None) == (budget_from is None):
        raise ConfigError("give --budget N or --budget-from TRANSFER.h5" + (", not both" if budget is not None else ""))
    source = None
    if budget_from is not None:
        source = budget_source(budget_from)
        budget = source["imagined_size"]
    if budget < 1:
        where = f" (the imagined size of --budget-from {budget_from})" if source else ""
        raise ConfigError(f"the budget must be at least 1 real evaluation, got {budget}{where}")
    outside = sorted(int(s) for s in snapshots if not 0 < int(s) <= budget)
    if outside:
        raise ConfigError(f"--snapshots {outside} lie outside (0, budget={budget}]")
    return Budget(int(budget), source)


def file_sha256(path) -> str:
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def budget_source(path) -> dict:
    """What a QD (Equivalent) run records of the transfer its budget came from (its run
    file's ``budget_from`` attribute), so that Table I pairs it with that very file:
    the path given, the transfer's seed, its imagined size (the budget) and SHA-256."""
    from daqd import h5

    content = h5.read_file(path, "daqd.transfer", datasets=False)
    return {"file": str(path), "seed": content.seed, "imagined_size": int(content.attrs["imagined_size"]),
            "sha256": file_sha256(path)}
