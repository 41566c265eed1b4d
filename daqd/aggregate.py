"""Artefacts -> tables. Every number here is read from a run, transfer or
navigation-trial file, and the file it came from is listed beside it.

Each table first checks that its inputs belong together (``InputError``, naming the
files): every file once, each seed once per algorithm or role, the task and
algorithm each role needs, and the same simulator and archive where one comparison
needs them (see each reader's docstring for what it checks)."""

from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from daqd import atomic, h5
from daqd.errors import InputError
from daqd.repertoires import REPERTOIRES, WORLDS, order

TABLE1_ROWS = ["DA-QD", "QD (Equivalent)", "QD (Upp. Baseline)", "DA-QD (20-shot)", "DA-QD (0-shot)"]
TABLE1_VALUES = ["evaluations", "best_return", "mean_return", "repertoire_size"]
#: the paper's Table I (medians of 10 replications); None where it prints "-"
PAPER_TABLE1 = {
    "DA-QD": (2705, 0.471, 0.191, 838),
    "QD (Equivalent)": (3000, 0.353, 0.068, 662),
    "QD (Upp. Baseline)": (100000, 0.497, 0.177, 3225),
    "DA-QD (20-shot)": (20, 0.33, 0.11, None),
    "DA-QD (0-shot)": (1, 0.16, None, None),
}
#: the key a transfer file's summary stores its few-shot row under, whatever the count
#: (``daqd.transfer``): files keep what they were written with, and Table I names the
#: row after the count the transfers record (:func:`few_shot_label`)
STORED_FEW_SHOT = "DA-QD (20-shot)"


def few_shot_label(n: int) -> str:
    """Table I's few-shot row for ``n`` skills, as the paper names its 20: "DA-QD (n-shot)"."""
    return f"DA-QD ({int(n)}-shot)"


def table1_rows(few_shot: int | None = None) -> list[str]:
    """Table I's rows in the paper's order, the few-shot row named after ``few_shot``
    (None: as a transfer file stores it, the paper's "20-shot")."""
    label = STORED_FEW_SHOT if few_shot is None else few_shot_label(few_shot)
    return [label if row == STORED_FEW_SHOT else row for row in TABLE1_ROWS]


def _paper_row(algorithm: str) -> tuple:
    """The paper's values for a row of ours; our few-shot row, of any count, against its 20-shot."""
    return PAPER_TABLE1.get(algorithm, PAPER_TABLE1[STORED_FEW_SHOT])

#: what each table's writer writes beside its CSV: a suffix replacing the CSV's, or one
#: appended to its stem
COMPANIONS = {"table1": ("_long.csv", ".md"), "sample-efficiency": ("_final.csv", ".md"),
              "sample-efficiency-ratio": (".md",), "navigation": (".md",)}


def written_files(table: str, out) -> list[Path]:
    """Every file ``daqd aggregate TABLE --out OUT`` writes, OUT first."""
    out = Path(out)
    return [out] + [out.with_suffix(s) if s.startswith(".") else out.with_name(out.stem + s) for s in COMPANIONS[table]]


def _file_key(path):
    """A file's identity: device and inode where it exists (a link is the file), else its resolved path."""
    real = os.path.realpath(path)
    try:
        st = os.stat(real)
    except OSError:
        return real
    return st.st_dev, st.st_ino


def check_each_once(paths, what: str) -> None:
    """Refuse a file given twice (by another name or a link too)."""
    seen = {}
    for path in paths:
        key = _file_key(path)
        if key in seen:
            raise InputError(f"{what}: {seen[key]} and {path} are the same file; give each file once")
        seen[key] = path


def check_unique(items, what: str) -> None:
    """Refuse two files with the same key: ``items`` is a list of (key text, path)."""
    seen = {}
    for key, path in items:
        if key in seen:
            raise InputError(f"{what}: {seen[key]} and {path} are both {key}; give each once")
        seen[key] = path


#: the config sections every run of one comparison must share: the same robot and the
#: same archive (l, eps, k), or the repertoires are not comparable
SHARED_SECTIONS = ("sim", "archive")


def check_same_config(items, what: str, sections=SHARED_SECTIONS) -> None:
    """Refuse files that record different values of a shared section: ``items`` is a list
    of (path, config); a file that does not record a section (MAP-Elites has no
    ``archive``) is not compared on it."""
    for section in sections:
        recorded = [(path, config[section]) for path, config in items if section in config]
        for path, value in recorded[1:]:
            first_path, first = recorded[0]
            if value != first:
                keys = sorted(k for k in set(first) | set(value) if first.get(k) != value.get(k)) \
                    if isinstance(first, dict) and isinstance(value, dict) else []
                differ = f" ({', '.join(f'{section}.{k}' for k in keys)})" if keys else ""
                raise InputError(f"{what}: {first_path} and {path} were run with different {section} "
                                 f"settings{differ}; one comparison needs one {section}")


def _run_row(path) -> tuple[int, dict]:
    """(seed, Table I values) of a forward QD run file."""
    run = h5.read_run(path)
    return run.seed, {"evaluations": run.n_evals, "best_return": float(run.fitness.max()),
                      "mean_return": float(run.fitness.mean()), "repertoire_size": len(run.fitness)}


def transfer_model(config: dict) -> str:
    """The algorithm whose dynamics model a transfer imagined with (its model file's
    ``algo``; the authors' DA-QD for a transfer that does not record it)."""
    return (config.get("model_config") or {}).get("algo", "daqd")


def check_table1_inputs(transfers, qd_equivalent, qd_upper) -> dict:
    """Refuse Table I inputs that do not belong together (``InputError``, naming the files),
    and return each file's model: ``{path: algorithm}``, the algorithm whose dynamics model
    a transfer used, or a QD (Equivalent) run's paired transfer's ("" for a QD run of a
    fixed budget and for QD (Upp. Baseline), which belong to no model):

    - every file once, in one role;
    - each seed once per role and model (--transfer, --qd-equivalent, --qd-upper);
    - QD (Equivalent) and QD (Upp. Baseline) are forward-task QD runs (not an omni run,
      not DA-QD);
    - QD (Equivalent)'s budget came from the transfer it is paired with: a run written by
      ``discover --budget-from`` records that transfer (its ``budget_from`` attribute: seed,
      imagined size, SHA-256), which must be a --transfer file of its seed, and its
      budget that transfer's imagined size; runs with a fixed ``--budget`` (the paper
      preset's 3,000) must all have the same budget, and the two kinds are not mixed;
    - QD (Upp. Baseline) has a fixed budget (none from a transfer);
    - transfers and QD runs share the simulator and forward archive settings.
    """
    from daqd.stage_config import file_sha256

    roles = [("--transfer", p) for p in transfers] + [("--qd-equivalent", p) for p in qd_equivalent] + \
        [("--qd-upper", p) for p in qd_upper]
    check_each_once([p for _, p in roles], "table1")
    headers = {}
    for flag, path in roles:
        headers[flag, path] = h5.read_file(path, "daqd.transfer" if flag == "--transfer" else "daqd.run", datasets=False)
    model = {path: transfer_model(headers["--transfer", path].config) for path in transfers}
    by_seed = {}
    for path in transfers:
        by_seed.setdefault(headers["--transfer", path].seed, []).append(path)
    digest = functools.cache(file_sha256)  # each transfer hashed once, however many runs it is checked against

    for flag, row in (("--qd-equivalent", "QD (Equivalent)"), ("--qd-upper", "QD (Upp. Baseline)")):
        for path in qd_equivalent if flag == "--qd-equivalent" else qd_upper:
            model[path] = ""
            attrs = headers[flag, path].attrs
            if (attrs.get("task"), attrs.get("algo")) != ("forward", "qd"):
                raise InputError(f"table1 {flag} {path} is a {attrs.get('task')}-task {attrs.get('algo')} run; "
                                 f"{row} is a forward-task QD run (daqd discover --task forward --algo qd)")
            source = h5.attr_json(attrs, "budget_from")
            if flag == "--qd-upper" and source is not None:
                raise InputError(f"table1 --qd-upper {path} took its budget from the transfer {source.get('file')}: "
                                 "that is a QD (Equivalent) run; QD (Upp. Baseline) has a fixed --budget")
            if flag == "--qd-equivalent" and source is not None:
                seed = headers[flag, path].seed
                candidates = by_seed.get(seed, [])  # the transfers of its own seed
                if not candidates:
                    raise InputError(f"table1 --qd-equivalent {path} (seed {seed}) took its budget from the transfer "
                                     f"{source.get('file')}, and no --transfer file is of seed {seed}")
                paired = next((t for t in candidates if digest(t) == source.get("sha256")), None)
                if paired is None:
                    raise InputError(f"table1 --qd-equivalent {path} (seed {seed}) took its budget from "
                                     f"{source.get('file')} (seed {source.get('seed')}), not from --transfer "
                                     f"{' or '.join(map(str, candidates))} of its seed: rerun it with --budget-from "
                                     "the transfer it belongs to")
                size = int(headers["--transfer", paired].attrs["imagined_size"])
                if int(attrs["budget"]) != size:
                    raise InputError(f"table1 --qd-equivalent {path} has budget {attrs['budget']}, but its transfer "
                                     f"{paired} imagined {size} skills")
                model[path] = model[paired]
    for flag, paths in (("--transfer", transfers), ("--qd-equivalent", qd_equivalent), ("--qd-upper", qd_upper)):
        check_unique([(f"seed {headers[flag, p].seed}" + (f" of the {model[p]} model" if model[p] else ""), p)
                      for p in paths], f"table1 {flag}")
    fixed = {p: int(headers["--qd-equivalent", p].attrs["budget"]) for p in qd_equivalent
             if h5.attr_json(headers["--qd-equivalent", p].attrs, "budget_from") is None}
    if fixed and len(fixed) < len(qd_equivalent):
        sourced = next(p for p in qd_equivalent if p not in fixed)
        raise InputError(f"table1 --qd-equivalent: {sourced} took its budget from a transfer, {next(iter(fixed))} "
                         "has a fixed --budget (or predates the budget_from record): give runs of one kind")
    if len(set(fixed.values())) > 1:
        first = next(iter(fixed))
        other = next(p for p, n in fixed.items() if n != fixed[first])
        raise InputError(f"table1 --qd-equivalent: {first} has budget {fixed[first]}, {other} {fixed[other]}, and "
                         "neither records a transfer it "
                         "came from: QD (Equivalent) has one fixed budget, or each seed's from its transfer "
                         "(discover --budget-from)")
    check_same_config([(p, headers[f, p].config) for f, p in roles], "table1")
    return model


def few_shot_count(transfers) -> int | None:
    """The number of lowest-disagreement skills the transfers evaluated few-shot (their
    config's ``few_shot``), or None when they do not record it.

    Raises:
        InputError: the transfers were run with different counts (naming two of them).
    """
    counts = {}
    for path in transfers:
        counts.setdefault(h5.read_file(path, "daqd.transfer", datasets=False).config.get("few_shot"), path)
    if len(counts) > 1:
        (n, first), (m, other) = list(counts.items())[:2]
        raise InputError(f"table1 --transfer: {first} evaluated {n} skills few-shot, {other} {m}: "
                         "one Table I row is of one count (continual.few_shot)")
    return next(iter(counts), None)


def table1_long(transfers, qd_equivalent, qd_upper) -> pd.DataFrame:
    """One row per (line of Table I, model, seed), with the source file; the inputs are
    checked first (:func:`check_table1_inputs`, :func:`few_shot_count`), and the
    few-shot row is named after the count (:func:`table1_rows`). ``model`` is the
    algorithm whose dynamics model the row's transfer imagined with ("" for rows of no
    model: QD (Upp. Baseline), QD (Equivalent) of a fixed budget)."""
    from daqd.transfer import table_rows

    model = check_table1_inputs(transfers, qd_equivalent, qd_upper)
    few_shot = few_shot_label(n) if (n := few_shot_count(transfers)) is not None else STORED_FEW_SHOT
    records = []
    for path in transfers:
        seed, rows = table_rows(path)
        for algorithm, values in rows.items():
            algorithm = few_shot if algorithm == STORED_FEW_SHOT else algorithm
            records.append({"algorithm": algorithm, "model": model[path], "seed": seed, **values, "source": str(path)})
    for algorithm, paths in (("QD (Equivalent)", qd_equivalent), ("QD (Upp. Baseline)", qd_upper)):
        for path in paths:
            seed, values = _run_row(path)
            records.append({"algorithm": algorithm, "model": model[path], "seed": seed, **values, "source": str(path)})
    df = pd.DataFrame.from_records(records, columns=["algorithm", "model", "seed", *TABLE1_VALUES, "source"])
    return df.astype({c: float for c in TABLE1_VALUES})


def _table1_order(long: pd.DataFrame) -> list[tuple[str, str]]:
    """Table I's (row, model) pairs: one block per dynamics model in the algorithm
    registry's order (the authors' DA-QD first), each in the paper's row order; rows of
    no model (QD (Upp. Baseline), a fixed-budget QD (Equivalent)) in the first block."""
    from daqd.algorithms import ALGORITHMS

    models = order(set(long.model) - {""}, ALGORITHMS)
    block = {m: i for i, m in enumerate(models)}
    fixed = set(TABLE1_ROWS) - {STORED_FEW_SHOT}
    # the few-shot row goes where the paper's 20-shot row is, whatever its count
    rank = {r: i for i, r in enumerate(TABLE1_ROWS)}
    pairs = sorted(set(zip(long.algorithm, long.model)))
    return sorted(pairs, key=lambda p: (block.get(p[1], 0), rank.get(p[0] if p[0] in fixed else STORED_FEW_SHOT)))


def table1(long: pd.DataFrame) -> pd.DataFrame:
    """Medians over seeds, one block of rows per dynamics model in the paper's row order
    (:func:`_table1_order`), then n_seeds and quartiles.

    Cells the paper leaves as "-" (no mean for 0-shot, no repertoire size for
    the shot rows) stay empty. The few-shot row is the one ``long`` names
    (:func:`table1_long`: after the transfers' count).
    """
    rows = []
    for algorithm, model in _table1_order(long):
        group = long[(long.algorithm == algorithm) & (long.model == model)]
        row = {"algorithm": algorithm, "model": model}
        quart = {}
        for col in TABLE1_VALUES:
            values = group[col].dropna().to_numpy()
            empty = _paper_row(algorithm)[TABLE1_VALUES.index(col)] is None or len(values) == 0
            row[col] = np.nan if empty else float(np.median(values))
            quart[f"{col}_q25"] = np.nan if empty else float(np.percentile(values, 25))
            quart[f"{col}_q75"] = np.nan if empty else float(np.percentile(values, 75))
        row["n_seeds"] = int(group.seed.nunique())
        rows.append({**row, **quart})
    return pd.DataFrame(rows)


def _cell(v, col: str) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "-"
    if col in ("evaluations", "repertoire_size"):
        return f"{v:,.0f}"
    return f"{v:.3f}"


TABLE1_HEADERS = {"evaluations": "evaluations", "best_return": "best return (m)", "mean_return": "mean return (m)",
                  "repertoire_size": "repertoire size"}


def table1_markdown(table: pd.DataFrame) -> str:
    head = ["Algorithm", "model"]
    for c in TABLE1_VALUES:
        head += [TABLE1_HEADERS[c], "paper"]
    lines = ["| " + " | ".join(head) + " | seeds |", "|" + "---|" * (len(head) + 1)]
    for _, r in table.iterrows():
        cells = [r.algorithm, _label(r.model) if r.model else "-"]
        for i, c in enumerate(TABLE1_VALUES):
            cells += [_cell(r[c], c), _cell(_paper_row(r.algorithm)[i], c)]
        lines.append("| " + " | ".join(cells) + f" | {r.n_seeds} |")
    note = ("\nOurs: medians over seeds (quartiles in table1.csv). Model: the dynamics model whose transfer "
            "(QD in imagination on the forward task) gave the row. Paper: medians of 10 replications "
            "(Lim et al. 2022, Table I, the authors' DA-QD). Sources: table1_long.csv.\n")
    other = [a for a in table.algorithm if a not in PAPER_TABLE1]
    if other:
        note += f"Paper beside {', '.join(other)}: its {STORED_FEW_SHOT} row.\n"
    return "\n".join(lines) + "\n" + note


def write_table1(transfers, qd_equivalent, qd_upper, out) -> pd.DataFrame:
    out = Path(out)
    long = table1_long(transfers, qd_equivalent, qd_upper)
    table = table1(long)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_csv(table, out, index=False)
    atomic.write_csv(long, out.with_name(out.stem + "_long.csv"), index=False)
    atomic.write_text(out.with_suffix(".md"), table1_markdown(table))
    return table


# --- sample efficiency ------------------------------------------------------------

EFFICIENCY_METRICS = ("size", "qd_score", "coverage", "max_fitness")
#: what a run holds before its first iteration: an empty archive (max_fitness: none)
EMPTY_ARCHIVE = {"size": 0.0, "qd_score": 0.0, "coverage": 0.0, "max_fitness": np.nan}


def check_omni_runs(runs, what: str) -> None:
    """Refuse runs that are not one Fig. 3 comparison (``InputError``, naming the files):
    every file once, every run an omni-task run, each (algorithm, seed) once, and one
    simulator and one archive (l, eps, k) for all runs that record them. Reads the
    files' headers only."""
    check_each_once(runs, what)
    headers = [h5.read_file(path, "daqd.run", datasets=False) for path in runs]
    for h in headers:
        if h.attrs.get("task") != "omni":
            raise InputError(f"{what}: {h.path} is a {h.attrs.get('task')}-task {h.attrs.get('algo')} run; "
                             "Fig. 3 compares omni-task runs (daqd discover --task omni)")
    check_unique([(f"{h.attrs.get('algo')} seed {h.seed}", h.path) for h in headers], what)
    check_same_config([(h.path, h.config) for h in headers], what)


def sample_efficiency_long(runs, what: str = "sample-efficiency") -> pd.DataFrame:
    """Every real evaluation of every run (the run file's ``/curve``): algorithm,
    seed, n_evals and the repertoire's metrics after that evaluation. The runs are
    checked first (:func:`check_omni_runs`)."""
    check_omni_runs(runs, what)
    frames = []
    for path in runs:
        run = h5.read_run(path)
        c = run.curve
        if "n_evals" not in c:  # a repertoire written by hand may hold only its archive
            raise h5.FormatError(f"{path}: daqd.run file without /curve (the per-evaluation metrics Fig. 3 reads)")
        frames.append(pd.DataFrame({
            "algorithm": run.algo, "seed": run.seed, "n_evals": np.asarray(c["n_evals"], np.int64),
            **{k: np.asarray(c[k]) for k in EFFICIENCY_METRICS}, "source": str(path),
        }))
    return pd.concat(frames, ignore_index=True)


def _step_values(run: pd.DataFrame, counts: np.ndarray) -> dict:
    """A run's curve read at ``counts``: the archive after that many evaluations
    (the last one a run reached beyond its end; an empty one before the first)."""
    run = run.sort_values("n_evals")
    idx = np.searchsorted(run.n_evals.to_numpy(), counts, side="right") - 1
    return {k: np.where(idx >= 0, run[k].to_numpy()[np.maximum(idx, 0)], EMPTY_ARCHIVE[k]) for k in EFFICIENCY_METRICS}


def sample_efficiency(long: pd.DataFrame, points: int = 100) -> pd.DataFrame:
    """Median and quartiles over seeds on a common grid of evaluation counts.

    Each run is read from its per-evaluation curve: at n evaluations it holds
    the archive after exactly n.
    """
    out = []
    for algo, group in long.groupby("algorithm", sort=True):
        top = group.groupby("seed").n_evals.max().min()  # the grid stops where every seed still runs
        grid = np.unique(np.linspace(0, top, points + 1).astype(int)[1:])
        per_seed = [_step_values(run, grid) for _, run in group.groupby("seed")]
        row = {"algorithm": algo, "n_evals": grid, "n_seeds": len(per_seed)}
        for k in EFFICIENCY_METRICS:
            stack = np.stack([v[k] for v in per_seed])
            # max_fitness is NaN wherever no seed has evaluated anything yet: NaN, not a warning
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", "All-NaN slice", RuntimeWarning)
                row[f"{k}_median"] = np.nanmedian(stack, axis=0)
                row[f"{k}_q25"] = np.nanpercentile(stack, 25, axis=0)
                row[f"{k}_q75"] = np.nanpercentile(stack, 75, axis=0)
        out.append(pd.DataFrame(row))
    return pd.concat(out, ignore_index=True)


def _algorithm_order(names) -> list[str]:
    """The registry's order (the plots' legend order), then any other name sorted."""
    from daqd.algorithms import ALGORITHMS

    names = set(names)
    return [a for a in ALGORITHMS if a in names] + sorted(names - set(ALGORITHMS))


def _label(algo: str) -> str:
    from daqd.algorithms import ALGORITHMS

    return ALGORITHMS[algo].label if algo in ALGORITHMS else algo


def sample_efficiency_markdown(long: pd.DataFrame) -> str:
    """Fig. 3 as a table: repertoire size / QD-score (medians over seeds) at every
    algorithm's budget, for each algorithm that ran that far."""
    budgets = long.groupby(["algorithm", "seed"]).n_evals.max().groupby("algorithm").min()
    algos = _algorithm_order(budgets.index)
    counts = sorted(set(int(b) for b in budgets))
    lines = ["| real evaluations | " + " | ".join(_label(a) for a in algos) + " |", "|---" * (len(algos) + 1) + "|"]
    # per algorithm, the medians over seeds at every count (each seed's curve read once)
    medians = {}
    for algo in algos:
        per_seed = [_step_values(run, np.array(counts)) for _, run in long[long.algorithm == algo].groupby("seed")]
        medians[algo] = {k: np.median([v[k] for v in per_seed], axis=0) for k in ("size", "qd_score")}
    for i, n in enumerate(counts):
        cells = ["-" if n > budgets[a] else f"{medians[a]['size'][i]:.0f} / {medians[a]['qd_score'][i]:.1f}" for a in algos]
        lines.append(f"| {n:,} | " + " | ".join(cells) + " |")
    seeds = long.groupby("algorithm").seed.nunique()
    note = ("\nRepertoire size / QD-score: medians over seeds "
            f"({', '.join(f'{_label(a)} {seeds[a]}' for a in algos)}) of the archive after exactly that many "
            "real evaluations (each run's per-evaluation curve), at every algorithm's budget; "
            "'-': beyond that algorithm's budget. Curves and quartiles: sample_efficiency.csv; "
            "every run's final archive and its file: sample_efficiency_final.csv.\n")
    return "\n".join(lines) + "\n" + note


def write_sample_efficiency(runs, out) -> pd.DataFrame:
    out = Path(out)
    long = sample_efficiency_long(runs)
    table = sample_efficiency(long)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_csv(table, out, index=False)
    # each run's last row, listed by algorithm then seed (not in the order Snakemake passed the runs)
    final = long.sort_values(["algorithm", "seed", "n_evals"], kind="stable").groupby(["algorithm", "seed"]).tail(1)
    atomic.write_csv(final, out.with_name(out.stem + "_final.csv"), index=False)
    atomic.write_text(out.with_suffix(".md"), sample_efficiency_markdown(long))
    return table


# --- the sample-efficiency ratio -------------------------------------------------------

#: the paper's headline: DA-QD at 5e4 evaluations is about as good as QD at 1e6 (about 20x)
PAPER_RATIO = {"budget": 50_000, "ratio": 20}
RATIO_METRICS = ("qd_score", "size")
RATIO_REFERENCE = "qd"


def evals_to_reach(n_evals: np.ndarray, values: np.ndarray, target: float) -> int | None:
    """The first evaluation count of a curve at which it reaches ``target``; None
    if it never does."""
    hit = np.flatnonzero(np.asarray(values) >= target)
    return int(np.asarray(n_evals)[hit[0]]) if len(hit) else None


def sample_efficiency_ratio(long: pd.DataFrame, reference: str = RATIO_REFERENCE) -> pd.DataFrame:
    """For every model-based run (budget B = its real evaluations) and metric: the
    real evaluations the ``reference`` run of the same seed needs to reach the same
    final value, divided by B; "> R/B" when the reference (R evaluations) never
    gets there. One row per run and metric, then one median row per algorithm and
    metric (seed "median"), whose value is a lower bound when the median seed is one."""
    from daqd.algorithms import ALGORITHMS

    rows = []
    refs = {seed: g.sort_values("n_evals") for seed, g in long[long.algorithm == reference].groupby("seed")}
    model_based = [a for a in sorted(set(long.algorithm)) if a in ALGORITHMS and ALGORITHMS[a].model_based]
    for algo in model_based:
        for seed, run in long[long.algorithm == algo].groupby("seed"):
            if seed not in refs:
                raise InputError(f"no {reference} run with seed {seed} to compare {algo} seed {seed} with")
            ref = refs[seed]
            final = run.sort_values("n_evals").iloc[-1]
            budget, ref_budget = int(final.n_evals), int(ref.n_evals.max())
            for metric in RATIO_METRICS:
                needed = evals_to_reach(ref.n_evals.to_numpy(), ref[metric].to_numpy(), float(final[metric]))
                rows.append({
                    "algorithm": algo, "seed": str(seed), "metric": metric, "budget": budget,
                    "target": float(final[metric]), "reference": reference, "reference_budget": ref_budget,
                    "reference_evals": needed, "reached": needed is not None,
                    "ratio": needed / budget if needed is not None else np.nan,
                    "ratio_bound": ref_budget / budget,
                    "ratio_text": f"{needed / budget:.2f}" if needed is not None else f"> {ref_budget / budget:.2f}",
                    "source": final.source, "reference_source": ref.source.iloc[0],
                })
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    medians = []
    for (algo, metric), g in table.groupby(["algorithm", "metric"], sort=False):
        # an unreached seed counts as +inf: the median is then a lower bound or unknown
        values = np.where(g.reached, g.ratio, np.inf)
        med = float(np.median(values))
        bounded = not np.isfinite(med)
        medians.append({
            "algorithm": algo, "seed": "median", "metric": metric, "budget": int(g.budget.median()),
            "target": float(g.target.median()), "reference": reference,
            "reference_budget": int(g.reference_budget.min()), "reference_evals": np.nan,
            "reached": not bounded, "ratio": med if not bounded else np.nan,
            "ratio_bound": float(g.ratio_bound.min()),
            "ratio_text": f"{med:.2f}" if not bounded else f"> {g.ratio_bound.min():.2f}",
            "source": f"{len(g)} runs", "reference_source": "",
        })
    return pd.concat([table, pd.DataFrame(medians)], ignore_index=True)


RATIO_METRIC_LABELS = {"qd_score": "QD-score", "size": "repertoire size"}


def ratio_markdown(table: pd.DataFrame) -> str:
    """The ratio per model-based algorithm and metric: every seed, and the median."""
    lines = ["| algorithm | metric | B | seeds | ratio per seed | median ratio | QD's run |",
             "|---|---|---|---|---|---|---|"]
    for algo in _algorithm_order(table.algorithm if not table.empty else []):
        for metric in RATIO_METRICS:
            rows = table[(table.algorithm == algo) & (table.metric == metric)]
            if rows.empty:
                continue
            seeds = rows[rows.seed != "median"].sort_values("seed", key=lambda s: s.astype(int))
            median = rows[rows.seed == "median"].iloc[0]
            per_seed = ", ".join(f"{r.ratio_text} ({r.seed})" for r in seeds.itertuples())
            lines.append(f"| {_label(algo)} | {RATIO_METRIC_LABELS[metric]} | {int(median.budget):,} | {len(seeds)} "
                         f"| {per_seed} | **{median.ratio_text}** | {int(median.reference_budget):,} |")
    note = (f"\nRatio: the real evaluations {RATIO_REFERENCE.upper()} of the same seed needs to reach the run's final "
            "value, divided by the run's budget B (seed in brackets; \"> R/B\": not reached within QD's R "
            "evaluations), read from QD's curve after every evaluation, so exact to one evaluation. "
            f"The paper: about {PAPER_RATIO['ratio']} at B = {PAPER_RATIO['budget']:,} (Lim et al. 2022). "
            "Targets and run files: sample_efficiency_ratio.csv.\n")
    return "\n".join(lines) + "\n" + note


def write_sample_efficiency_ratio(runs, out) -> pd.DataFrame:
    table = sample_efficiency_ratio(sample_efficiency_long(runs, "sample-efficiency-ratio"))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_csv(table, out, index=False)
    atomic.write_text(out.with_suffix(".md"), ratio_markdown(table))
    return table


# --- navigation -------------------------------------------------------------------

# termination says why a trial ended (goal, collision, out_of_map, cap); contacts counts
# physical leg-post contacts, which fail a trial only with failure_on: contact
NAVIGATION_COLUMNS = ["repertoire", "damage", "world", "seed", "success", "termination", "actions", "collisions",
                      "contacts", "final_distance", "repertoire_size", "source"]


def scenarios(df: pd.DataFrame) -> tuple[list[str], list[str], list[str]]:
    """Fig. 5's order: damages ("none" first), worlds and repertoires in registry
    order (daqd.repertoires; a repertoire it lacks has no label and is left out)."""
    damages = sorted(df.damage.astype(str).unique(), key=lambda d: (d != "none", d))
    worlds = order(df.world.unique(), WORLDS)
    reps = [r for r in REPERTOIRES if r in set(df.repertoire)]
    return damages, worlds, reps


def navigation_markdown(df: pd.DataFrame) -> str:
    """Fig. 5 as a table: actions to the goal per scenario and repertoire, the median
    over successful trials with every seed's count in brackets ("fail": the trial
    ended without reaching the goal)."""
    damages, worlds, reps = scenarios(df)
    lines = ["| damage | world | " + " | ".join(REPERTOIRES[r].label for r in reps) + " |", "|---" * (len(reps) + 2) + "|"]
    for damage in damages:
        for world in worlds:
            cells = []
            for rep in reps:
                t = df[(df.damage.astype(str) == damage) & (df.world == world) & (df.repertoire == rep)]
                t = t.sort_values("seed")
                reached = t.success.astype(bool)
                median = f"{np.median(t.actions[reached]):g}" if reached.any() else "fail"
                each = ", ".join(f"{a}" if s else f"fail ({r})" for a, s, r in zip(t.actions, reached, t.termination))
                cells.append(f"{median} ({each})" if len(t) else "-")
            legs = "none" if damage == "none" else f"leg{'s' if ',' in damage else ''} {damage} removed"
            lines.append(f"| {legs} | {world} | " + " | ".join(cells) + " |")
    seeds = ", ".join(str(s) for s in sorted(df.seed.unique()))
    sizes = "; ".join(f"{REPERTOIRES[r].label} {df[df.repertoire == r].repertoire_size.min()}-"
                      f"{df[df.repertoire == r].repertoire_size.max()}" for r in reps)
    note = (f"\nActions to the goal: median over the trials that reached it, then every trial in seed order "
            f"(seeds {seeds}); \"fail (why)\": ended by the action cap, a collision or leaving the map. "
            f"{int(df.success.astype(bool).sum())} of {len(df)} trials reached the goal; "
            f"{int((df.contacts > 0).sum())} touched a post ({int(df.contacts.sum())} actions with a contact). "
            f"Repertoire sizes: {sizes}. Every trial and its file: navigation.csv.\n")
    return "\n".join(lines) + "\n" + note


def navigation(trials) -> pd.DataFrame:
    """One row per trial file. Refused (``InputError``, naming the files): a file given
    twice, and two trials of one (repertoire, damage, world, seed). Trials of one table
    are not required to share their navigation settings (not checked)."""
    check_each_once(trials, "navigation")
    records = []
    for path in trials:
        content = h5.read_file(path, "daqd.navigation_trial")
        s = h5.attr_json(content.attrs, "summary")
        records.append({**{k: s.get(k) for k in NAVIGATION_COLUMNS[:-1]}, "source": str(path)})
    check_unique([(f"the trial of repertoire {r['repertoire']}, damage {r['damage']}, world {r['world']}, "
                   f"seed {r['seed']}", r["source"]) for r in records], "navigation")
    return pd.DataFrame.from_records(records, columns=NAVIGATION_COLUMNS)


def write_navigation(trials, out) -> pd.DataFrame:
    out = Path(out)
    df = navigation(trials)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_csv(df, out, index=False)
    atomic.write_text(out.with_suffix(".md"), navigation_markdown(df))
    return df
