"""Continual acquisition from a saved model checkpoint (tiny budgets)."""

import numpy as np
import pytest

from daqd import h5
from daqd.experiment import write_model
from daqd.models.ensemble import EnsembleConfig
from daqd.models.surrogates import DynamicsSurrogate
from daqd.models.training import TrainingConfig
from daqd.tasks import get_task
from daqd.transfer import TransferStage, load_model, transfer

from fakes import FakeEvaluator


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """A small ensemble trained on fake-robot transitions, saved as the DA-QD stage saves it."""
    task = get_task("omni")
    start = np.zeros(48)
    sur = DynamicsSurrogate(task, start, EnsembleConfig(hidden=(32, 32)), TrainingConfig(max_steps=30), seed=0)
    genotypes = np.random.default_rng(0).uniform(size=(20, 36))
    sur.observe(genotypes, FakeEvaluator()(genotypes))
    assert sur.maybe_train(0) is not None
    path = tmp_path_factory.mktemp("model") / "model.h5"
    write_model(path, sur, {"task": "omni"}, seed=0)
    return path, sur


def test_checkpoint_round_trip_predicts_identically(model_file):
    path, sur = model_file
    model, start, content = load_model(path)
    assert content.format == "daqd.dynamics_model"
    g = np.random.default_rng(1).uniform(size=(7, 36))
    from daqd.models.imagination import imagine

    a = imagine(sur.model, g, sur.start_state).states
    b = imagine(model, g, start).states
    np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_transfer_runs_from_a_saved_checkpoint(model_file, tmp_path):
    path, _ = model_file
    out = transfer(path, 600, seed=0, out=tmp_path / "transfer.h5", workers=0, progress=False,
                   stage=TransferStage(few_shot=3))
    content = h5.read_file(out, "daqd.transfer")
    imagined = content.data["imagined_archive"]
    n = len(imagined["fitness"])
    assert content.attrs["imagined_size"] == n and n > 3
    assert int(content.attrs["n_model_evals"]) == 600
    rows = h5.attr_json(content.attrs, "summary")
    assert set(rows) == {"DA-QD", "DA-QD (20-shot)", "DA-QD (0-shot)"}
    assert rows["DA-QD"]["evaluations"] == n
    real = content.data["real_evaluation"]["fitness"]
    assert len(real) == n
    # the selection really takes the lowest-disagreement skills...
    chosen = content.data["few_shot"]["indices"]
    dis = imagined["disagreement"]
    assert len(chosen) == 3 and np.max(dis[chosen]) <= np.min(np.delete(dis, chosen))
    # ... and 0-shot is the best imagined return among them, executed for real
    zero = int(content.data["few_shot"]["zero_shot_index"])
    assert zero in chosen and imagined["fitness"][zero] == np.max(imagined["fitness"][chosen])
    assert rows["DA-QD (0-shot)"]["best_return"] == pytest.approx(real[zero])
    assert rows["DA-QD (20-shot)"]["best_return"] == pytest.approx(real[chosen].max())
    assert rows["DA-QD"]["repertoire_size"] == len(content.data["real_archive"]["fitness"])
    # forward task: 6-D imagined descriptors
    assert imagined["descriptors"].shape == (n, 6)


class Crash(Exception):
    pass


class FakeSimulator:
    """The simulator of the real evaluations, answered by the fake robot."""

    crash = False

    def __init__(self, workers=1, config=None):
        pass

    def evaluate(self, params):
        if FakeSimulator.crash:
            raise Crash  # as a kill after the imagination
        return FakeEvaluator()(params)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


#: several imagined generations in a few hundred rollouts
SMALL = TransferStage(discovery={"init_batch": 50, "batch_size": 50}, few_shot=3)


@pytest.mark.parametrize("kill", ["imagining", "executing"])
def test_a_killed_transfer_resumes_to_the_identical_file(model_file, tmp_path, monkeypatch, kill):
    import daqd.hexapod.evaluator
    from daqd import transfer as transfer_module
    from daqd.experiment import checkpoint_path

    path, _ = model_file
    monkeypatch.setattr(daqd.hexapod.evaluator, "Evaluator", FakeSimulator)
    imagined, crash_at = [], [None]
    real_call = transfer_module.ImaginedEvaluator.__call__

    def counted(self, genotypes):
        if crash_at[0] is not None and len(imagined) >= crash_at[0]:
            raise Crash
        imagined.append(len(genotypes))
        return real_call(self, genotypes)

    monkeypatch.setattr(transfer_module.ImaginedEvaluator, "__call__", counted)

    def run(out, every=0.0):
        return transfer(path, 300, seed=0, out=out, workers=0, progress=False, stage=SMALL, checkpoint_every_s=every)

    whole = run(tmp_path / "whole.h5", every=float("inf"))
    assert sum(imagined) == 300 and len(imagined) > 4
    out = tmp_path / "killed.h5"
    imagined.clear()
    if kill == "imagining":
        crash_at[0] = 3  # three generations, checkpointed after each, then killed in the fourth
    else:
        FakeSimulator.crash = True
    try:
        with pytest.raises(Crash):
            run(out)
    finally:
        crash_at[0], FakeSimulator.crash = None, False
    ckpt = checkpoint_path(out)
    saved = h5.read_file(ckpt, "daqd.checkpoint").attrs["n_evals"]
    assert not out.exists() and saved == (sum(imagined) if kill == "imagining" else 300)
    imagined.clear()
    run(out)
    assert sum(imagined) == 300 - saved  # resumed: only what the checkpoint had not done
    assert out.read_bytes() == whole.read_bytes()
    assert not ckpt.exists()


@pytest.mark.parametrize("recorded, given, expected", [
    (None, None, "member0"),          # a model file that records no scoring: the stage's default
    ("mean", None, "mean"),           # the invariant DA-QD's model: scored on the members' mean
    ("member0", None, "member0"),     # the authors' DA-QD's model
    ("mean", "member0", "member0"),   # given in the transfer's own config: that wins
])
def test_imagined_skills_are_scored_as_the_models_algorithm_scores_them(model_file, tmp_path, monkeypatch,
                                                                        recorded, given, expected):
    import daqd.hexapod.evaluator
    from daqd import transfer as transfer_module

    _, sur = model_file
    path = tmp_path / "model.h5"
    write_model(path, sur, {"task": "omni", **({"discovery": {"aggregate": recorded}} if recorded else {})}, seed=0)
    monkeypatch.setattr(daqd.hexapod.evaluator, "Evaluator", FakeSimulator)
    modes = []
    real_init = transfer_module.ImaginedEvaluator.__init__

    def init(self, model, start_state, aggregate):
        modes.append(aggregate)
        real_init(self, model, start_state, aggregate)

    monkeypatch.setattr(transfer_module.ImaginedEvaluator, "__init__", init)
    discovery = {**SMALL.discovery, **({"aggregate": given} if given else {})}
    out = transfer(path, 100, seed=0, out=tmp_path / "t.h5", workers=0, progress=False,
                   stage=TransferStage(discovery=discovery, few_shot=3))
    assert modes == [expected]
    assert h5.read_file(out, "daqd.transfer").config["discovery"]["aggregate"] == expected
