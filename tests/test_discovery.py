import pickle

import numpy as np
import pytest

from daqd.algorithms import ALGORITHMS
from daqd.qd.discovery import METRIC_COLUMNS, PREDICTION_COLUMNS, Discovery, DiscoveryConfig
from daqd.qd.emitters import SOURCES, IsoLineEmitter
from daqd.qd.archive import UnstructuredArchive
from daqd.tasks import get_task

from fakes import CountingEmitter, FakeEvaluator, PerfectSurrogate, fake_run

OMNI = get_task("omni")


def make(algo="qd", budget=1500, seed=0, snapshots=(), cfg=DiscoveryConfig(), surrogate=None, evaluator=None):
    return fake_run(algo, budget, seed, snapshots, cfg, surrogate, evaluator)


def run_all(run):
    while not run.finished:
        run.step()
    return run


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_budget_and_snapshots_are_exact(algo):
    run = run_all(make(algo, budget=1234, snapshots=(250, 999)))
    assert run.n_evals == 1234
    assert sorted(run.snapshots) == [250, 999]
    n = run.metrics_table()["n_evals"]
    assert n[-1] == 1234 and np.all(np.diff(n) > 0)
    # a snapshot is the archive after exactly that many evaluations, even inside a batch
    curve = run.curve_table()
    np.testing.assert_array_equal(curve["n_evals"], np.arange(1, 1235))
    for count in (250, 999):
        snap = run.snapshots[count]
        assert len(snap["fitness"]) == curve["size"][count - 1]
        assert OMNI.qd_score(snap["fitness"]) == curve["qd_score"][count - 1]
        assert np.max(snap["fitness"]) == curve["max_fitness"][count - 1]
    # a snapshot is the archive as it stood then, not a view on the final one
    assert len(run.snapshots[250]["fitness"]) <= len(run.snapshots[999]["fitness"])


def _same_run(a, b):
    """Everything but the snapshots: archive, metrics, curve, predictions, trainings, random streams."""
    for key, value in a.archive.state().items():
        np.testing.assert_array_equal(value, b.archive.state()[key], err_msg=key)
    np.testing.assert_array_equal(np.array(a.metrics), np.array(b.metrics))
    for table in ("curve_table", "predictions_table", "trainings_table"):
        for key, value in getattr(a, table)().items():
            np.testing.assert_array_equal(value, getattr(b, table)()[key], err_msg=f"{table} {key}")
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_a_snapshot_observes_and_does_not_change_the_run(algo):
    plain = run_all(make(algo, budget=1500))
    # 250 and 1111 fall inside batches (100, then 200 at a time), 300 at a batch's end
    watched = run_all(make(algo, budget=1500, snapshots=(250, 300, 1111)))
    _same_run(plain, watched)
    assert plain.snapshots == {} and sorted(watched.snapshots) == [250, 300, 1111]
    curve = plain.curve_table()
    for count, snap in watched.snapshots.items():
        assert len(snap["fitness"]) == curve["size"][count - 1]
        assert OMNI.qd_score(snap["fitness"]) == curve["qd_score"][count - 1]


def test_a_model_snapshot_is_the_model_in_force_after_that_many_evaluations():
    ends = run_all(make("daqd", budget=700)).metrics_table()["n_evals"].astype(int)
    inside, end = ends[1] + 50, ends[2]
    assert inside < ends[2]
    run = make("daqd", budget=700, snapshots=(inside, end))
    run.snapshot_models = True
    run_all(run)
    # the fake model's state is the number of evaluations it has observed: inside a
    # batch it is the model that chose that batch, at its end the one after it
    assert {k: int(v["observed"]) for k, v in run.model_snapshots.items()} == {inside: ends[1], end: end}


def test_model_snapshots_need_a_surrogate():
    with pytest.raises(ValueError, match="surrogate"):
        Discovery(task=OMNI, evaluate=FakeEvaluator(), archive=UnstructuredArchive(0.05, 0.1, 15, 2, 36),
                  emitter=IsoLineEmitter(0.01, 0.2), cfg=DiscoveryConfig(), seed=0, budget=10,
                  snapshot_models=True)


def test_the_curve_ends_each_iteration_at_its_metrics_row():
    run = run_all(make("qd", budget=1500))
    metrics, curve = run.metrics_table(), run.curve_table()
    at = metrics["n_evals"].astype(int) - 1
    for key in ("size", "qd_score", "max_fitness", "mean_fitness", "coverage"):
        np.testing.assert_array_equal(curve[key][at], metrics[key], err_msg=key)
    # and in between it moves one evaluation at a time: size grows by at most one
    assert set(np.diff(curve["size"]).tolist()) <= {0, 1}
    assert curve["size"][0] == 1 and curve["size"][-1] == len(run.archive)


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


@pytest.mark.parametrize("algo", list(ALGORITHMS))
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
    for key, value in whole.predictions_table().items():
        np.testing.assert_array_equal(value, resumed.predictions_table()[key])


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
    with pytest.raises(ValueError, match="empty archive"):
        full = UnstructuredArchive(0.1, 0.1, 3, 2, 36)
        full.add(np.zeros((1, 36)), [[0.5, 0.5]], [0.0])
        Discovery(task=OMNI, evaluate=FakeEvaluator(), archive=full, emitter=IsoLineEmitter(),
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


def test_prediction_records_match_what_was_predicted_and_evaluated():
    sur = PerfectSurrogate(OMNI, noise=0.02)
    run = run_all(make("daqd", budget=1500, surrogate=sur, cfg=DiscoveryConfig(min_imagined_additions=50)))
    p = run.predictions_table()
    table = run.metrics_table()
    imagined = table["source"] == SOURCES.index("imagination")
    real_per_iter = np.diff(np.concatenate([[0], table["n_evals"]]))
    # one record per real evaluation of a model-chosen skill, and none for the others
    assert len(p["iteration"]) == real_per_iter[imagined].sum() > 0
    assert set(p["iteration"]) == set(table["iteration"][imagined].astype(int))
    # the predicted side is the fake model's noisy copy of what the fake robot does
    noise = p["predicted_descriptors"] - p["descriptors"]
    assert 0.005 < noise.std() < 0.04
    assert np.all(p["training_call"] >= 0) and np.all(np.diff(p["training_call"]) >= 0)
    assert p["training_call"].max() < len(sur.trainings)
    trainings = run.trainings_table()
    np.testing.assert_array_equal(trainings["iteration"], sur.trainings)
    assert np.all(np.diff(trainings["n_evals"]) > 0) and trainings["n_evals"][-1] <= run.n_evals
    assert set(np.unique(p["status"])) <= {0, 1, 2}
    # true/false positives are the statuses of those records, iteration by iteration
    for it in np.unique(p["iteration"]):
        rows = p["iteration"] == it
        assert table["true_pos"][it] == (p["status"][rows] > 0).sum()
        assert table["false_pos"][it] == (p["status"][rows] == 0).sum()
    assert tuple(k for k in p if k in PREDICTION_COLUMNS) == PREDICTION_COLUMNS


def test_fallback_generation_is_not_counted_as_model_chosen():
    class Pessimist(PerfectSurrogate):
        def predict(self, genotypes):
            d, f, dis = super().predict(genotypes)
            return np.full_like(d, 0.5), np.full_like(f, -np.pi), dis  # nothing novel

    run = run_all(make("daqd", budget=900, surrogate=Pessimist(OMNI), cfg=DiscoveryConfig(max_imagined_generations=2)))
    table = run.metrics_table()
    fallback = (table["imagined_generations"] > 0) & (table["source"] == SOURCES.index("variation"))
    assert fallback.sum() >= 2
    assert np.all(table["true_pos"][fallback] == 0) and np.all(table["false_pos"][fallback] == 0)
    assert len(run.predictions_table()["iteration"]) == 0


def test_loop_and_surrogate_draw_independent_streams():
    from daqd.rng import STREAMS, generator, torch_seed

    draws = {name: generator(7, name).random(4) for name in STREAMS}
    assert len({d.tobytes() for d in draws.values()}) == len(STREAMS)
    # the loop's stream is the first child of SeedSequence(seed), not default_rng(seed)
    assert not np.array_equal(draws["loop"], np.random.default_rng(7).random(4))
    expected = np.random.default_rng(np.random.SeedSequence(7).spawn(len(STREAMS))[0]).random(4)
    np.testing.assert_array_equal(draws["loop"], expected)
    run = make("qd", seed=7)
    np.testing.assert_array_equal(run.rng.random(4), draws["loop"])
    assert 0 <= torch_seed(7) < 2**63 and torch_seed(7) != torch_seed(8)


def test_every_part_keeps_its_contract():
    """The registry's archives and the test fakes have what the protocols declare."""
    from daqd.qd.protocols import Archive, Surrogate, missing_members

    from daqd.qd.emitters import Emitter

    for algo in ALGORITHMS:
        run = make(algo, budget=10)
        assert missing_members(run.archive, Archive) == [], algo
        assert missing_members(run.emitter, Emitter) == [] == missing_members(run.init_emitter, Emitter), algo
    assert missing_members(PerfectSurrogate(OMNI), Surrogate) == []
    assert missing_members(CountingEmitter(), Emitter) == []

    class Incomplete:
        def predict(self, genotypes): ...

        def observe(self, trajectory): ...

    missing = missing_members(Incomplete(), Surrogate)
    assert "maybe_train" in missing and any(m.startswith("observe(") for m in missing)


def test_map_elites_keeps_one_elite_per_cell():
    run = run_all(make("map-elites", budget=3000))
    cells = run.archive.cell_of(run.archive.descriptors)
    assert len(np.unique(cells)) == len(run.archive) > 50
    assert run.archive.cells == 20
    qd = run_all(make("random", budget=3000))
    assert OMNI.qd_score(run.archive.fitness) > 0 and len(qd.archive) > 0


def test_the_loop_tells_its_emitter_what_became_of_each_batch():
    emitter = CountingEmitter()
    run = make("qd", budget=1000)
    run.emitter = emitter
    run = run_all(run)
    init = sum(1 for row in run.metrics if row[METRIC_COLUMNS.index("source")] == SOURCES.index("random"))
    assert emitter.tells == len(run.metrics) - init > 0
    evaluated = np.diff([0] + [row[METRIC_COLUMNS.index("n_evals")] for row in run.metrics])[init:]
    assert [n for n, _ in emitter.told] == evaluated.tolist()  # the batch as evaluated, cut at the budget
    assert 0 < emitter.added <= sum(n for n, _ in emitter.told)
    assert run.state()["emitter"]["counts"].tolist() == [emitter.tells, emitter.added]
