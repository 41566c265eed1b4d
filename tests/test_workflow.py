"""The Snakemake workflow: lint, DAG shape, config validation, rerun semantics and
(marked slow) the smoke preset end to end, locally and through an executor plugin.

Every test works on a temporary copy of the workflow (Snakefile, config.yaml,
workflow/), so results/ and .snakemake/ of the checkout are never touched. The copy
runs the daqd installed in this environment (`pip install -e .`); only the
rerun-trigger tests that edit package sources copy daqd/ as well, and never run it.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from pathlib import Path

import h5py
import pandas as pd
import pytest
import yaml

from workflows import BUDGET3000, PAPER, REPO, SMOKE, copy_workflow, sha256, snakemake
TABLE1_ROWS = ["DA-QD", "QD (Equivalent)", "QD (Upp. Baseline)", "DA-QD (20-shot)", "DA-QD (0-shot)"]
TABLE1_VALUES = ["evaluations", "best_return", "mean_return", "repertoire_size"]


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def job_counts(output: str) -> dict[str, int]:
    """The first 'job count' table of a dry run."""
    counts, inside = {}, False
    for line in output.splitlines():
        if re.match(r"^job\s+count\s*$", line):
            inside = True
            continue
        if inside:
            if line.startswith("---"):
                continue
            m = re.match(r"^(\S+)\s+(\d+)\s*$", line)
            if not m:
                break
            if m.group(1) != "total":
                counts[m.group(1)] = int(m.group(2))
    return counts


def dry_run(workdir: Path, *args) -> dict[str, int]:
    out = snakemake(workdir, "-n", *args).stdout
    if "Nothing to be done" in out:
        return {}
    counts = job_counts(out)
    assert counts, out
    return counts


def merged_config(*configfiles) -> dict:
    def merge(a, b):
        for k, v in b.items():
            a[k] = merge(a.get(k, {}), v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
        return a

    config = yaml.safe_load((REPO / "config.yaml").read_text())
    for f in configfiles:
        config = merge(config, yaml.safe_load((REPO / f).read_text()))
    return config


def expected_jobs(config: dict) -> dict[str, int]:
    s = len(config["seeds"])
    algos = config["sample_efficiency"]["algorithms"]
    nav = config["navigation"]
    n_nav = len(nav["repertoires"]) * len(nav["damages"]) * len(nav["worlds"]) * s
    from daqd.algorithms import ALGORITHMS

    from daqd.repertoires import REPERTOIRES

    checked = [a for a in algos if ALGORITHMS[a].model_based]  # M-QD's model too
    # a transfer per dynamics model of Fig. 3
    table1_models = [a for a in algos if ALGORITHMS[a].writes_model] or ["daqd"]
    navigated = {REPERTOIRES[r].algorithm for r in nav["repertoires"]}
    writers = sorted(set(checked) | set(table1_models) | {a for a in navigated if ALGORITHMS[a].model_based})
    per_model = config["continual"]["qd_equivalent"] == "imagined"
    baselines = [a for a in algos if a not in writers]
    # the long omni QD run is needed by navigation even if Fig. 3 leaves QD out
    if "qd" not in baselines and {"qd", "qd_upper"} & set(nav["repertoires"]):
        baselines.append("qd")
    return {
        "discover": len(baselines) * s,
        "discover_model": len(writers) * s,
        "model_check": len(checked) * s,
        "plot_model_check": int(bool(checked)),
        # QD (Upp. Baseline), and QD (Equivalent) per model (budget from its transfer) or one fixed set
        "discover_forward": (1 + (len(table1_models) if per_model else 1)) * s,
        "transfer": len(table1_models) * s,
        "navigate": n_nav,
        "table1": 1,
        "sample_efficiency": 1,
        "navigation_table": 1,
        "plot_sample_efficiency": 1,
        "plot_repertoire": 1,
        "plot_navigation": 1,
        "plot_navigation_paths": 1,
        "sample_efficiency_ratio": int(any(ALGORITHMS[a].model_based for a in algos)),
        "plot_model_accuracy": int(any(ALGORITHMS[a].model_based for a in algos)),
        "render_skills": 1,
        "render_navigation": len(nav["repertoires"]),
        "all": 1,
    }


#: the jobs a change to the navigation trials reruns: the trials and everything drawn from them
TRIAL_DOWNSTREAM = ("navigate", "navigation_table", "plot_navigation", "plot_navigation_paths", "render_navigation", "all")


def write_yaml(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def wf(tmp_path) -> Path:
    return copy_workflow(tmp_path / "wf")


def touched_workflow(tmp_path, *configfiles) -> Path:
    """A copy whose every output exists and is recorded as up to date (params, code
    and inputs as now), without running anything: `--touch` over placeholder files.
    Carries its own daqd/ so that tests can edit sources."""
    wf = copy_workflow(tmp_path / "touched", with_package=True)
    cf = [a for f in configfiles for a in ("--configfile", f)]
    out = snakemake(wf, "--dry-run", "--quiet", "rules", "--summary", *cf).stdout
    for line in out.splitlines()[1:]:
        path = line.split("\t")[0]
        if path.startswith("results/"):
            (wf / path).parent.mkdir(parents=True, exist_ok=True)
            (wf / path).write_text("placeholder\n")
    # --forceall: record metadata (params, code, inputs) of every job, not only stale ones
    snakemake(wf, "-c1", "--touch", "--forceall", *cf)
    assert dry_run(wf, *cf) == {}
    return wf


# --------------------------------------------------------------------------------------
# static checks and the DAG
# --------------------------------------------------------------------------------------


def test_lint_is_clean(wf):
    proc = snakemake(wf, "--lint", check=False)
    assert proc.returncode == 0, proc.stdout
    assert "Congratulations" in proc.stdout


def test_default_dry_run_lists_every_experiment(wf):
    assert dry_run(wf) == expected_jobs(merged_config())


def test_table1_target_needs_only_its_stages(wf):
    s = len(merged_config()["seeds"])
    # both DA-QDs' models: a transfer and a QD (Equivalent) each, one QD (Upp. Baseline)
    assert dry_run(wf, "results/table1.csv") == {
        "discover_model": 2 * s, "transfer": 2 * s, "discover_forward": 3 * s, "table1": 1,
    }


@pytest.mark.parametrize("preset", [SMOKE, PAPER, BUDGET3000])
def test_presets_validate_and_build(wf, preset):
    assert dry_run(wf, "--configfile", preset) == expected_jobs(merged_config(preset))


def test_budget3000_preset_runs_qd_as_the_default_pipeline_does(wf):
    """Its QD runs are the default's (so they can be copied over): the same command."""
    def qd_commands(*args):
        out = snakemake(wf, "results/sample_efficiency_ratio.csv", "-n", "-p", "-c2", *args).stdout
        return sorted(l.strip() for l in out.splitlines() if "daqd discover" in l and "--algo qd " in l)

    default = qd_commands()
    assert len(default) == 3 and qd_commands("--configfile", BUDGET3000) == default
    cfg = merged_config(BUDGET3000)
    assert cfg["sample_efficiency"]["budget"]["daqd-inv"] == cfg["sample_efficiency"]["budget"]["daqd"] == 3000


def test_paper_preset_holds_the_paper_budgets():
    cfg = merged_config(PAPER)
    assert len(cfg["seeds"]) == 10
    assert cfg["sample_efficiency"]["budget"] == {"random": 10**6, "qd": 10**6, "mqd": 10**6, "daqd": 5 * 10**4,
                                                 "daqd-inv": 5 * 10**4, "map-elites": 10**6}
    assert "daqd-inv" not in cfg["sample_efficiency"]["algorithms"]  # the paper's algorithms only
    assert cfg["continual"] == {"imagined": 10**5, "few_shot": 20, "qd_equivalent": 3000, "qd_upper": 10**5}
    assert cfg["navigation"]["qd_snapshot"] == 5 * 10**4
    assert cfg["navigation"]["trial"]["max_actions"] == 100


def test_commands_carry_the_config(wf):
    """Shell commands: config subtrees as quoted JSON, threads as --workers, the QD@B
    snapshot (stored by the long QD run, read by navigation) and --budget-from."""
    out = snakemake(wf, "-n", "-p", "--configfile", SMOKE, "-c2").stdout
    b = merged_config(SMOKE)["sample_efficiency"]["budget"]["daqd"]
    assert re.search(r"daqd discover --task omni --algo qd --budget \d+ --seed 0 --workers 2 --snapshots " + str(b), out)
    assert f"--repertoire results/discovery/omni/qd/seed0/run.h5:{b} " in out
    assert "--repertoire results/discovery/omni/qd/seed0/run.h5 " in out  # QD@upper: final archive
    assert "--budget-from results/transfer/daqd/seed0/transfer.h5" in out
    assert "--config-json '{\"archive\":" in out
    # random / QD do not receive (and do not rerun for) model hyperparameters
    qd_cmd = next(l for l in out.splitlines() if "--algo qd " in l)
    assert "ensemble" not in qd_cmd and "direct" not in qd_cmd
    daqd_cmd = next(l for l in out.splitlines() if "--algo daqd " in l)
    assert '"ensemble":' in daqd_cmd and "--model-out" in daqd_cmd


def test_a_registry_algorithm_joins_fig3_when_listed(wf):
    """MAP-Elites is in the registry, not in the default list: listing it is enough."""
    extra = write_yaml(wf / "me.yaml", {"sample_efficiency": {"algorithms": ["qd", "daqd", "map-elites"]}})
    out = snakemake(wf, "-n", "-p", "--configfile", SMOKE, extra, "-c2").stdout
    cmd = next(l for l in out.splitlines() if "--algo map-elites " in l)
    assert "results/discovery/omni/map-elites/seed0/run.h5" in cmd and '"grid":' in cmd and '"archive":' not in cmd
    assert "map-elites/seed0/run.h5" in next(l for l in out.splitlines() if "aggregate sample-efficiency " in l)
    # an algorithm listed without a budget stops with a message naming it
    bad = write_yaml(wf / "bad.yaml", {"sample_efficiency": {"algorithms": ["qd", "daqd", "map-elites"],
                                                             "budget": {"map-elites": None}}})
    proc = snakemake(wf, "-n", "--configfile", SMOKE, bad, check=False)
    assert proc.returncode != 0 and "map-elites" in proc.stdout


def test_slurm_profile_sets_threads_and_resources(wf):
    # (a dry run caps threads at --cores; on the cluster each job gets its set-threads)
    out = snakemake(
        wf, "-n", "-p", "--configfile", PAPER, "--workflow-profile", "workflow/profiles/slurm",
        "--cores", "64", "results/table1.csv",
    ).stdout
    assert "Using workflow specific profile workflow/profiles/slurm" in out
    assert re.search(r"daqd discover --task omni --algo daqd .* --workers 32 ", out)
    assert re.search(r"daqd transfer .* --workers 32 ", out)
    # no placeholder account or partition reaches sbatch (they are optional, set by the user)
    assert "<account>" not in out and "<partition>" not in out
    assert re.search(r"runtime=1440\b", out)  # discover_model, "1440 * attempt"


# --------------------------------------------------------------------------------------
# config validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "override, named",
    [
        ({"discovery": {"batch_sise": 200}}, "batch_sise"),
        ({"navigation": {"trial": {"mcts": {"itterations": 5}}}}, "itterations"),
        ({"seed": [0]}, "seed"),
        ({"sample_efficiency": {"budget": {"qd": "many"}}}, "many"),
        ({"continual": {"imagined": 0}}, "imagined"),
        ({"navigation": {"damages": [7]}}, "damages"),
        ({"sample_efficiency": {"algorithms": ["daqd", "me"]}}, "me"),
    ],
)
def test_bad_config_stops_with_a_message_naming_it(wf, override, named):
    bad = write_yaml(wf / "bad.yaml", override)
    proc = snakemake(wf, "-n", "--configfile", bad, check=False)
    assert proc.returncode != 0
    assert "Error validating config file" in proc.stdout, proc.stdout
    assert named in proc.stdout, proc.stdout


@pytest.mark.parametrize("override, named", [
    ({"seed": [0]}, ["(top level)", "'seed' was unexpected", "additionalProperties"]),
    ({"discovery": {"batch_sise": 200}}, ["discovery:", "'batch_sise' was unexpected", "additionalProperties"]),
    ({"navigation": {"damages": [7]}}, ["navigation.damages[0]: 7", "oneOf"]),
])
def test_a_schema_error_names_the_key_and_the_rule_not_the_schema(wf, override, named):
    proc = snakemake(wf, "-n", "--configfile", write_yaml(wf / "bad.yaml", override), check=False)
    assert proc.returncode != 0 and all(n in proc.stdout for n in named), proc.stdout
    assert len(proc.stdout.splitlines()) < 10 and "description" not in proc.stdout, proc.stdout


@pytest.mark.parametrize("override, named", [({"seeds": [0, 2**63]}, "[0, 2^63)"),
                                             ({"seeds": [2**64 + 1]}, "[0, 2^63)"),
                                             ({"navigation": {"trial": {"maze": "nope"}}}, "unknown map 'nope'"),
                                             ({"navigation": {"trial": {"maze": "no/such.txt"}}}, "no/such.txt")])
def test_seeds_and_the_maze_are_checked_by_a_dry_run(wf, override, named):
    proc = snakemake(wf, "-n", "--configfile", write_yaml(wf / "bad.yaml", override), check=False)
    assert proc.returncode != 0 and named in proc.stdout, proc.stdout


def test_values_the_package_refuses_stop_the_dry_run(wf):
    """The schema cannot say that physics_step must divide the 10 ms control step; the
    package's typed configs can, and the workflow asks them before any job."""
    for override, named in [({"sim": {"physics_step": 0.003}}, "physics_step"),
                            ({"ensemble": {"hidden": [8, 8, 8]}}, "ensemble.weight_decay")]:
        bad = write_yaml(wf / "bad.yaml", override)
        proc = snakemake(wf, "-n", "--configfile", bad, check=False)
        assert proc.returncode != 0 and named in proc.stdout, proc.stdout


def test_cross_field_check(wf):
    bad = write_yaml(wf / "bad.yaml", {"navigation": {"qd_snapshot": 10**9}})
    proc = snakemake(wf, "-n", "--configfile", bad, check=False)
    assert proc.returncode != 0 and "navigation.qd_snapshot" in proc.stdout, proc.stdout


def _schema():
    return yaml.safe_load((REPO / "workflow/schemas/config.schema.yaml").read_text())


def _closed(node, path="$"):
    """Every object schema is closed (additionalProperties: false)."""
    if isinstance(node, dict):
        if node.get("type") == "object":
            assert node.get("additionalProperties") is False, f"{path} is not closed"
        for k, v in node.items():
            _closed(v, f"{path}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _closed(v, f"{path}[{i}]")


def test_schema_is_closed_everywhere():
    _closed(_schema())


STAGE_CONFIGS = {
    "sim": ("daqd.hexapod.sim", "SimConfig"),
    "archive": ("daqd.qd.archive", "ArchiveConfig"),
    "discovery": ("daqd.qd.discovery", "DiscoveryConfig"),
    "ensemble": ("daqd.models.ensemble", "EnsembleConfig"),
    "training": ("daqd.models.training", "TrainingConfig"),
    "direct": ("daqd.models.direct", "DirectConfig"),
}


@pytest.mark.parametrize("name", sorted(STAGE_CONFIGS))
def test_schema_mirrors_the_package_configs(name):
    """The schema knows exactly the keys the CLI accepts, so a key the package does not
    know fails at validation instead of deep inside a job (and vice versa)."""
    module, cls = STAGE_CONFIGS[name]
    fields = {f.name for f in dataclasses.fields(getattr(importlib.import_module(module), cls)) if f.init}
    assert set(_schema()["$defs"][name]["properties"]) == fields


def test_schema_mirrors_the_navigation_config():
    from daqd.navigation.gp import GPConfig
    from daqd.navigation.mcts import MCTSConfig
    from daqd.navigation.rte import NavigationConfig

    def names(cls):
        return {f.name for f in dataclasses.fields(cls) if f.init}

    trial = _schema()["$defs"]["navigation_trial"]["properties"]
    # damage and world come from the job's wildcards, sim from the top-level `sim`
    assert set(trial) == names(NavigationConfig) - {"damage", "world", "sim"}
    assert set(trial["gp"]["properties"]) == names(GPConfig)
    assert set(trial["mcts"]["properties"]) == names(MCTSConfig)


def test_config_subtrees_are_accepted_by_the_package():
    """config.yaml and the presets build the package's typed configs without error."""
    from daqd.config import from_dict

    for files in [(), (SMOKE,), (PAPER,)]:
        cfg = merged_config(*files)
        subtrees = {"sim": cfg["sim"], "discovery": cfg["discovery"], "ensemble": cfg["ensemble"],
                    "training": cfg["training"], "direct": cfg["direct"]}
        for task in ("omni", "forward"):
            subtrees["archive"] = cfg["tasks"][task]["archive"]
            for name, (module, cls) in STAGE_CONFIGS.items():
                from_dict(getattr(importlib.import_module(module), cls), subtrees[name], name)
        from daqd.navigation.rte import NavigationConfig

        for damage in cfg["navigation"]["damages"]:
            trial = {**cfg["navigation"]["trial"], "sim": cfg["sim"]}
            from_dict(NavigationConfig, {**trial, "damage": [] if damage == "none" else [damage]})


# --------------------------------------------------------------------------------------
# package sources as inputs
# --------------------------------------------------------------------------------------


def test_package_edits_rerun_exactly_the_stages_that_run_them(tmp_path):
    wf = touched_workflow(tmp_path, SMOKE)
    cf = ("--configfile", SMOKE)
    full = expected_jobs(merged_config(SMOKE))

    with open(wf / "daqd/plots.py", "a") as f:
        f.write("\n# edited\n")
    assert dry_run(wf, *cf) == {"plot_sample_efficiency": 1, "plot_repertoire": 1, "plot_navigation": 1,
                                "plot_navigation_paths": 1, "plot_model_accuracy": 1, "plot_model_check": 1,
                                "all": 1}
    snakemake(wf, "-c1", "--touch", *cf)

    with open(wf / "daqd/navigation/rte.py", "a") as f:
        f.write("\n# edited\n")
    # render.py replays trials with RTE's world: the skill sheet reruns too
    assert dry_run(wf, *cf) == {k: full[k] for k in (*TRIAL_DOWNSTREAM, "render_skills")}
    snakemake(wf, "-c1", "--touch", *cf)

    with open(wf / "daqd/models/ensemble.py", "a") as f:
        f.write("\n# edited\n")
    jobs = dry_run(wf, *cf)
    # M-QD, whose surrogate module imports the ensemble's helpers, and both DA-QDs
    assert jobs.get("discover_model") == 3 and "transfer" in jobs and "discover" not in jobs
    snakemake(wf, "-c1", "--touch", *cf)

    with open(wf / "daqd/cli.py", "a") as f:
        f.write("\n# edited\n")
    assert dry_run(wf, *cf) == {}


def test_editing_accuracy_reruns_the_figure_that_uses_it(tmp_path):
    """accuracy.py is run by the model-accuracy figure (through plots.py), so an edit
    reruns it; it is code of no other stage (nothing else is planned)."""
    wf = touched_workflow(tmp_path, SMOKE)
    with open(wf / "daqd/accuracy.py", "a") as f:
        f.write("\n# edited\n")
    jobs = dry_run(wf, "--configfile", SMOKE)
    assert jobs.get("plot_model_accuracy") == 1
    assert set(jobs) <= {"plot_sample_efficiency", "plot_repertoire", "plot_navigation", "plot_navigation_paths",
                         "plot_model_accuracy", "plot_model_check", "all"}, jobs


def test_params_changes_rerun_only_the_stage_they_touch(tmp_path):
    wf = touched_workflow(tmp_path, SMOKE)
    full = expected_jobs(merged_config(SMOKE))

    def with_override(name, override):
        return dry_run(wf, "--configfile", SMOKE, write_yaml(wf / name, override))

    # navigation hyperparameters: the trials and what is drawn from them
    nav = with_override("nav.yaml", {"navigation": {"trial": {"max_actions": 4}}})
    assert nav == {k: full[k] for k in TRIAL_DOWNSTREAM}
    # how skills are drawn: the skill sheet only (the replays draw trials, at their own size)
    assert with_override("render.yaml", {"render": {"fps": 5}}) == {"render_skills": 1, "all": 1}
    # the M-QD surrogate: the M-QD run, its model check and Fig. 3 only
    assert with_override("direct.yaml", {"direct": {"hidden": 8}}) == {
        "discover_model": 1, "model_check": 1, "plot_model_check": 1, "sample_efficiency": 1,
        "plot_sample_efficiency": 1, "sample_efficiency_ratio": 1, "plot_model_accuracy": 1, "all": 1,
    }
    # few-shot count: each model's transfer, then Table I (QD (Equivalent) reads the transfer file)
    assert with_override("few.yaml", {"continual": {"few_shot": 3}}) == {
        "transfer": 2, "discover_forward": 2, "table1": 1, "all": 1,
    }
    # the upper QD budget: one forward run and Table I
    assert with_override("upper.yaml", {"continual": {"qd_upper": 201}}) == {
        "discover_forward": 1, "table1": 1, "all": 1,
    }
    # a new seed: only that seed's jobs plus the aggregates
    seeds = with_override("seeds.yaml", {"seeds": [0, 1]})
    assert seeds["discover_model"] == full["discover_model"] and seeds["navigate"] == full["navigate"]
    # threads are not hyperparameters: nothing reruns
    assert dry_run(wf, "--configfile", SMOKE, "--set-threads", "discover=1", "-c1") == {}


# --------------------------------------------------------------------------------------
# end to end: the smoke preset (slow)
# --------------------------------------------------------------------------------------


# (the `smoke` fixture, session-wide: tests/conftest.py)


@pytest.mark.slow
def test_smoke_table1(smoke):
    df = pd.read_csv(smoke / "results/table1.csv")
    few_shot = merged_config(SMOKE)["continual"]["few_shot"]
    # the few-shot row named after the smoke preset's count, not the paper's 20
    rows = [r.replace("20-shot", f"{few_shot}-shot") for r in TABLE1_ROWS]
    # the authors' model's block in the paper's order, then the invariant model's (no QD (Upp. Baseline))
    assert list(df["algorithm"]) == rows + [r for r in rows if r != "QD (Upp. Baseline)"]
    assert list(df.model.fillna("")) == ["daqd", "daqd", "", "daqd", "daqd"] + ["daqd-inv"] * 4
    df = df[df.model.fillna("daqd") == "daqd"]
    assert list(df.columns[:7]) == ["algorithm", "model", *TABLE1_VALUES, "n_seeds"]
    for v in TABLE1_VALUES:
        assert f"{v}_q25" in df.columns and f"{v}_q75" in df.columns
    assert (df["n_seeds"] == 1).all()
    rows = df.set_index("algorithm")
    assert rows.loc[f"DA-QD ({few_shot}-shot)", "evaluations"] == few_shot
    assert rows.loc["DA-QD (0-shot)", "evaluations"] == 1
    assert pd.isna(rows.loc["DA-QD (0-shot)", "mean_return"])
    assert pd.isna(rows.loc[f"DA-QD ({few_shot}-shot)", "repertoire_size"])
    assert rows.loc["QD (Upp. Baseline)", "evaluations"] >= merged_config(SMOKE)["continual"]["qd_upper"]
    assert (smoke / "results/table1.md").stat().st_size > 0


@pytest.mark.slow
def test_smoke_artefacts(smoke):
    formats = {
        "results/discovery/omni/daqd/seed0/run.h5": "daqd.run",
        "results/discovery/omni/daqd/seed0/model.h5": "daqd.dynamics_model",
        "results/discovery/omni/qd/seed0/run.h5": "daqd.run",
        "results/discovery/forward/qd_equivalent-daqd/seed0/run.h5": "daqd.run",
        "results/transfer/daqd/seed0/transfer.h5": "daqd.transfer",
        "results/navigation/qd/1/reality-gap/seed0/trial.h5": "daqd.navigation_trial",
    }
    for path, fmt in formats.items():
        with h5py.File(smoke / path, "r") as f:
            assert f.attrs["format"] == fmt, path
            assert int(f.attrs["format_version"]) >= 1
            assert int(f.attrs["seed"]) == 0
    b = merged_config(SMOKE)["sample_efficiency"]["budget"]["daqd"]
    with h5py.File(smoke / "results/discovery/omni/qd/seed0/run.h5", "r") as f:
        assert f"eval_{b}" in f["snapshots"]  # QD@B for navigation
    for csv in ("sample_efficiency", "navigation", "sample_efficiency_ratio"):
        assert len(pd.read_csv(smoke / f"results/{csv}.csv")) > 0
    ratio = pd.read_csv(smoke / "results/sample_efficiency_ratio.csv")
    assert set(ratio.algorithm) == {"mqd", "daqd", "daqd-inv"} and "median" in set(ratio.seed.astype(str))
    # exact to one evaluation: the reference evaluations are QD's curve's first crossing
    import numpy as np

    from daqd import h5

    qd_curve = h5.read_run(smoke / "results/discovery/omni/qd/seed0/run.h5").curve
    for row in ratio[ratio.seed.astype(str) != "median"].itertuples():
        if row.reached:
            first = int(qd_curve["n_evals"][np.flatnonzero(qd_curve[row.metric] >= row.target)[0]])
            assert row.reference_evals == first
    checks = [pd.read_csv(smoke / f"results/model_check/{a}/seed0.csv") for a in ("mqd", "daqd", "daqd-inv")]
    assert all(len(c) == 2 for c in checks)  # the snapshot at 150 and the final model
    assert len(pd.read_csv(smoke / "results/navigation.csv")) == expected_jobs(merged_config(SMOKE))["navigate"]
    for png in ("sample_efficiency", "repertoire_omni", "navigation", "navigation_paths", "model_accuracy"):
        assert (smoke / f"results/figures/{png}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for rule in ("discover", "transfer", "navigate"):
        assert list((smoke / "benchmarks" / rule).glob("*.tsv")), rule
    assert (smoke / "logs/transfer/daqd_seed0.log").exists()


@pytest.mark.slow
def test_smoke_second_invocation_does_nothing(smoke):
    out = snakemake(smoke, "-n", "--configfile", SMOKE).stdout
    assert "Nothing to be done" in out, out


@pytest.mark.slow
def test_smoke_params_change_reruns_only_its_stage(smoke):
    override = write_yaml(smoke / "nav.yaml", {"navigation": {"trial": {"max_actions": 2}}})
    counts = dry_run(smoke, "--configfile", SMOKE, override)
    full = expected_jobs(merged_config(SMOKE))
    assert counts == {k: full[k] for k in TRIAL_DOWNSTREAM}
    summary = snakemake(smoke, "--summary", "--configfile", SMOKE, override).stdout
    trial = next(l for l in summary.splitlines() if l.startswith("results/navigation/daqd/none/sim/seed0/"))
    assert "params changed" in trial
    run = next(l for l in summary.splitlines() if l.startswith("results/discovery/omni/daqd/seed0/run.h5"))
    assert "ok" in run and "no update" in run


@pytest.mark.slow
def test_smoke_report(smoke):
    snakemake(smoke, "--configfile", SMOKE, "--report", "results/report.html")
    assert (smoke / "results/report.html").stat().st_size > 0


TRIALS = ["results/navigation/daqd/1/reality-gap/seed0/trial.h5",
          "results/navigation/qd/none/sim/seed0/trial.h5"]


@pytest.mark.slow
def test_cluster_generic_executor_runs_the_same_snakefile(smoke):
    """Jobs go through an executor plugin (each a separate `bash` submission that
    re-enters Snakemake in remote mode), with the Snakefile unchanged."""
    proc = snakemake(
        smoke, "--executor", "cluster-generic", "--cluster-generic-submit-cmd", "bash",
        "-j", "2", "--latency-wait", "5", "--configfile", SMOKE, "--force", *TRIALS,
    )
    assert "Provided remote nodes: 2" in proc.stdout and "--mode remote" in proc.stdout, proc.stdout
    assert "2 of 2 steps (100%) done" in proc.stdout, proc.stdout
    for t in TRIALS:
        with h5py.File(smoke / t, "r") as f:
            assert f.attrs["format"] == "daqd.navigation_trial"


@pytest.mark.slow
def test_smoke_rerun_is_byte_identical_and_stops_the_cascade(smoke):
    """The trials forced again above come out byte for byte the same (files are pure
    functions of code, config and seed), so nothing downstream is out of date."""
    assert [sha256(smoke / t) for t in TRIALS] == [smoke.hashes[t] for t in TRIALS]
    assert "Nothing to be done" in snakemake(smoke, "-n", "--configfile", SMOKE).stdout
