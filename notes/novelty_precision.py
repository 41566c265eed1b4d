"""Does a DA-QD model know which skills are novel? (notes/learner.md, session 12)

    python notes/novelty_precision.py RUN.h5 MODEL.h5 [OFFSPRING] > SETTING_seedS.csv
    python notes/novelty_precision.py --table SETTING_seedS.csv ...   # first and final model per run
    python notes/novelty_precision.py --noise RUN.h5 [OFFSPRING] > SETTING_seedS_noise.csv
    python notes/novelty_precision.py --table *_noise.csv   # per noise level, over runs

Breeds OFFSPRING (default 300) unfiltered offspring of the run's final archive as
``daqd model-check`` does (the same genotypes: its breed() and seed), simulates each once,
and predicts each with every model of the model file (its snapshots and the final one),
scored as the run scores imagined skills. Each offspring is then offered alone to a copy
of the run's final archive, once with its real and once with its imagined descriptor and
fitness. Per model, one row:

- ``real_added``: the share the archive takes for real (novel, or better than its
  neighbour): the base rate, what an unfiltered QD offspring achieves;
- ``imagined_added``: the share the model says the archive takes;
- ``precision``: the share of those the archive takes for real. This is what DA-QD pays
  its real evaluations for: above the base rate, the model's filter is worth something;
- ``recall``: the share of the really added ones the model also says are added;
- ``mean_*``: the same decision on the members' mean trajectory;
- ``all_*``: a filter that knows its error: a skill counts as added only if the archive
  takes it under every member's prediction (each member's own trajectory).

``--noise`` replaces the model by the real outcome blurred by Gaussian noise of sd
``k * l`` in each descriptor dimension (fitness exact; 50 draws per k), so that its rows say
how small a model's error must be for its filter to beat the base rate: a row per k, with
the median descriptor error in l that noise gives (1.18 k, the Rayleigh median) to hold
against the model check's.

The novelty decision only: a run's spread limit (``max_spread``), which also keeps
uncertain skills out of imagination, is not applied here.
"""
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from daqd import h5
from daqd.hexapod.evaluator import Evaluator
from daqd.hexapod.sim import SimConfig
from daqd.model_check import breed, models_by_count
from daqd.models.ensemble import ProbabilisticEnsemble
from daqd.models.imagination import aggregate_states, imagine
from daqd.qd.archive import ArchiveConfig, UnstructuredArchive
from daqd.tasks import get_task

def noise_table(paths) -> None:
    """One Markdown row per noise level over the --noise CSVs: the lift's median and range."""
    df = pd.concat([pd.read_csv(path) for path in paths])
    df["lift"] = df.precision / df.real_added
    rows = df.groupby("noise_l").agg(median_error_l=("median_error_l", "first"), runs=("lift", "size"),
                                     imagined_added=("imagined_added", "median"), lift_median=("lift", "median"),
                                     lift_min=("lift", "min"), lift_max=("lift", "max")).round(2).reset_index()
    print("| " + " | ".join(rows.columns) + " |\n" + "|---" * len(rows.columns) + "|")
    for r in rows.itertuples(index=False):
        print("| " + " | ".join(str(v) for v in r) + " |")


def table(paths) -> None:
    """One Markdown row per CSV (named SETTING_seedS.csv): the first and the final model,
    each filter's share of offspring imagined added and its precision over the base rate
    (its lift)."""
    rows = []
    for path in paths:
        df = pd.read_csv(path)
        first, last = df.iloc[0], df.iloc[-1]
        base = last.real_added
        row = {"setting": Path(path).stem.rsplit("_seed", 1)[0], "seed": int(last.seed), "base_rate": base,
               "first_model": int(first.n_evals)}
        for when, r in (("first", first), ("final", last)):
            for prefix in ("", "mean_", "all_"):
                if f"{prefix}precision" not in df:  # a CSV of session 12: the run's own filter only
                    continue
                row[f"{when}_{prefix}imagined"] = r[f"{prefix}imagined_added"]
                row[f"{when}_{prefix}lift"] = round(r[f"{prefix}precision"] / base, 2)
        rows.append(row)
    df = pd.DataFrame(rows).sort_values(["setting", "seed"])
    print("| " + " | ".join(df.columns) + " |\n" + "|---" * len(df.columns) + "|")
    for r in df.itertuples(index=False):
        print("| " + " | ".join(str(v) for v in r) + " |")


#: noise sd in units of l per descriptor dimension (--noise), and draws per sd
NOISE_L = (0.25, 0.5, 1.0, 2.0, 4.0)
DRAWS = 50


def main():
    # (in a function: the simulator workers re-import this file)
    noise = sys.argv[1] == "--noise"
    args = sys.argv[2:] if noise else sys.argv[1:]
    run_path, model_path = args[0], None if noise else args[1]
    rest = args[1:] if noise else args[2:]
    n = int(rest[0]) if rest else 300
    run = h5.read_run(run_path)
    task = get_task(run.task)
    cfg = ArchiveConfig(**run.config["archive"])
    aggregate = (run.config.get("discovery") or {}).get("aggregate", "member0")


    def archive() -> UnstructuredArchive:
        # the run's own rows in its order (re-adding them would let the eps and k rules drop some)
        state = {"genotypes": run.genotypes, "descriptors": run.descriptors, "fitness": run.fitness}
        return UnstructuredArchive.from_state(state, cfg.l, cfg.eps, cfg.k)


    def added(base: UnstructuredArchive, descriptors, fitness) -> np.ndarray:
        """Whether the archive takes each candidate offered alone."""
        return np.array([base.copy().add(g[None], d[None], f[None])[0] > 0
                         for g, d, f in zip(genotypes, descriptors, fitness)])


    base = archive()
    genotypes = breed(run, n, run.seed)
    with Evaluator(workers=1, config=SimConfig(**(run.config.get("sim") or {}))) as evaluator:
        real_desc, real_fit = task.evaluate(evaluator.evaluate(genotypes).states)
    real = added(base, real_desc, real_fit)
    if noise:
        rng = np.random.default_rng(run.seed)
        rows = []
        for k in NOISE_L:
            draws = [added(base, real_desc + rng.normal(0.0, k * cfg.l, real_desc.shape), real_fit)
                     for _ in range(DRAWS)]
            rows.append({"algorithm": run.algo, "seed": run.seed, "noise_l": k,
                         "median_error_l": round(k * np.sqrt(2 * np.log(2)), 2), "offspring": n,
                         "real_added": round(real.mean(), 3),
                         "imagined_added": round(np.mean([d.mean() for d in draws]), 3),
                         "precision": round(np.mean([real[d].mean() for d in draws if d.any()]), 3),
                         "recall": round(np.mean([d[real].mean() for d in draws]), 3) if real.any() else None})
        print(pd.DataFrame(rows).to_csv(index=False), end="")
        return
    content = h5.read_file(model_path, "daqd.dynamics_model")
    models = models_by_count(content, run)
    start = np.asarray(content.data["start_state"], np.float64)
    rows = []
    for n_evals in sorted(models):
        model = ProbabilisticEnsemble.from_state(models[n_evals])
        trajectory = imagine(model, genotypes, start)
        row = {"algorithm": run.algo, "seed": run.seed, "n_evals": n_evals, "offspring": n,
               "real_added": round(real.mean(), 3)}
        per_member = [added(base, *task.evaluate(states)) for states in trajectory.states]
        filters = {"": added(base, *task.evaluate(aggregate_states(trajectory, aggregate))),
                   "mean_": added(base, *task.evaluate(aggregate_states(trajectory, "mean"))),
                   "all_": np.logical_and.reduce(per_member)}
        for prefix, imagined in filters.items():
            row |= {f"{prefix}imagined_added": round(imagined.mean(), 3),
                    f"{prefix}precision": round(real[imagined].mean(), 3) if imagined.any() else None,
                    f"{prefix}recall": round(imagined[real].mean(), 3) if real.any() else None}
        rows.append(row)
    print(pd.DataFrame(rows).to_csv(index=False), end="")


if __name__ == "__main__":
    if sys.argv[1] == "--table":
        noise = [p for p in sys.argv[2:] if "noise_l" in pd.read_csv(p, nrows=0).columns]
        table([p for p in sys.argv[2:] if p not in noise]) if len(noise) < len(sys.argv[2:]) else None
        noise_table(noise) if noise else None
    else:
        main()
