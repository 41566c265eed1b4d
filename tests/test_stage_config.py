"""daqd.stage_config: a stage's config mapping and a discovery budget, settled before any compute."""

import numpy as np
import pytest

from daqd import h5
from daqd.config import ConfigError
from daqd.stage_config import Budget, deep_merge, parse_config_json, read_config_file, resolve_budget, stage_config


def test_deep_merge_merges_sections_key_by_key_and_leaves_its_inputs_alone():
    base = {"archive": {"eps": 0.2, "l": 0.03}, "discovery": {"batch_size": 50}, "seed": 1}
    override = {"archive": {"l": 0.05}, "discovery": 7, "new": {"a": 1}}
    merged = deep_merge(base, override)
    assert merged == {"archive": {"eps": 0.2, "l": 0.05}, "discovery": 7, "seed": 1, "new": {"a": 1}}
    assert base["archive"] == {"eps": 0.2, "l": 0.03}  # not modified


def test_stage_config_is_empty_without_a_file_or_json():
    assert stage_config() == {} and stage_config(None, "") == {}


def test_json_wins_over_the_file(tmp_path):
    f = tmp_path / "c.json"
    f.write_text('{"archive": {"eps": 0.2}, "training": {"lr": 0.1}}')  # JSON is YAML
    assert stage_config(f, '{"training": {"lr": 0.5}}') == {"archive": {"eps": 0.2}, "training": {"lr": 0.5}}


def test_an_empty_file_is_an_empty_config(tmp_path):
    f = tmp_path / "empty.yaml"
    f.write_text("")
    assert read_config_file(f) == {}


@pytest.mark.parametrize("content, named", [
    (None, "no such file"), ("DIR", "not a file"), (b"\xff\xfe\x00", "not a text file"),
    ("a: [1,\n", "not valid YAML (line"), ("- 1\n- 2\n", "must be a mapping, got list"),
])
def test_a_bad_config_file_is_refused_naming_it(tmp_path, content, named):
    path = tmp_path / "c.yaml"
    if content == "DIR":
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError) as e:
        read_config_file(path)
    assert named in str(e.value) and str(e.value).startswith(f"--config {path}")


@pytest.mark.parametrize("text, named", [("{nope", "not valid JSON"), ("[1]", "must be a JSON object, got list"),
                                         ("3", "got int")])
def test_bad_config_json_is_refused(text, named):
    with pytest.raises(ConfigError, match="--config-json") as e:
        parse_config_json(text)
    assert named in str(e.value)


def test_a_fixed_budget_has_no_source():
    assert resolve_budget(300, None, [100, 300]) == Budget(300, None)


@pytest.mark.parametrize("budget, budget_from, message", [
    (None, None, "give --budget N or --budget-from TRANSFER.h5"),
    (10, "t.h5", "give --budget N or --budget-from TRANSFER.h5, not both"),
])
def test_exactly_one_budget_is_given(budget, budget_from, message):
    with pytest.raises(ConfigError) as e:
        resolve_budget(budget, budget_from)
    assert str(e.value) == message


@pytest.mark.parametrize("snapshots", [[0], [301], [100, 500]])
def test_a_snapshot_the_run_never_reaches_is_refused(snapshots):
    with pytest.raises(ConfigError, match=r"--snapshots .* lie outside \(0, budget=300\]"):
        resolve_budget(300, None, snapshots)


def test_a_budget_below_one_is_refused():
    with pytest.raises(ConfigError, match="at least 1"):
        resolve_budget(0)


def test_the_budget_from_a_transfer_is_its_imagined_size_and_records_the_transfer(tmp_path):
    from daqd.stage_config import file_sha256

    path = h5.write_file(tmp_path / "t.h5", "daqd.transfer", {"x": np.zeros(1)}, attrs={"imagined_size": 42}, seed=3)
    budget = resolve_budget(None, path, [42])
    assert budget.evaluations == 42
    assert budget.source == {"file": str(path), "seed": 3, "imagined_size": 42, "sha256": file_sha256(path)}
    with pytest.raises(ConfigError, match="budget=42"):
        resolve_budget(None, path, [43])


def test_a_budget_from_a_missing_or_foreign_file_names_the_file(tmp_path):
    missing = tmp_path / "none.h5"
    with pytest.raises(FileNotFoundError) as e:
        resolve_budget(None, missing)
    assert e.value.filename == str(missing)
    run = h5.write_file(tmp_path / "r.h5", "daqd.run", {"x": np.zeros(1)}, attrs={}, seed=0)
    with pytest.raises(h5.FormatError, match="expected 'daqd.transfer'"):
        resolve_budget(None, run)
