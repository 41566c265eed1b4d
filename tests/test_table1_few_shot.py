"""Table I's few-shot row is named after the count the transfers evaluated, not the paper's 20."""

import numpy as np
import pandas as pd

from daqd import h5
from daqd.aggregate import (STORED_FEW_SHOT, TABLE1_ROWS, few_shot_count, few_shot_label, table1_rows,
                            write_table1)
from daqd.cli import main
from daqd.experiment import write_run

from fakes import fake_run


def _run(seed, budget):
    run = fake_run("qd", budget, seed, task="forward")
    while not run.finished:
        run.step()
    return run


def _transfer(path, seed, few_shot):
    """A transfer file as daqd.transfer writes one: the few-shot row stored under its fixed
    key, the count in the config (None: a file that does not record it)."""
    rows = {"DA-QD": {"evaluations": 300, "best_return": 0.1, "mean_return": 0.05, "repertoire_size": 10},
            STORED_FEW_SHOT: {"evaluations": few_shot or 20, "best_return": 0.3, "mean_return": 0.1,
                              "repertoire_size": None},
            "DA-QD (0-shot)": {"evaluations": 1, "best_return": 0.2, "mean_return": None, "repertoire_size": None}}
    config = {} if few_shot is None else {"few_shot": few_shot}
    return h5.write_file(path, "daqd.transfer", {"x": np.zeros(1)}, attrs={"imagined_size": 300, "summary": rows},
                         config=config, seed=seed)


def _table1(tmp_path, counts):
    transfers = [_transfer(tmp_path / f"t{s}.h5", s, n) for s, n in enumerate(counts)]
    equiv = [write_run(tmp_path / f"eq{s}.h5", _run(s, 300), {}) for s in range(len(counts))]
    upper = [write_run(tmp_path / f"up{s}.h5", _run(s, 500), {}) for s in range(len(counts))]
    return transfers, equiv, upper


def test_labels():
    assert few_shot_label(5) == "DA-QD (5-shot)"
    assert table1_rows() == TABLE1_ROWS and table1_rows(20) == TABLE1_ROWS
    assert table1_rows(5) == ["DA-QD", "QD (Equivalent)", "QD (Upp. Baseline)", "DA-QD (5-shot)", "DA-QD (0-shot)"]


def test_the_smoke_count_names_the_row(tmp_path):
    transfers, equiv, upper = _table1(tmp_path, [5, 5])
    assert few_shot_count(transfers) == 5
    write_table1(transfers, equiv, upper, tmp_path / "table1.csv")
    table = pd.read_csv(tmp_path / "table1.csv")
    assert list(table.algorithm) == table1_rows(5)
    row = table.set_index("algorithm").loc["DA-QD (5-shot)"]
    assert row.evaluations == 5 and row.n_seeds == 2 and np.isnan(row.repertoire_size)
    long = pd.read_csv(tmp_path / "table1_long.csv")
    assert "DA-QD (20-shot)" not in set(long.algorithm) and (long.algorithm == "DA-QD (5-shot)").sum() == 2
    md = (tmp_path / "table1.md").read_text()
    # beside the paper's 20-shot numbers, and said so
    assert "| DA-QD (5-shot) | DA-QD | 5 | 20 | 0.300 | 0.330 |" in md and "20-shot" not in md.split("\n\n")[0]
    assert "Paper beside DA-QD (5-shot): its DA-QD (20-shot) row." in md


def test_the_paper_count_and_files_without_one_keep_the_paper_label(tmp_path):
    for counts in ([20], [None]):
        transfers, equiv, upper = _table1(tmp_path, counts)
        write_table1(transfers, equiv, upper, tmp_path / "table1.csv")
        assert list(pd.read_csv(tmp_path / "table1.csv").algorithm) == TABLE1_ROWS
        assert "Paper beside" not in (tmp_path / "table1.md").read_text()


def test_transfers_of_different_counts_are_refused(tmp_path, capsys):
    transfers, equiv, upper = _table1(tmp_path, [5, 20])
    out = tmp_path / "table1.csv"
    code = main(["aggregate", "table1", "--transfer", *map(str, transfers), "--qd-equivalent", *map(str, equiv),
                 "--qd-upper", *map(str, upper), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert str(transfers[0]) in err and str(transfers[1]) in err and "few-shot" in err
    assert not out.exists()

