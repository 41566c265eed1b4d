import pickle

import numpy as np
import pytest

from daqd.qd.archive import ArchiveConfig
from daqd.qd.discovery import METRIC_COLUMNS, Discovery, DiscoveryConfig
from daqd.tasks import get_task

from fakes import FakeEvaluator, PerfectSurrogate

OMNI = get_task("omni")


def make(algo="qd", budget=1500, seed=0, snapshots=(), cfg=DiscoveryConfig(), surrogate=None, evaluator=None):
    if algo in ("daqd", "mqd") and surrogate is None:
        surrogate = PerfectSurrogate(OMNI, noise=0.01, seed=seed)
    return Discovery(
        task=OMNI, algo=algo, evaluate=evaluator or FakeEvaluator(), archive_cfg=ArchiveConfig(l=0.05),
        cfg=cfg, seed=seed, budget=budget, surrogate=surrogate, snapshot_at=snapshots,
    )


def run_all(run):
    while not run.finished:
        run.step()
    return run


@pytest.mark.parametrize("algo", ["random", "qd", "daqd"])
def test_budget_and_snapshots_are_exact(algo):
    run = run_all(make(algo, budget=1234, snapshots=(250, 999)))
    assert run.n_evals == 1234
    assert sorted(run.snapshots) == [250, 999]
    n = run.metrics_table()["n_evals"]
    assert 250 in n and 999 in n and n[-1] == 1234
    assert np.all(np.diff(n) > 0)
    # a snapshot is the archive as it stood then, not a view on the final one
    assert len(run.snapshots[250]["fitness"]) <= len(run.snapshots[999]["fitness"])


def test_random_initialisation_then_generations():
    run = make("qd", budget=700)
    first = run.step()
    assert first["n_evals"] == 100  # one random batch of 100 fills beyond 15
    second = run.step()
    assert second["n_evals"] == 300  # then generations of 200


def test_same_seed_same_archive_other_seed_differs():
    a, b, c = (run_all(make("qd", seed=s)) for s in (3, 3, 4))
    np.testing.assert_array_equal(a.archive.genotypes, b.archive.genotypes)
    np.testing.assert_array_equal(np.array(a.metrics), np.array(b.metrics))
    assert a.archive.genotypes.shape != c.archive.genotypes.shape or not np.array_equal(
        a.archive.genotypes, c.archive.genotypes
    )


def test_qd_beats_random_on_the_fake_robot():
    qd = run_all(make("qd", budget=3000))
    rnd = run_all(make("random", budget=3000))
    assert OMNI.qd_score(qd.archive.fitness) > OMNI.qd_score(rnd.archive.fitness)


@pytest.mark.parametrize("algo", ["qd", "daqd"])
def test_resume_from_state_is_exact(algo):
    whole = run_all(make(algo, budget=2100, snapshots=(900,)))
    part = make(algo, budget=2100, snapshots=(900,))
    for _ in range(4):
        part.step()
    blob = pickle.dumps(part.state())
    resumed = make(algo, budget=2100, snapshots=(900,))
    resumed.load_state(pickle.loads(blob))
    run_all(resumed)
    np.testing.assert_array_equal(whole.archive.genotypes, resumed.archive.genotypes)
    np.testing.assert_array_equal(whole.archive.fitness, resumed.archive.fitness)
    np.testing.assert_array_equal(np.array(whole.metrics), np.array(resumed.metrics))
    np.testing.assert_array_equal(whole.snapshots[900]["genotypes"], resumed.snapshots[900]["genotypes"])


def test_model_based_loop_invariants():
    ev = FakeEvaluator()
    sur = PerfectSurrogate(OMNI, noise=0.02)
    cfg = DiscoveryConfig(min_imagined_additions=50)
    run = make("daqd", budget=2000, surrogate=sur, evaluator=ev, cfg=cfg)
    rows = []
    while not run.finished:
        rows.append(run.step())
    evaluated = np.concatenate(ev.seen)
    # n_evals counts real evaluations only, and the surrogate saw each of them
    assert run.n_evals == len(evaluated) == sur.observed == 2000
    # every genotype in the real archive was evaluated for real: imagined-only
    # entries never reach it
    seen = {g.tobytes() for g in evaluated}
    assert all(g.tobytes() in seen for g in run.archive.genotypes)
    table = run.metrics_table()
    imagined_iters = table["imagined_generations"] > 0
    assert imagined_iters.sum() >= 3
    real_per_iter = np.diff(np.concatenate([[0], table["n_evals"]]))
    tp_fp = table["true_pos"] + table["false_pos"]
    np.testing.assert_array_equal(tp_fp[imagined_iters], real_per_iter[imagined_iters])
    # imagination evaluates whole generations of 200
    assert np.all(np.diff(np.concatenate([[0], table["n_model_evals"]])) % 200 == 0)
    assert table["n_model_evals"][-1] > run.n_evals
    # each imagination phase sent at least min_imagined_additions (unless cut by the budget)
    assert np.all(real_per_iter[imagined_iters][:-1] >= 50)
    assert sur.trainings and np.isfinite(table["holdout_loss"][-1])


def test_stop_on_empty_imagination():
    class Pessimist(PerfectSurrogate):
        def predict(self, genotypes):
            d, f, dis = super().predict(genotypes)
            return np.full_like(d, 0.5), np.full_like(f, -np.pi), dis  # nothing novel

    cfg = DiscoveryConfig(stop_on_empty_imagination=True, max_imagined_generations=3)
    run = run_all(make("daqd", budget=5000, surrogate=Pessimist(OMNI), cfg=cfg))
    assert run.n_evals < 5000
    cfg = DiscoveryConfig(stop_on_empty_imagination=False, max_imagined_generations=3)
    run = run_all(make("daqd", budget=900, surrogate=Pessimist(OMNI), cfg=cfg))
    assert run.n_evals == 900  # falls back to real QD generations instead of stalling


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown algorithm"):
        make("cmaes")
    with pytest.raises(ValueError, match="needs"):
        Discovery(task=OMNI, algo="daqd", evaluate=FakeEvaluator(), archive_cfg=ArchiveConfig(),
                  cfg=DiscoveryConfig(), seed=0, budget=10)
    with pytest.raises(ValueError, match="outside"):
        make("qd", budget=100, snapshots=(500,))
    from daqd.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match="batch_sise"):
        from_dict(DiscoveryConfig, {"batch_sise": 3})
    with pytest.raises(ConfigError, match="batch_size"):
        from_dict(DiscoveryConfig, {"batch_size": 0})
    with pytest.raises(ConfigError, match="aggregate"):
        from_dict(DiscoveryConfig, {"aggregate": "median"})


def test_metrics_columns_complete():
    run = run_all(make("qd", budget=500))
    table = run.metrics_table()
    assert tuple(table) == METRIC_COLUMNS
    assert np.all(table["coverage"] > 0) and np.all(table["coverage"] <= 1)
    np.testing.assert_allclose(table["qd_score"][-1], np.sum(1 + run.archive.fitness / np.pi))
