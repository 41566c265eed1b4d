"""The learner issue's tables with the model check (notes/learner.md, sessions 10 and 11):
one row per measured run, then the median over seeds of each setting.

    python notes/model_check_table.py QD_RUNS RUNS [RUNS ...]

Each RUNS holds SETTING/seedS/{run.h5, check.csv} and times.txt (lines "SETTING seedS
discover rc=0 seconds=N"), or is a pipeline's results/ directory (discovery/omni/ALGO/seedS/
run.h5 and model_check/ALGO/seedS.csv; the wall time from ../benchmarks/discover/); QD_RUNS
holds seedS/run.h5 of QD on the same seeds, e.g. results/discovery/omni/qd (a setting
and seed found in two RUNS: the first one's). Columns: final size
and QD-score, the ratio against QD (same seed), true-positive rate, the model check of the
first and the last model (median error in l, member 0 and members' mean, slope, the
disagreement's Spearman correlation, shift and turn violations in l), wall time."""
import re
import sys
from pathlib import Path

import pandas as pd

from daqd import h5
from daqd.aggregate import EFFICIENCY_METRICS, sample_efficiency_ratio


def curve_frame(path) -> pd.DataFrame:
    """A run's per-evaluation curve as sample_efficiency_long gives it, without its
    same-config check: QD runs written before sim.base_velocity_frame existed lack the
    key, and the frame of a velocity does not change a QD run (its descriptors and
    fitness read only positions and orientations)."""
    run = h5.read_run(path)
    return pd.DataFrame({"algorithm": run.algo, "seed": run.seed, "n_evals": run.curve["n_evals"],
                         **{k: run.curve[k] for k in EFFICIENCY_METRICS}, "source": str(path)})


def table(df: pd.DataFrame) -> str:
    return "\n".join(["| " + " | ".join(df.columns) + " |", "|---" * len(df.columns) + "|",
                      *("| " + " | ".join(str(v) for v in r) + " |" for r in df.itertuples(index=False))])


QD_RUNS, ALL_RUNS = Path(sys.argv[1]), [Path(a) for a in sys.argv[2:]]
times, found = {}, {}
for RUNS in ALL_RUNS:
    if (RUNS / "times.txt").exists():
        for line in (RUNS / "times.txt").read_text().splitlines():
            m = re.match(r"(\S+) seed(\d) discover rc=0 seconds=(\d+)", line)
            if m:
                times.setdefault((RUNS, m[1], int(m[2])), int(m[3]))
    for run_path in sorted(RUNS.glob("*/seed*/run.h5")):
        if (run_path.parent / "check.csv").exists():
            found.setdefault((run_path.parent.parent.name, int(run_path.parent.name[4:])), (RUNS, run_path, run_path.parent / "check.csv"))
    # a pipeline's results/: every omni run with a model check
    for check in sorted(RUNS.glob("model_check/*/seed*.csv")):
        algo, seed = check.parent.name, int(check.stem[4:])
        run_path = RUNS / "discovery/omni" / algo / f"seed{seed}/run.h5"
        bench = RUNS.parent / "benchmarks/discover" / f"omni_{algo}_seed{seed}.tsv"
        if bench.exists():
            times[(RUNS, algo, seed)] = round(float(bench.read_text().splitlines()[1].split("\t")[0]))
        found.setdefault((algo, seed), (RUNS, run_path, check))
rows = []
for (name, seed), (RUNS, run_path, check) in sorted(found.items()):
    run = h5.read_run(run_path)
    qd = QD_RUNS / f"seed{seed}/run.h5"
    r = sample_efficiency_ratio(pd.concat([curve_frame(run_path), curve_frame(qd)], ignore_index=True))
    r = r[r.seed == str(seed)].set_index("metric")
    m = run.metrics
    tp, fp = m["true_pos"].sum(), m["false_pos"].sum()
    c = pd.read_csv(check).sort_values("n_evals")
    rows.append({"setting": name, "seed": seed, "size": len(run.fitness), "qd_score": round(float(r.loc["qd_score", "target"]), 2),
                 "ratio_qd": r.loc["qd_score", "ratio_text"], "ratio_size": r.loc["size", "ratio_text"],
                 "tp_rate": round(tp / max(tp + fp, 1), 3),
                 "err_first_l": round(c.error_median_l.iloc[0], 2), "err_last_l": round(c.error_median_l.iloc[-1], 2),
                 "err_m0_last_l": round(c.error_member0_median_l.iloc[-1], 2), "err_mean_last_l": round(c.error_mean_median_l.iloc[-1], 2),
                 "slope_last": round(c.slope.iloc[-1], 2), "spearman_last": round(c.disagreement_spearman.iloc[-1], 2),
                 "shift_l": round(c.shift_violation_median_l.iloc[-1], 2), "turn_l": round(c.turn_violation_median_l.iloc[-1], 2),
                 "wraps_real": c.real_wrap_fraction.iloc[-1] if "real_wrap_fraction" in c else None,
                 "wraps_imagined": round(c.imagined_wrap_fraction.iloc[-1], 3) if "imagined_wrap_fraction" in c else None,
                 "wall_s": times.get((RUNS, name, seed))})
df = pd.DataFrame(rows)
if df.wall_s.isna().all():  # no times.txt beside the runs
    df = df.drop(columns="wall_s")
print(table(df))
print()
numeric = df.drop(columns=["seed", "wall_s"], errors="ignore").assign(ratio_qd=pd.to_numeric(df.ratio_qd, errors="coerce"),
                                                    ratio_size=pd.to_numeric(df.ratio_size, errors="coerce"))
medians = numeric.groupby("setting", sort=False).median(numeric_only=True).round(2)
medians.insert(0, "seeds", df.groupby("setting", sort=False).seed.apply(lambda s: ",".join(map(str, s))))
print(table(medians.reset_index()))
