"""The workflow schema is generated from the package and agrees with it.

(a) the committed workflow/schemas/config.schema.yaml is what ``python -m
daqd.schema`` writes; (b) config.yaml and the presets merged over it validate;
(c) every range of every config dataclass is accepted/rejected identically by
the package and by the schema at its edges; (d) the paper preset states the
package's defaults, apart from a short list of deliberate differences.
"""

from __future__ import annotations

import copy
import dataclasses
import types
import typing
from pathlib import Path

import pytest
import yaml
from jsonschema import Draft202012Validator

from daqd.algorithms import ALGORITHMS, CONFIG_SECTIONS
from daqd.config import ConfigError, check_bounds, from_dict, param
from daqd.hexapod.sim import SimConfig
from daqd.models.config import EnsembleConfig
from daqd.navigation.gp import GPConfig
from daqd.navigation.mcts import MCTSConfig
from daqd.navigation.rte import NavigationConfig
from daqd.schema import SCHEMA_PATH, TRIAL_EXCLUDED, main, render
from daqd.tasks import TASKS, get_task

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ("smoke", "paper")

#: (schema sub-schema path from $defs, dataclass) of every section the schema takes from a dataclass
SECTIONS = [((name,), cls) for name, cls in CONFIG_SECTIONS.items()] + [
    (("navigation_trial",), NavigationConfig),
    (("navigation_trial", "gp"), GPConfig),
    (("navigation_trial", "mcts"), MCTSConfig),
]

#: paper-preset keys that deliberately differ from the package default: key -> the preset's value
PAPER_DIFFERENCES = {
    # the authors' code has no cap on imagined generations; the package caps at 1000
    ("discovery", "max_imagined_generations"): None,
}


def load_yaml(path: Path):
    return yaml.safe_load(path.read_text(encoding="utf-8"))


def deep_merge(base: dict, override: dict) -> dict:
    """``override`` merged key by key into a copy of ``base`` (Snakemake's --configfile)."""
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


@pytest.fixture(scope="module")
def schema():
    s = load_yaml(SCHEMA_PATH)
    Draft202012Validator.check_schema(s)
    return s


def section_schema(schema: dict, path: tuple[str, ...]) -> dict:
    node = schema["$defs"][path[0]]
    for name in path[1:]:
        node = node["properties"][name]
    return node


# -- (a) the committed file is the generated one ----------------------------------------


def test_committed_schema_is_generated():
    assert SCHEMA_PATH == ROOT / "workflow" / "schemas" / "config.schema.yaml"
    assert SCHEMA_PATH.read_bytes() == render().encode("utf-8"), (
        f"{SCHEMA_PATH.relative_to(ROOT)} is stale: run `python -m daqd.schema` to regenerate it "
        "from the package's config dataclasses and algorithm registry"
    )


def test_check_flag(tmp_path, capsys):
    out = tmp_path / "schema.yaml"
    assert main(["--check", "--output", str(out)]) == 1  # missing
    assert main(["--output", str(out)]) == 0
    assert main(["--check", "--output", str(out)]) == 0
    out.write_text(out.read_text() + "# edited by hand\n")
    assert main(["--check", "--output", str(out)]) == 1
    assert "python -m daqd.schema" in capsys.readouterr().err


def test_schema_structure(schema):
    names = list(ALGORITHMS)
    props = schema["properties"]
    assert list(props) == ["seeds", "workers", "sim", "tasks", "grid", "discovery", "ensemble", "training",
                           "direct", "invariant", "sample_efficiency", "continual", "navigation", "model_check",
                           "render"]
    assert set(schema["required"]) == set(props) - {"ensemble", "training", "direct", "invariant", "grid", "render"}
    assert list(props["tasks"]["properties"]) == list(TASKS)
    se = props["sample_efficiency"]["properties"]
    assert se["algorithms"]["items"]["enum"] == names
    assert se["repertoire_figure"]["properties"]["algorithm"]["enum"] == names
    budget = se["budget"]
    assert list(budget["properties"]) == names and "required" not in budget
    assert budget["additionalProperties"] is False
    trial = schema["$defs"]["navigation_trial"]["properties"]
    assert not set(TRIAL_EXCLUDED) & set(trial)
    # every dataclass field is in its section, and nothing else
    for path, cls in SECTIONS:
        fields = {f.name for f in dataclasses.fields(cls) if f.init}
        if cls is NavigationConfig:
            fields -= set(TRIAL_EXCLUDED)
        assert set(section_schema(schema, path)["properties"]) == fields, path


# -- (b) the shipped configs validate -------------------------------------------------------


@pytest.mark.parametrize("preset", (None, *PRESETS))
def test_configs_validate(schema, preset):
    config = load_yaml(ROOT / "config.yaml")
    if preset is not None:
        config = deep_merge(config, load_yaml(ROOT / "workflow" / "presets" / f"{preset}.yaml"))
    errors = sorted(Draft202012Validator(schema).iter_errors(config), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{'.'.join(map(str, e.absolute_path))}: {e.message}" for e in errors)


def test_schema_rejects_typos_and_bad_values(schema):
    v = Draft202012Validator(schema)
    config = load_yaml(ROOT / "config.yaml")
    assert v.is_valid(config)
    for override in (
        {"discovery": {"batch_sise": 3}},
        {"sample_efficiency": {"budget": {"cmaes": 10}}},
        {"sample_efficiency": {"repertoire_figure": {"algorithm": "cmaes"}}},
        {"navigation": {"trial": {"damage": [1]}}},
        {"navigation": {"damages": [6]}},
        {"grid": {"cells": 0}},
    ):
        assert not v.is_valid(deep_merge(config, override)), override
    for section in ("ensemble", "training", "direct", "grid"):
        assert v.is_valid({k: val for k, val in config.items() if k != section}), section


# -- (c) package and schema agree on every bound --------------------------------------------

#: companion values that keep bounds between two fields satisfied while one field is probed
COMPANIONS = {
    # control_dt must be a whole multiple of physics_step
    (SimConfig, "physics_step"): lambda v: {"control_dt": 2 * v} if v > 0 else {},
    (SimConfig, "control_dt"): lambda v: {"physics_step": v} if 0 < v <= 0.005 else {},
    # one weight decay per layer
    (EnsembleConfig, "hidden"): lambda v: {"weight_decay": [0.0] * (len(v) + 1)},
}


def _probes(f: dataclasses.Field, tp) -> list:
    """Values at, just inside and just outside each bound of field ``f``."""
    b = f.metadata.get("bounds", {})
    optional = typing.get_origin(tp) in (typing.Union, types.UnionType)
    base = next(a for a in typing.get_args(tp) if a is not type(None)) if optional else tp
    if typing.get_origin(base) in (tuple, list):
        item = typing.get_args(base)[0]
        values = []
        items = {k.removeprefix("item_"): v for k, v in b.items() if k.startswith("item_")}
        n = max(len(f.default), b.get("min_items", 1))
        for x in _edge_values(items, item):
            values.append([x] * n)
        if "min_items" in b:
            valid = list(f.default)[0]
            values += [[valid] * (b["min_items"] - 1), [valid] * b["min_items"]]
        return values
    values = _edge_values(b, base)
    if optional:
        values.append(None)
    return values


def _edge_values(b: dict, tp) -> list:
    out = []
    for key in ("ge", "gt", "le", "lt"):
        if key in b:
            edge = b[key]
            delta = 1 if tp is int else 1e-6 * max(1.0, abs(edge))
            out += [edge - delta, edge, edge + delta]
    if "divides" in b:
        n = b["divides"]
        out += [-n, 0, 1, 2, 7, n - 1, n, n + 1, 2 * n]  # for 300: divisors 1, 2, n; the rest not
    return [tp(v) if tp is int else float(v) for v in out]


def _bounded_fields():
    for path, cls in SECTIONS:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.metadata.get("bounds"):
                yield pytest.param(path, cls, f, hints[f.name], id=f"{'.'.join(path)}.{f.name}")


@pytest.mark.parametrize("path, cls, field, tp", list(_bounded_fields()))
def test_bounds_agree(schema, path, cls, field, tp):
    validator = Draft202012Validator(section_schema(schema, path))
    probes = _probes(field, tp)
    assert probes
    for v in probes:
        companion = COMPANIONS.get((cls, field.name))
        data = {field.name: v, **(companion(v) if companion else {})}
        try:
            from_dict(cls, data)
            package = True
        except ConfigError:
            package = False
        assert validator.is_valid(data) == package, (
            f"{'.'.join(path)}.{field.name} = {v!r}: package {'accepts' if package else 'rejects'}, "
            f"schema {'rejects' if package else 'accepts'}"
        )


@pytest.mark.parametrize("section, values, accepted", [
    ("archive", {"eps": 1.0}, False),
    ("archive", {"eps": 0.0}, True),
    ("training", {"train_every_evals": 0}, True),
    ("training", {"holdout_fraction": 0}, False),
    ("discovery", {"max_imagined_generations": None}, True),
    ("sim", {"episode_steps": 301}, False),
])
def test_bound_examples(schema, section, values, accepted):
    ok = Draft202012Validator(schema["$defs"][section]).is_valid(values)
    try:
        from_dict(CONFIG_SECTIONS[section], values)
        package = True
    except ConfigError:
        package = False
    assert ok == package == accepted


# -- (d) the paper preset states the package's defaults -------------------------------------


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return a == b


def _defaults_differ(cls, given: dict, where: tuple[str, ...]) -> list[str]:
    hints = typing.get_type_hints(cls)
    defaults = cls()
    out = []
    for key, value in given.items():
        here = (*where, key)
        default = getattr(defaults, key)
        if dataclasses.is_dataclass(hints[key]):
            out += _defaults_differ(hints[key], value, here)
            continue
        if isinstance(default, tuple):
            default = list(default)
        if here in PAPER_DIFFERENCES:
            if value != PAPER_DIFFERENCES[here]:
                out.append(f"{'.'.join(here)} = {value!r}, the deliberate difference is {PAPER_DIFFERENCES[here]!r}")
        elif not _same(value, default):
            out.append(f"{'.'.join(here)} = {value!r}, package default {default!r}")
    return out


def test_paper_preset_states_package_defaults():
    paper = load_yaml(ROOT / "workflow" / "presets" / "paper.yaml")
    problems = []
    for section, cls in CONFIG_SECTIONS.items():
        if section == "archive":
            for task, cfg in paper.get("tasks", {}).items():
                cfg = dict(cfg.get("archive", {}))
                l = cfg.pop("l", None)
                if l is not None and l != get_task(task).archive_l:
                    problems.append(f"tasks.{task}.archive.l = {l}, the task's {get_task(task).archive_l}")
                problems += _defaults_differ(cls, cfg, ("tasks", task, "archive"))
        elif section in paper:
            problems += _defaults_differ(cls, paper[section] or {}, (section,))
    trial = paper.get("navigation", {}).get("trial")
    if trial:
        problems += _defaults_differ(NavigationConfig, trial, ("navigation", "trial"))
    assert not problems, "paper preset differs from the package:\n" + "\n".join(problems)
    # the allow-list only names keys of the package
    for key in PAPER_DIFFERENCES:
        assert key[-1] in {f.name for f in dataclasses.fields(CONFIG_SECTIONS[key[0]])}


def test_a_range_error_names_every_rule_of_the_field():
    """A field bounded below and asked to divide a number: a value breaking either rule
    gets one message that names both, so the user's next try can satisfy them."""
    @dataclasses.dataclass
    class Steps:
        step: int = param(5, ge=2, divides=300)

    for bad in (1, 7):
        with pytest.raises(ConfigError, match=r"^steps\.step must be >= 2 and a divisor of 300, got " + str(bad)):
            check_bounds(Steps(step=bad), "steps")
    check_bounds(Steps(step=10), "steps")
