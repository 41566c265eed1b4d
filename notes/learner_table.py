"""Summarise the learner study written by notes/learner_runs.sh (notes/learner.md).

    python notes/learner_table.py DIR            # DIR/<setting>/seed<S>/{run,model}.h5, DIR/times.tsv

One row per setting: medians over seeds (and the per-seed values) of repertoire size,
QD-score, the sample-efficiency ratio against DIR/qd (same seed; QD-score and size),
the true-positive rate of model-chosen skills, the median descriptor error in units
of l, training calls, gradient steps, and wall time. Every value is read from the run
and model files (and times.tsv), through the package's own readers.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from daqd import h5
from daqd.accuracy import descriptor_error
from daqd.aggregate import sample_efficiency_long, sample_efficiency_ratio


def per_seed(root: Path) -> pd.DataFrame:
    times = pd.read_csv(root / "times.tsv", sep="\t", names=["setting", "seed", "seconds"])
    qd_runs = sorted((root / "qd").glob("seed*/run.h5"))
    rows = []
    for setting_dir in sorted(p for p in root.iterdir() if p.is_dir() and p.name != "qd"):
        for run_path in sorted(setting_dir.glob("seed*/run.h5")):
            c = h5.read_file(run_path, "daqd.run")
            m, p = c.data["metrics"], c.data["predictions"]
            seed = c.seed
            try:
                ratio = sample_efficiency_ratio(sample_efficiency_long([run_path, *qd_runs]))
                ratio = ratio[ratio.seed == str(seed)].set_index("metric")
                ratio_qd, ratio_size = ratio.loc["qd_score", "ratio_text"], ratio.loc["size", "ratio_text"]
            except ValueError:  # no QD run of this seed (yet)
                ratio_qd = ratio_size = "n/a"
            model = h5.read_file(run_path.with_name("model.h5"), "daqd.dynamics_model")
            tp, fp = m["true_pos"].sum(), m["false_pos"].sum()
            l = c.config["archive"]["l"]
            t = times[(times.setting == setting_dir.name) & (times.seed == seed)].seconds
            rows.append({
                "setting": setting_dir.name, "seed": seed, "n_evals": int(m["n_evals"][-1]),
                "size": int(m["size"][-1]), "qd_score": float(m["qd_score"][-1]),
                "ratio_qd_score": ratio_qd, "ratio_size": ratio_size,
                "tp_rate": tp / (tp + fp) if tp + fp else np.nan,
                "desc_error_l": float(np.median(descriptor_error(p))) / l if len(p["iteration"]) else np.nan,
                "trainings": int(len(model.data["training_history"]["steps"])),
                "steps": int(np.sum(model.data["training_history"]["steps"])),
                "minutes": float(t.iloc[0]) / 60 if len(t) else np.nan,
            })
    return pd.DataFrame(rows)


def _ratio_median(texts: pd.Series) -> str:
    if any(t == "n/a" for t in texts):
        return "n/a"
    values = [np.inf if t.startswith(">") else float(t) for t in texts]
    med = float(np.median(values))
    return f"{med:.2f}" if np.isfinite(med) else "> " + min(t for t in texts if t.startswith(">"))[2:]


def summary(seeds: pd.DataFrame) -> pd.DataFrame:
    out = []
    for setting, g in seeds.groupby("setting", sort=False):
        row = {"setting": setting, "seeds": len(g)}
        for col in ("size", "qd_score", "tp_rate", "desc_error_l", "trainings", "steps", "minutes"):
            row[col] = f"{g[col].median():.3g} ({', '.join(f'{v:.3g}' for v in g[col])})"
        for col in ("ratio_qd_score", "ratio_size"):
            row[col] = f"{_ratio_median(g[col])} ({', '.join(g[col])})"
        out.append(row)
    return pd.DataFrame(out)


if __name__ == "__main__":
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "learner")
    seeds = per_seed(root)
    seeds.to_csv(root / "per_seed.csv", index=False)
    table = summary(seeds)
    print("| " + " | ".join(table.columns) + " |")
    print("|" + "---|" * len(table.columns))
    for _, r in table.iterrows():
        print("| " + " | ".join(str(v) for v in r) + " |")
