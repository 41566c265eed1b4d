import os

import h5py
import numpy as np
import pandas as pd
import pytest

from daqd import h5
from daqd.aggregate import TABLE1_ROWS, sample_efficiency, sample_efficiency_long, write_table1
from daqd.experiment import write_run
from daqd.transfer import select_few_shot

from daqd.tasks import get_task

from fakes import fake_run
from files import sha256

OMNI = get_task("omni")


def small_run(seed=0, budget=700, task="omni", algo="qd"):
    run = fake_run(algo, budget, seed, snapshots=(300,), task=task)
    while not run.finished:
        run.step()
    return run


def test_run_file_is_byte_identical_and_readable(tmp_path):
    paths = []
    for i in range(2):
        run = small_run()
        paths.append(write_run(tmp_path / f"run{i}.h5", run, {"task": "omni", "seed": 0}))
    assert sha256(paths[0]) == sha256(paths[1])
    data = h5.read_run(paths[0])
    assert data.n_evals == 700 and data.snapshots == (300,)
    np.testing.assert_array_equal(data.fitness, run.archive.fitness)
    snap = h5.read_run(f"{paths[0]}:300")
    assert snap.n_evals == 300 and len(snap.fitness) <= len(data.fitness)
    assert data.outcome.shape == (len(data.fitness), 3)
    with pytest.raises(h5.FormatError, match="no snapshot at 400"):
        h5.read_run(paths[0], snapshot=400)


def test_readers_reject_wrong_files(tmp_path):
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    with pytest.raises(h5.FormatError, match="not an HDF5 file"):
        h5.read_file(text)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    with pytest.raises(h5.FormatError, match="not a daqd file"):
        h5.read_run(foreign)
    other = h5.write_file(tmp_path / "t.h5", "daqd.transfer", {"x": np.zeros(2)})
    with pytest.raises(h5.FormatError, match="expected 'daqd.run'"):
        h5.read_run(other)
    with h5py.File(other, "a") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(h5.FormatError, match="version 99"):
        h5.read_file(other)
    with pytest.raises(FileNotFoundError):
        h5.read_file(tmp_path / "missing.h5")


def test_failed_write_keeps_the_previous_file(tmp_path):
    path = h5.write_file(tmp_path / "a.h5", "daqd.run", {"x": np.arange(3)})
    before = sha256(path)
    with pytest.raises(TypeError):
        h5.write_file(path, "daqd.run", {"x": np.array([object()])})
    assert sha256(path) == before
    assert [p.name for p in tmp_path.iterdir()] == ["a.h5"]  # no temporary left behind


def test_few_shot_takes_the_lowest_disagreement():
    dis = np.array([0.5, 0.1, 0.9, 0.2, 0.05, 0.3])
    ret = np.array([9.0, 1.0, 8.0, 3.0, 2.0, 7.0])
    chosen, zero = select_few_shot(dis, ret, 3)
    assert list(chosen) == [4, 1, 3]
    assert zero == 3  # best imagined return among the three, not overall
    chosen, zero = select_few_shot(dis, ret, 20)
    assert len(chosen) == 6


def _fake_transfer(path, seed, rows):
    h5.write_file(path, "daqd.transfer", {"x": np.zeros(1)}, attrs={"imagined_size": 50, "summary": rows}, seed=seed)


def test_table1_rows_columns_and_medians(tmp_path):
    transfers, equiv, upper = [], [], []
    for seed in range(3):
        rows = {
            "DA-QD": {"evaluations": 100 + seed, "best_return": 0.1 * seed, "mean_return": 0.05, "repertoire_size": 10 + seed},
            "DA-QD (20-shot)": {"evaluations": 20, "best_return": 0.3, "mean_return": 0.1, "repertoire_size": None},
            "DA-QD (0-shot)": {"evaluations": 1, "best_return": 0.2 + seed, "mean_return": None, "repertoire_size": None},
        }
        transfers.append(tmp_path / f"t{seed}.h5")
        _fake_transfer(transfers[-1], seed, rows)
        for lst, name, budget in ((equiv, "eq", 300), (upper, "up", 700)):
            run = small_run(seed, budget, task="forward")
            lst.append(write_run(tmp_path / f"{name}{seed}.h5", run, {}))
    write_table1(transfers, equiv, upper, tmp_path / "table1.csv")
    csv = pd.read_csv(tmp_path / "table1.csv")
    assert list(csv.algorithm) == TABLE1_ROWS
    assert list(csv.columns[:7]) == ["algorithm", "model", "evaluations", "best_return", "mean_return",
                                     "repertoire_size", "n_seeds"]
    # a transfer that does not record its model is the authors' DA-QD's; QD (Upp. Baseline) is of no model
    assert list(csv.model.fillna("")) == ["daqd", "", "", "daqd", "daqd"]
    assert {f"{c}_{q}" for c in ("evaluations", "best_return") for q in ("q25", "q75")} <= set(csv.columns)
    row = csv.set_index("algorithm")
    assert row.loc["DA-QD", "evaluations"] == 101 and row.loc["DA-QD", "best_return"] == pytest.approx(0.1)
    assert row.loc["QD (Equivalent)", "evaluations"] == 300 and row.loc["QD (Upp. Baseline)", "evaluations"] == 700
    assert np.isnan(row.loc["DA-QD (0-shot)", "mean_return"]) and np.isnan(row.loc["DA-QD (20-shot)", "repertoire_size"])
    assert row.loc["DA-QD (0-shot)", "best_return"] == pytest.approx(1.2)
    assert (csv.n_seeds == 3).all()
    md = (tmp_path / "table1.md").read_text()
    assert "2,705" in md and "| DA-QD (0-shot) | DA-QD |" in md and "| QD (Upp. Baseline) | - |" in md
    long = pd.read_csv(tmp_path / "table1_long.csv")
    assert set(long.source) >= {str(p) for p in transfers}


def test_sample_efficiency_reads_each_run_after_exactly_n_evaluations(tmp_path):
    runs = [small_run(s, 900) for s in range(3)]
    paths = [write_run(tmp_path / f"qd/seed{s}/run.h5", run, {}) for s, run in enumerate(runs)]
    long = sample_efficiency_long(paths)
    assert len(long) == 3 * 900  # a row per real evaluation, not per iteration
    table = sample_efficiency(long, points=18)
    assert list(table.n_evals) == list(range(50, 901, 50))
    at = table.set_index("n_evals")
    # 250 lies inside a batch (100, then 200 at a time): each seed's archive after exactly 250
    sizes = [run.curve_table()["size"][249] for run in runs]
    assert at.loc[250, "size_median"] == np.median(sizes)
    assert sizes != [run.metrics_table()["size"][1] for run in runs]  # not the iteration's end (300)
    final = [len(run.archive) for run in runs]
    assert at.loc[900, "size_median"] == np.median(final)
    assert (table.size_q25 <= table.size_median).all() and (table.size_median <= table.size_q75).all()
    qd = [OMNI.qd_score(run.archive.fitness) for run in runs]
    assert at.loc[900, "qd_score_median"] == pytest.approx(np.median(qd), rel=1e-12)


def test_final_rows_are_listed_by_algorithm_then_seed(tmp_path):
    from daqd.aggregate import write_sample_efficiency

    # runs of different lengths, handed over in no particular order
    specs = [("random", 1, 500), ("qd", 2, 300), ("qd", 0, 500), ("random", 0, 300), ("qd", 1, 400)]
    paths = [write_run(tmp_path / f"{a}/seed{s}/run.h5", small_run(s, b, algo=a), {}) for a, s, b in specs]
    write_sample_efficiency(paths, tmp_path / "se.csv")
    final = pd.read_csv(tmp_path / "se_final.csv")
    assert list(zip(final.algorithm, final.seed)) == [("qd", 0), ("qd", 1), ("qd", 2), ("random", 0), ("random", 1)]
    assert list(final.n_evals) == [500, 400, 300, 300, 500]


def curve(algo, seed, n, qd, size):
    return pd.DataFrame({"algorithm": algo, "seed": seed, "n_evals": n, "qd_score": qd, "size": size,
                         "source": f"{algo}{seed}.h5"})


def ratio_curves() -> pd.DataFrame:
    return pd.concat([
        curve("qd", 0, [100, 1000, 2000, 3000], [1.0, 5.0, 9.0, 12.0], [1, 5, 9, 12]),
        curve("qd", 1, [100, 1000, 2000], [1.0, 4.0, 6.0], [1, 4, 6]),
        curve("daqd", 0, [100, 1000], [1.0, 9.0], [1, 12]),   # QD needs 2000 and 3000
        curve("daqd", 1, [100, 1000], [1.0, 8.0], [1, 4]),    # QD never reaches 8; size at 1000
        curve("random", 0, [100], [0.5], [1]),                 # not model-based: no row
    ])


def test_sample_efficiency_ratio_reads_the_reference_curve():
    from daqd.aggregate import evals_to_reach, sample_efficiency_ratio

    assert evals_to_reach([100, 300, 500], [1.0, 2.0, 3.0], 2.0) == 300
    assert evals_to_reach([100, 300, 500], [1.0, 2.0, 3.0], 3.5) is None

    long = ratio_curves()
    t = sample_efficiency_ratio(long)
    row = t.set_index(["algorithm", "seed", "metric"])
    assert row.loc[("daqd", "0", "qd_score"), "ratio"] == 2.0
    assert row.loc[("daqd", "0", "size"), "ratio"] == 3.0
    assert not row.loc[("daqd", "1", "qd_score"), "reached"]
    assert row.loc[("daqd", "1", "qd_score"), "ratio_text"] == "> 2.00"
    assert row.loc[("daqd", "1", "size"), "ratio"] == 1.0
    # the median of {2, > 2} is a lower bound; of {3, 1} it is 2
    assert row.loc[("daqd", "median", "qd_score"), "ratio_text"] == "> 2.00"
    assert row.loc[("daqd", "median", "size"), "ratio"] == 2.0
    assert set(t.algorithm) == {"daqd"}
    with pytest.raises(ValueError, match="no qd run with seed 5"):
        sample_efficiency_ratio(pd.concat([long, curve("mqd", 5, [100], [1.0], [1])]))


def test_ratio_and_accuracy_from_run_files(tmp_path):
    from daqd.accuracy import per_training_call
    from daqd.aggregate import write_sample_efficiency_ratio
    from daqd.plots import model_accuracy

    paths = []
    for algo in ("qd", "daqd"):
        run = small_run(0, 900, algo=algo)
        paths.append(write_run(tmp_path / f"{algo}.h5", run, {"archive": {"l": 0.05}}))
    table = write_sample_efficiency_ratio(paths, tmp_path / "ratio.csv")
    assert len(table) == 4 and (tmp_path / "ratio.csv").exists()
    # exact to one evaluation: the first count of QD's per-evaluation curve at the target
    qd_curve = h5.read_run(paths[0]).curve
    for row in table[table.seed != "median"].itertuples():
        hit = np.flatnonzero(qd_curve[row.metric] >= row.target)
        expected = int(qd_curve["n_evals"][hit[0]]) if len(hit) else None
        assert (row.reference_evals if row.reached else None) == expected, row.metric
    content = h5.read_file(paths[1], "daqd.run")
    calls = per_training_call(content.data["predictions"], 0.05)
    assert sum(c["records"] for c in calls) == len(content.data["predictions"]["iteration"]) > 0
    out = model_accuracy([paths[1]], tmp_path / "acc.png")
    assert out.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="without prediction records"):
        model_accuracy([paths[0]], tmp_path / "no.png")


def test_per_training_call_summary_on_known_records():
    from daqd.accuracy import per_training_call

    err = np.array([0.01, 0.02, 0.03, 0.04, 0.1, 0.2])
    pred = {
        "iteration": np.array([1, 1, 2, 2, 3, 3]), "training_call": np.array([0, 0, 0, 0, 1, 1]),
        "status": np.array([1, 0, 2, 0, 0, 0]),
        "predicted_descriptors": np.stack([err, np.zeros(6)], 1), "descriptors": np.zeros((6, 2)),
        "predicted_fitness": np.array([0.0, 0, 0, 0, 1, 1]), "fitness": np.array([0.5, 0.5, 0.5, 0.5, 0, 0]),
        "disagreement": err * 3,
    }
    first, second = per_training_call(pred, l=0.01)
    assert first["records"] == 4 and first["iterations"] == [1, 2]
    assert first["descriptor_error_median"] == pytest.approx(0.025)
    assert first["descriptor_error_median_l"] == pytest.approx(2.5)
    assert first["fitness_error_median"] == 0.5 and first["true_positive_rate"] == 0.5
    assert first["disagreement_error_rho"] == pytest.approx(1.0)
    assert second["disagreement_error_rho"] is None  # two records: undefined


def test_sample_efficiency_markdown_reads_every_budget(tmp_path):
    from daqd.aggregate import write_sample_efficiency

    specs = [("qd", s, 900) for s in range(3)] + [("daqd", s, 500) for s in range(3)]
    paths = [write_run(tmp_path / f"{a}/seed{s}/run.h5", small_run(s, b, algo=a), {}) for a, s, b in specs]
    write_sample_efficiency(paths, tmp_path / "se.csv")
    md = (tmp_path / "se.md").read_text().splitlines()
    assert md[0] == "| real evaluations | QD | DA-QD |"
    rows = {line.split(" | ")[0]: line.split(" | ")[1:] for line in md[2:4]}
    assert set(rows) == {"| 500", "| 900"}
    long = sample_efficiency_long(paths)
    qd900 = long[(long.algorithm == "qd") & (long.n_evals == 900)]
    assert rows["| 900"][0] == f"{qd900['size'].median():.0f} / {qd900.qd_score.median():.1f}"
    assert rows["| 900"][1] == "- |"  # DA-QD stopped at 500
    # QD at 500 is the archive of its last iteration within 500 evaluations, seed by seed
    at500 = long[(long.algorithm == "qd") & (long.n_evals <= 500)].sort_values("n_evals").groupby("seed").tail(1)
    assert rows["| 500"][0] == f"{at500['size'].median():.0f} / {at500.qd_score.median():.1f}"


def test_ratio_markdown_names_every_seed_and_the_bound():
    from daqd.aggregate import ratio_markdown, sample_efficiency_ratio

    md = ratio_markdown(sample_efficiency_ratio(ratio_curves())).splitlines()
    assert md[2] == "| DA-QD | QD-score | 1,000 | 2 | 2.00 (0), > 2.00 (1) | **> 2.00** | 2,000 |"
    assert md[3] == "| DA-QD | repertoire size | 1,000 | 2 | 3.00 (0), 1.00 (1) | **2.00** | 2,000 |"
    assert len(ratio_markdown(pd.DataFrame()).splitlines()) == 4  # header, rule, blank, note


def test_navigation_markdown_medians_successes_and_names_failures():
    from daqd.aggregate import NAVIGATION_COLUMNS, navigation_markdown

    rows = []
    for damage, base in (("none", 10), ("1", 40)):
        for seed in range(3):
            for rep, extra in (("daqd", 0), ("qd", 5)):
                ok = not (damage == "1" and rep == "qd" and seed == 1)
                rows.append({"repertoire": rep, "damage": damage, "world": "sim", "seed": seed, "success": ok,
                             "termination": "goal" if ok else "cap", "actions": base + extra + seed if ok else 100,
                             "collisions": 0, "contacts": seed, "final_distance": 0.0, "repertoire_size": 50 + seed,
                             "source": f"t{seed}.h5"})
    md = navigation_markdown(pd.DataFrame(rows, columns=NAVIGATION_COLUMNS)).splitlines()
    assert md[0] == "| damage | world | DA-QD@B | QD@B |"
    assert md[2] == "| none | sim | 11 (10, 11, 12) | 16 (15, 16, 17) |"
    # the failed seed is named, and the median is over the two that reached the goal
    assert md[3] == "| leg 1 removed | sim | 41 (40, 41, 42) | 46 (45, fail (cap), 47) |"
    assert "11 of 12 trials reached the goal" in md[-1] and "8 touched a post" in md[-1]


def test_aggregate_command_prints_the_markdown_it_wrote(tmp_path, capsys):
    from daqd.cli import main

    paths = [write_run(tmp_path / f"{a}.h5", small_run(0, 900, algo=a), {}) for a in ("qd", "daqd")]
    out = tmp_path / "tables/ratio.csv"
    assert main(["aggregate", "sample-efficiency-ratio", "--runs", *map(str, paths), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert (tmp_path / "tables/ratio.md").read_text() in printed and "| DA-QD | QD-score | 900 |" in printed


def test_each_table_writes_exactly_the_files_the_cli_checks(tmp_path, capsys):
    # daqd.cli refuses an output that is an input by the names aggregate.written_files gives
    from daqd.aggregate import written_files
    from daqd.cli import main

    runs = {a: write_run(tmp_path / f"{a}.h5", small_run(0, 400, algo=a), {}) for a in ("qd", "daqd")}
    forward = write_run(tmp_path / "fwd.h5", small_run(0, 300, task="forward"), {})
    upper = write_run(tmp_path / "up.h5", small_run(0, 400, task="forward"), {})
    transfer = tmp_path / "t.h5"
    _fake_transfer(transfer, 0, {"DA-QD": {"evaluations": 100, "best_return": 0.1, "mean_return": 0.05,
                                           "repertoire_size": 10}})
    trial = tmp_path / "trial.h5"
    summary = {"repertoire": "qd", "damage": "none", "world": "sim", "seed": 0, "success": True, "termination": "goal",
               "actions": 7, "collisions": 0, "contacts": 0, "final_distance": 0.1, "repertoire_size": 5}
    h5.write_file(trial, "daqd.navigation_trial", {"poses": np.zeros((1, 3))}, attrs={"summary": summary}, seed=0)
    commands = {
        "table1": ["--transfer", str(transfer), "--qd-equivalent", str(forward), "--qd-upper", str(upper)],
        "sample-efficiency": ["--runs", str(runs["qd"]), str(runs["daqd"])],
        "sample-efficiency-ratio": ["--runs", str(runs["qd"]), str(runs["daqd"])],
        "navigation": ["--trials", str(trial)],
    }
    for table, args in commands.items():
        out = tmp_path / table / "t.csv"
        assert main(["aggregate", table, *args, "--out", str(out)]) == 0, capsys.readouterr().err
        assert sorted(out.parent.iterdir()) == sorted(written_files(table, out)), table


# -- the aggregators check what they are given -------------------------------------------


def _aggregate(capsys, table, *args):
    """(exit code, stderr) of ``daqd aggregate TABLE ARGS``."""
    from daqd.cli import main

    code = main(["aggregate", table, *map(str, args)])
    return code, capsys.readouterr().err.strip()


def _refused(code, err, *named):
    assert code == 2 and len(err.splitlines()) == 1, err
    assert all(str(n) in err for n in named), err


FIG3_CASES = {
    # case -> the runs given (name: (algo, seed, task, config)) and the names the refusal gives
    "forward-run": ({"qd": ("qd", 0, "omni", {}), "fwd": ("qd", 1, "forward", {})}, ("fwd", "forward-task")),
    "seed-twice": ({"a": ("daqd", 0, "omni", {}), "b": ("daqd", 0, "omni", {}), "qd": ("qd", 0, "omni", {})},
                   ("a", "b", "daqd seed 0")),
    "same-file": ({"qd": ("qd", 0, "omni", {}), "daqd": ("daqd", 0, "omni", {}), "again": "daqd"},
                  ("daqd", "again", "same file")),
    "archive-l": ({"qd": ("qd", 0, "omni", {"archive": {"l": 0.01}}), "daqd": ("daqd", 0, "omni", {"archive": {"l": 0.02}})},
                  ("qd", "daqd", "archive.l")),
}


@pytest.mark.parametrize("table", ["sample-efficiency", "sample-efficiency-ratio"])
@pytest.mark.parametrize("case", list(FIG3_CASES))
def test_fig3_inputs_that_do_not_belong_together_are_refused(tmp_path, capsys, table, case):
    specs, named = FIG3_CASES[case]
    paths = {}
    for name, spec in specs.items():
        if isinstance(spec, str):  # another name of the same file
            paths[name] = tmp_path / f"{name}.h5"
            os.link(paths[spec], paths[name])
            continue
        algo, seed, task, config = spec
        paths[name] = write_run(tmp_path / f"{name}.h5", small_run(seed, 300, task=task, algo=algo), config)
    out = tmp_path / "out" / "se.csv"
    code, err = _aggregate(capsys, table, "--runs", *paths.values(), "--out", out)
    _refused(code, err, *[paths[n] if n in paths else n for n in named])
    assert not out.parent.exists()


def _transfer(path, seed, imagined=300, model=None, best=0.1):
    """A transfer file; ``model``: the algorithm its model file records (None: not recorded)."""
    rows = {"DA-QD": {"evaluations": imagined, "best_return": best, "mean_return": 0.05, "repertoire_size": 10},
            "DA-QD (20-shot)": {"evaluations": 20, "best_return": 0.3, "mean_return": 0.1, "repertoire_size": None},
            "DA-QD (0-shot)": {"evaluations": 1, "best_return": 0.2, "mean_return": None, "repertoire_size": None}}
    config = {} if model is None else {"model_config": {"algo": model}}
    h5.write_file(path, "daqd.transfer", {"x": np.zeros(1)}, attrs={"imagined_size": imagined, "summary": rows},
                  config=config, seed=seed)
    return path


def _table1_files(tmp_path, case):
    """(transfers, QD (Equivalent) runs, QD (Upp. Baseline) runs) for two seeds: QD
    (Equivalent) with its budget from its transfer, except where ``case`` breaks it."""
    from daqd.stage_config import budget_source

    transfers = [_transfer(tmp_path / f"t{s}.h5", s, imagined=300 + 100 * s) for s in range(2)]
    equiv, upper = [], []
    for s in range(2):
        source = budget_source(transfers[s])
        algo, task, budget = "qd", "forward", source["imagined_size"]
        if case == "omni-daqd-equivalent" and s == 1:
            algo, task = "daqd", "omni"
        if case == "other-transfer" and s == 1:
            source = budget_source(_transfer(tmp_path / "elsewhere/t1.h5", 1, imagined=400 + 1))
            budget = source["imagined_size"]
        if case == "budget-not-imagined-size" and s == 1:
            budget += 100
        if case == "fixed-budgets-differ":
            source, budget = None, 300 + s
        equiv.append(write_run(tmp_path / f"eq{s}.h5", small_run(s, budget, task=task, algo=algo), {},
                               budget_from=source))
        algo, task = ("daqd", "omni") if case == "omni-daqd-upper" and s == 0 else ("qd", "forward")
        upper.append(write_run(tmp_path / f"up{s}.h5", small_run(s, 800, task=task, algo=algo), {},
                               budget_from=budget_source(transfers[s]) if case == "upper-from-transfer" else None))
    if case == "seed-twice":
        equiv[1] = write_run(tmp_path / "eq1.h5", small_run(0, 300, task="forward"), {},
                             budget_from=budget_source(transfers[0]))
    if case == "same-file-two-roles":
        upper[1] = equiv[1]
    return transfers, equiv, upper


TABLE1_CASES = {
    "omni-daqd-equivalent": ("eq1.h5", "omni-task daqd run", "QD (Equivalent)"),
    "omni-daqd-upper": ("up0.h5", "omni-task daqd run", "QD (Upp. Baseline)"),
    "other-transfer": ("eq1.h5", "elsewhere/t1.h5", "t1.h5"),
    "budget-not-imagined-size": ("eq1.h5", "budget 500", "imagined 400"),
    "fixed-budgets-differ": ("eq0.h5", "eq1.h5", "budget 300"),
    "upper-from-transfer": ("up0.h5", "t0.h5", "QD (Equivalent) run"),
    "seed-twice": ("eq0.h5", "eq1.h5", "seed 0"),
    "same-file-two-roles": ("eq1.h5", "same file"),
}


def test_table1_pairs_each_qd_equivalent_run_with_its_transfer(tmp_path, capsys):
    transfers, equiv, upper = _table1_files(tmp_path, "paired")
    assert h5.attr_json(h5.read_file(equiv[1], datasets=False).attrs, "budget_from")["imagined_size"] == 400
    code, err = _aggregate(capsys, "table1", "--transfer", *transfers, "--qd-equivalent", *equiv,
                           "--qd-upper", *upper, "--out", tmp_path / "table1.csv")
    assert code == 0, err
    long = pd.read_csv(tmp_path / "table1_long.csv")
    assert sorted(long[long.algorithm == "QD (Equivalent)"].evaluations) == [300, 400]


def _two_model_files(tmp_path):
    """Transfers of two seeds for each of two models, each QD (Equivalent) from its own
    transfer, one QD (Upp. Baseline) set."""
    from daqd.stage_config import budget_source

    transfers, equiv, upper = [], [], []
    for s in range(2):
        for model, imagined, best in (("daqd-inv", 500 + s, 0.4), ("daqd", 300 + s, 0.1)):
            t = _transfer(tmp_path / model / f"t{s}.h5", s, imagined=imagined, model=model, best=best)
            transfers.append(t)
            equiv.append(write_run(tmp_path / model / f"eq{s}.h5", small_run(s, imagined, task="forward"), {},
                                   budget_from=budget_source(t)))
        upper.append(write_run(tmp_path / f"up{s}.h5", small_run(s, 800, task="forward"), {}))
    return transfers, equiv, upper


def test_table1_has_a_block_of_rows_per_model_each_qd_equivalent_beside_its_own(tmp_path, capsys):
    transfers, equiv, upper = _two_model_files(tmp_path)
    code, err = _aggregate(capsys, "table1", "--transfer", *transfers, "--qd-equivalent", *equiv,
                           "--qd-upper", *upper, "--out", tmp_path / "table1.csv")
    assert code == 0, err
    table = pd.read_csv(tmp_path / "table1.csv", keep_default_na=False)
    # the authors' model first (the registry's order, not the order given), in the paper's row order
    assert list(zip(table.algorithm, table.model)) == [
        ("DA-QD", "daqd"), ("QD (Equivalent)", "daqd"), ("QD (Upp. Baseline)", ""), ("DA-QD (20-shot)", "daqd"),
        ("DA-QD (0-shot)", "daqd"), ("DA-QD", "daqd-inv"), ("QD (Equivalent)", "daqd-inv"),
        ("DA-QD (20-shot)", "daqd-inv"), ("DA-QD (0-shot)", "daqd-inv")]
    row = table.set_index(["algorithm", "model"])
    # each QD (Equivalent) has its own transfer's budgets (medians of 300, 301 and 500, 501)
    assert row.loc[("QD (Equivalent)", "daqd"), "evaluations"] == 300.5
    assert row.loc[("QD (Equivalent)", "daqd-inv"), "evaluations"] == 500.5
    assert row.loc[("DA-QD", "daqd-inv"), "best_return"] == pytest.approx(0.4)
    assert row.loc[("DA-QD", "daqd"), "best_return"] == pytest.approx(0.1)
    assert (table.n_seeds == 2).all()
    md = (tmp_path / "table1.md").read_text()
    assert "| DA-QD | DA-QD (invariant model) | 500 | 2,705 | 0.400 |" in md
    assert "| QD (Upp. Baseline) | - | 800 |" in md


def test_table1_refuses_a_seed_twice_for_one_model(tmp_path, capsys):
    transfers, equiv, upper = _two_model_files(tmp_path)
    again = _transfer(tmp_path / "again.h5", 0, model="daqd")
    code, err = _aggregate(capsys, "table1", "--transfer", *transfers, again, "--qd-equivalent", *equiv,
                           "--qd-upper", *upper, "--out", tmp_path / "table1.csv")
    _refused(code, err, "again.h5", "seed 0 of the daqd model")


@pytest.mark.parametrize("case", list(TABLE1_CASES))
def test_table1_inputs_that_do_not_belong_together_are_refused(tmp_path, capsys, case):
    transfers, equiv, upper = _table1_files(tmp_path, case)
    out = tmp_path / "out" / "table1.csv"
    code, err = _aggregate(capsys, "table1", "--transfer", *transfers, "--qd-equivalent", *equiv,
                           "--qd-upper", *upper, "--out", out)
    _refused(code, err, *TABLE1_CASES[case])
    assert not out.parent.exists()


def _trial(path, **summary):
    base = {"repertoire": "qd", "damage": "none", "world": "sim", "seed": 0, "success": True, "termination": "goal",
            "actions": 7, "collisions": 0, "contacts": 0, "final_distance": 0.1, "repertoire_size": 5}
    h5.write_file(path, "daqd.navigation_trial", {"poses": np.zeros((1, 3))}, attrs={"summary": {**base, **summary}},
                  seed=0)
    return path


def test_navigation_counts_each_trial_once(tmp_path, capsys):
    a, b = _trial(tmp_path / "a.h5"), _trial(tmp_path / "b.h5", seed=1)
    out = tmp_path / "out" / "nav.csv"
    _refused(*_aggregate(capsys, "navigation", "--trials", a, b, a, "--out", out), a, "same file")
    c = _trial(tmp_path / "c.h5", seed=1, actions=9)  # the same trial as b, by another file
    _refused(*_aggregate(capsys, "navigation", "--trials", a, b, c, "--out", out), b, c, "damage none, world sim, seed 1")
    assert not out.parent.exists()
    code, err = _aggregate(capsys, "navigation", "--trials", a, b, "--out", out)
    assert code == 0 and len(pd.read_csv(out)) == 2, err
