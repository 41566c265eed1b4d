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

def _markdown(df: pd.DataFrame) -> None:
    print("| " + " | ".join(df.columns) + " |\n" + "|---" * len(df.columns) + "|")
    for r in df.itertuples(index=False):
        print("| " + " | ".join(str(v) for v in r) + " |")


def noise_table(paths) -> None:
    """One Markdown row per noise level over the --noise CSVs: the lift's median and range."""
    df = pd.concat([pd.read_csv(path) for path in paths])
    df["lift"] = df.precision / df.real_added
    _markdown(df.groupby("noise_l").agg(median_error_l=("median_error_l", "first"), runs=("lift", "size"),
                                        imagined_added=("imagined_added", "median"), lift_median=("lift", "median"),
                                        lift_min=("lift", "min"), lift_max=("lift", "max")).round(2).reset_index())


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
    _markdown(pd.DataFrame(rows).sort_values(["setting", "seed"]))


#: noise sd in units of l per descriptor dimension (--noise), and draws per sd
NOISE_L = (0.25, 0.5, 1.0, 2.0, 4.0)
DRAWS = 50


def scores(real: np.ndarray, imagined: np.ndarray) -> dict:
    """A filter's share of offspring it takes, and its precision and recall against the
    archive's real decisions (NaN where nothing is taken, or nothing is really added)."""
    nan = float("nan")
    return {"imagined_added": imagined.mean(),
            "precision": real[imagined].mean() if imagined.any() else nan,
            "recall": imagined[real].mean() if real.any() else nan}


def main(run_path, model_path=None, n="300"):
    """The model rows of MODEL_PATH, or with no model the --noise rows.
    (In a function: the simulator workers re-import this file.)"""
    n = int(n)
    run = h5.read_run(run_path)
    task = get_task(run.task)
    cfg = ArchiveConfig(**run.config["archive"])
    aggregate = (run.config.get("discovery") or {}).get("aggregate", "member0")
    # the run's own rows in its order (re-adding them would let the eps and k rules drop some)
    base = UnstructuredArchive.from_state(
        {"genotypes": run.genotypes, "descriptors": run.descriptors, "fitness": run.fitness}, cfg.l, cfg.eps, cfg.k)
    genotypes = breed(run, n, run.seed)

    def added(descriptors, fitness) -> np.ndarray:
        """Whether the archive takes each candidate offered alone."""
        return np.array([base.copy().add(g[None], d[None], f[None])[0] > 0
                         for g, d, f in zip(genotypes, descriptors, fitness)])

    with Evaluator(workers=1, config=SimConfig(**(run.config.get("sim") or {}))) as evaluator:
        real_desc, real_fit = task.evaluate(evaluator.evaluate(genotypes).states)
    real = added(real_desc, real_fit)
    rows = []
    if model_path is None:
        rng = np.random.default_rng(run.seed)
        for k in NOISE_L:
            draws = pd.DataFrame([scores(real, added(real_desc + rng.normal(0.0, k * cfg.l, real_desc.shape), real_fit))
                                  for _ in range(DRAWS)])
            rows.append({"algorithm": run.algo, "seed": run.seed, "noise_l": k,
                         "median_error_l": round(k * np.sqrt(2 * np.log(2)), 2), "offspring": n,
                         "real_added": round(real.mean(), 3)} | draws.mean().round(3).to_dict())
    else:
        content = h5.read_file(model_path, "daqd.dynamics_model")
        models = models_by_count(content, run)
        start = np.asarray(content.data["start_state"], np.float64)
        for n_evals in sorted(models):
            trajectory = imagine(ProbabilisticEnsemble.from_state(models[n_evals]), genotypes, start)
            filters = {"": added(*task.evaluate(aggregate_states(trajectory, aggregate))),
                       "mean_": added(*task.evaluate(aggregate_states(trajectory, "mean"))),
                       "all_": np.logical_and.reduce([added(*task.evaluate(states)) for states in trajectory.states])}
            row = {"algorithm": run.algo, "seed": run.seed, "n_evals": n_evals, "offspring": n,
                   "real_added": round(real.mean(), 3)}
            for prefix, imagined in filters.items():
                row |= {f"{prefix}{k}": round(v, 3) for k, v in scores(real, imagined).items()}
            rows.append(row)
    print(pd.DataFrame(rows).to_csv(index=False), end="")


if __name__ == "__main__":
    command, *args = sys.argv[1:]
    if command == "--table":
        noise = [p for p in args if "noise_l" in pd.read_csv(p, nrows=0).columns]
        if len(noise) < len(args):
            table([p for p in args if p not in noise])
        if noise:
            noise_table(noise)
    elif command == "--noise":
        main(args[0], None, *args[1:])
    else:
        main(command, *args)
