"""`daqd reference`: a run's tables and figures with their provenance, and the committed
reference folder that Snakemake must never take for its outputs."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from daqd.cli import main
from daqd.reference import PROVENANCE, artefacts, write_reference
from test_workflow import dry_run, expected_jobs, merged_config
from workflows import REPO, copy_workflow


def fake_results(root):
    results = root / "results"
    (results / "figures").mkdir(parents=True)
    (results / "discovery" / "omni" / "qd" / "seed0").mkdir(parents=True)
    (results / "table1.csv").write_text("algorithm,size\nDA-QD,12\n")
    (results / "table1.md").write_text("| algorithm | size |\n")
    (results / "figures" / "sample_efficiency.png").write_bytes(b"\x89PNG fake")
    (results / "discovery" / "omni" / "qd" / "seed0" / "run.h5").write_bytes(b"HDF5")
    (results / "discovery" / "omni" / "qd" / "seed0" / "notes.csv").write_text("deep,1\n")
    (results / "model_check" / "daqd").mkdir(parents=True)
    (results / "model_check" / "daqd" / "seed0.csv").write_text("algorithm,error_median_l\ndaqd,3.9\n")
    bench = root / "benchmarks" / "discover"
    bench.mkdir(parents=True)
    for seed, s in ((0, 61.5), (1, 70.25)):
        (bench / f"omni_daqd_seed{seed}.tsv").write_text(f"s\th:m:s\tmax_rss\n{s}\t0:01:01\t500\n")
    (root / "benchmarks" / "transfer").mkdir()
    (root / "benchmarks" / "transfer" / "seed0.tsv").write_text("s\th:m:s\n8\t0:00:08\n")
    config = root / "config.yaml"
    config.write_text("seeds: [0, 1]\n")
    return results, root / "benchmarks", config


def git(root, *args) -> str:
    done = subprocess.run(["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                          check=True, capture_output=True, text=True)
    return done.stdout.strip()


def commit_all(root, message, *paths) -> str:
    git(root, "add", *paths)
    git(root, "commit", "-q", "-m", message)
    return git(root, "rev-parse", "HEAD")


def git_repo(root):
    git(root, "init", "-q")
    return commit_all(root, "the config", "config.yaml")


def test_copies_tables_and_figures_with_their_provenance(tmp_path):
    results, bench, config = fake_results(tmp_path)
    head = git_repo(tmp_path)
    config.write_text("seeds: [0, 1, 2]\n")  # an uncommitted change the provenance must name
    out = results / "reference"
    written = write_reference(results, out, configs=[config], benchmarks=bench, repo=tmp_path,
                              command="snakemake -c2", wall_time_s=3725)
    names = {p.as_posix() for p in written}
    assert names == {"table1.csv", "table1.md", "figures/sample_efficiency.png", "model_check/daqd/seed0.csv",
                     "config/config.yaml", "job_times.csv", PROVENANCE}
    assert (out / "model_check" / "daqd" / "seed0.csv").read_text() == "algorithm,error_median_l\ndaqd,3.9\n"
    assert (out / "table1.csv").read_text() == "algorithm,size\nDA-QD,12\n"
    assert (out / "config" / "config.yaml").read_text() == "seeds: [0, 1, 2]\n"
    text = (out / PROVENANCE).read_text()
    assert f"commit of the run: `{head}` (the config)" in text
    assert "changed since, up to the commit holding this reference: none" in text
    assert "uncommitted changes: `config.yaml`" in text
    assert "`snakemake -c2`" in text and "1 h 02 min" in text
    assert "| `discover/omni_daqd` | 2 | 1 min 02 s | 1 min 10 s |" in text
    assert "| `transfer` | 1 | 0 min 08 s | 0 min 08 s |" in text
    assert (out / "job_times.csv").read_text().splitlines() == [
        "job,seconds", "discover/omni_daqd_seed0,61.5", "discover/omni_daqd_seed1,70.25", "transfer/seed0,8.0"]


def test_a_reference_written_after_later_commits_names_what_changed(tmp_path):
    results, bench, config = fake_results(tmp_path)
    run_commit = git_repo(tmp_path)
    (tmp_path / "README.md").write_text("notes\n")
    config.write_text("seeds: [0, 1, 2]\n")
    commit_all(tmp_path, "later", "README.md", "config.yaml")
    out = results / "reference"
    write_reference(results, out, repo=tmp_path, rev=run_commit[:8])
    text = (out / PROVENANCE).read_text()
    assert f"commit of the run: `{run_commit}` (the config)" in text
    assert "up to the commit holding this reference: `config.yaml`" in text  # README.md is no pipeline file
    with pytest.raises(ValueError, match="not a commit"):
        write_reference(results, out, repo=tmp_path, rev="no-such-rev")


def test_a_second_reference_replaces_the_first_and_never_copies_itself(tmp_path):
    results, bench, config = fake_results(tmp_path)
    out = results / "reference"
    write_reference(results, out, benchmarks=bench, repo=tmp_path)
    (results / "table1.md").unlink()
    assert all(p.parts[0] != out.name for p in artefacts(results, out))
    write_reference(results, out, benchmarks=bench, repo=tmp_path)
    assert not (out / "table1.md").exists()
    assert not (out / "reference").exists()
    assert "commit of the run: `None`" in (out / PROVENANCE).read_text()  # not a git checkout: said, not guessed


def test_refuses_a_folder_that_is_not_a_reference_and_leaves_it_alone(tmp_path, capsys):
    results, bench, config = fake_results(tmp_path)
    precious = tmp_path / "mine"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    assert main(["reference", "--results", str(results), "--out", str(precious)]) == 2
    assert "not a reference folder" in capsys.readouterr().err
    assert (precious / "thesis.tex").read_text() == "years of work"
    assert main(["reference", "--results", str(results), "--out", str(tmp_path)]) == 2
    assert "would hold the results folder" in capsys.readouterr().err
    assert (results / "table1.csv").exists()


def test_bad_inputs_are_named(tmp_path, capsys):
    results, bench, config = fake_results(tmp_path)
    assert main(["reference", "--results", str(tmp_path / "nothing"), "--out", str(tmp_path / "r")]) == 2
    assert "holds no tables or figures" in capsys.readouterr().err
    (bench / "discover" / "broken.tsv").write_text("seconds\n1\n")
    assert main(["reference", "--results", str(results), "--out", str(tmp_path / "r"),
                 "--benchmarks", str(bench)]) == 2
    assert "broken.tsv: not a Snakemake benchmark file" in capsys.readouterr().err
    assert main(["reference", "--results", str(results), "--out", str(tmp_path / "r"),
                 "--config", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml does not exist" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit):
        main(["reference", "--wall-time", "-3"])


def test_git_tracks_the_reference_and_ignores_the_outputs():
    def ignored(path):
        return subprocess.run(["git", "-C", str(REPO), "check-ignore", "-q", path]).returncode == 0

    assert ignored("results/table1.csv")
    assert ignored("results/discovery/omni/daqd/seed0/run.h5")
    assert not ignored("results/reference/table1.csv")
    assert not ignored("results/reference/figures/model_accuracy.png")
    assert not ignored("results/reference/model_check/daqd/seed0.csv")


def test_a_committed_reference_is_not_taken_for_outputs(tmp_path):
    wf = copy_workflow(tmp_path / "wf")
    ref = wf / "results" / "reference"
    (ref / "figures").mkdir(parents=True)
    (ref / "model_check" / "daqd").mkdir(parents=True)
    for name in ("table1.csv", "table1.md", "sample_efficiency_ratio.csv", "figures/model_accuracy.png",
                 "model_check/daqd/seed0.csv"):
        (ref / name).write_text("reference\n")
    assert dry_run(wf) == expected_jobs(merged_config())


def test_documents_quote_the_committed_reference():
    """Every marked block of README.md and docs/*.md holds exactly its part of the committed
    reference (a regenerated reference that was not copied into them fails here), every
    reference table is shown somewhere, and the README shows the headline, Table I."""
    from daqd.reference import BLOCK, QUOTE, documents

    ref = REPO / "results" / "reference"
    tables = sorted(p.name for p in ref.glob("*.md") if p.name != PROVENANCE)
    assert tables, "results/reference/ holds no Markdown table"
    docs = documents(REPO)
    assert REPO / "README.md" in docs and REPO / "docs" / "results.md" in docs
    stale, shown = [], {}
    for doc in docs:
        for m in BLOCK.finditer(doc.read_text(encoding="utf-8")):
            source = ref / m.group("name")
            if not source.is_file():
                stale.append(f"{doc.relative_to(REPO)}: quotes {m.group('name')}, which results/reference/ does not hold")
            elif m.group("body") != QUOTE[m.group("kind")](source.read_text(encoding="utf-8")):
                stale.append(f"{doc.relative_to(REPO)}: its {m.group('kind')} of {m.group('name')} differs from the reference")
            shown.setdefault(doc.name, set()).add((m.group("kind"), m.group("name")))
    assert not stale, "refresh with `daqd reference ... --docs`:\n" + "\n".join(stale)
    quoted = set().union(*shown.values())
    assert not [t for t in tables if ("table", t) not in quoted], "reference tables no document shows"
    assert ("table", "table1.md") in shown["README.md"]


def test_reference_rows_appear_only_inside_blocks():
    """A reference row typed (or pasted) outside a marked block would go stale unnoticed."""
    from daqd.reference import BLOCK, documents

    ref = REPO / "results" / "reference"
    rows = {line for p in ref.glob("*.md") for line in p.read_text(encoding="utf-8").splitlines()
            if line.startswith("|") and not set(line) <= set("|- ")}
    loose = []
    for doc in documents(REPO):
        outside = BLOCK.sub("", doc.read_text(encoding="utf-8"))
        loose += [f"{doc.relative_to(REPO)}: {line}" for line in outside.splitlines() if line in rows]
    assert not loose, "reference rows outside the generated blocks:\n" + "\n".join(loose)


README = """# A project

Prose stays.

<!-- reference table: table1.md -->
| old | table |
<!-- end reference table -->

More prose.
"""


def test_blocks_are_filled_from_the_reference(tmp_path):
    from daqd.reference import quote_tables

    ref = tmp_path / "reference"
    ref.mkdir()
    (ref / "table1.md").write_text("| a | b |\n|---|---|\n| 1 | 2 |\n\nThe note under the table.\n")
    readme = tmp_path / "README.md"
    readme.write_text(README)
    assert quote_tables(readme, ref) == ["table1.md"]
    filled = readme.read_text()
    assert filled == README.replace("| old | table |\n", "| a | b |\n|---|---|\n| 1 | 2 |\n")
    assert quote_tables(readme, ref) == ["table1.md"] and readme.read_text() == filled  # idempotent

    readme.write_text(README.replace("table1.md", "navigation.md"))
    with pytest.raises(ValueError, match="quotes navigation.md, which .* does not hold"):
        quote_tables(readme, ref)
    assert readme.read_text() == README.replace("table1.md", "navigation.md")  # untouched
    readme.write_text(README.replace("<!-- end reference table -->\n", ""))
    with pytest.raises(ValueError, match="has no '<!-- end reference table -->'"):
        quote_tables(readme, ref)


NOTE = """Numbers in words:

<!-- reference note: table1.md -->
stale words
<!-- end reference note -->
"""


def test_note_blocks_hold_the_text_under_the_table(tmp_path):
    from daqd.reference import quote_tables

    ref = tmp_path / "reference"
    ref.mkdir()
    (ref / "table1.md").write_text("| a | b |\n|---|---|\n| 1 | 2 |\n\n12 of 12 trials; sizes 3-5.\n\n")
    doc = tmp_path / "results.md"
    doc.write_text(README + NOTE)
    assert quote_tables(doc, ref) == ["table1.md", "table1.md"]
    text = doc.read_text()
    assert "<!-- reference note: table1.md -->\n12 of 12 trials; sizes 3-5.\n<!-- end reference note -->" in text
    assert "<!-- reference table: table1.md -->\n| a | b |\n|---|---|\n| 1 | 2 |\n<!-- end reference table -->" in text
    doc.write_text(NOTE.replace("<!-- end reference note -->\n", ""))
    with pytest.raises(ValueError, match="has no '<!-- end reference note -->'"):
        quote_tables(doc, ref)


def test_reference_command_fills_the_documents_or_writes_nothing(tmp_path, capsys, monkeypatch):
    results, bench, config = fake_results(tmp_path)
    out = tmp_path / "ref"
    readme = tmp_path / "README.md"
    readme.write_text(README.replace("table1.md", "navigation.md"))
    args = ["reference", "--results", str(results), "--out", str(out), "--benchmarks", str(bench),
            "--docs", str(readme)]
    assert main(args) == 2
    assert "quotes navigation.md" in capsys.readouterr().err and not out.exists()
    readme.write_text(README)
    assert main(args) == 0
    assert "filled table1.md" in capsys.readouterr().out
    assert "<!-- reference table: table1.md -->\n| algorithm | size |\n<!-- end" in readme.read_text()
    assert (out / PROVENANCE).is_file()

    # a bare --docs (or the old --readme) fills README.md and docs/*.md of the working directory
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "results.md"
    page.write_text(README.replace("table1.md", PROVENANCE))
    (tmp_path / "docs" / "other.md").write_text("no blocks\n")
    readme.write_text(README)
    monkeypatch.chdir(tmp_path)
    assert main(args[:-2] + ["--readme"]) == 0
    printed = capsys.readouterr().out
    assert "README.md: filled table1.md" in printed and "results.md: filled PROVENANCE.md" in printed
    assert "other.md" not in printed
    assert "| `transfer` | 1 | 0 min 08 s | 0 min 08 s |" in page.read_text()  # the job times
    assert "| algorithm | size |" in readme.read_text()
