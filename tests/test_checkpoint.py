"""Incremental checkpoints (daqd.checkpoint): resume, keys, crash safety, cost, stale temporaries."""

import json
import logging
import os
import subprocess
import sys
import shutil
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

import daqd.checkpoint as checkpoint
from daqd import h5, stages
from daqd.checkpoint import Checkpoint, remove_stale_temporaries
from daqd.experiment import DiscoverStage, checkpoint_path, discover
from daqd.hexapod.controller import targets_batch
from daqd.models.ensemble import EnsembleConfig
from daqd.models.replay import ReplayBuffer
from daqd.models.surrogates import DynamicsSurrogate
from daqd.models.training import TrainingConfig
from daqd.qd.discovery import DiscoveryConfig
from daqd.tasks import get_task
from daqd.trajectory import ACTION_DIM, STATE_DIM, T, Trajectory

from fakes import fake_run, fake_states

EPISODE_BYTES = (T + 1) * STATE_DIM * 4 + 36 * 8 + 8 + 4  # states, genotype, action_row, crc32


# tiny models: one torch thread (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def robot(params):
    """The fake robot, commanding the controller's targets as the simulator does."""
    params = np.asarray(params, float)
    return Trajectory(fake_states(params), targets_batch(params))


def zero_action_robot(params):
    """Actions that are no function of the genotype: the store must keep them."""
    params = np.asarray(params, float)
    return Trajectory(fake_states(params), np.full((len(params), T, ACTION_DIM), 0.25) * params[:, :1, None])


def make_run(capacity=2000, evaluator=robot, budget=900):
    sur = DynamicsSurrogate(get_task("omni"), np.zeros(STATE_DIM), EnsembleConfig(hidden=(8, 8)),
                            TrainingConfig(max_steps=10, batch_size=64), seed=0, replay_capacity=capacity)
    return fake_run("daqd", budget=budget, seed=0, surrogate=sur, evaluator=evaluator,
                    cfg=DiscoveryConfig(max_imagined_generations=2))


def finish(run, ckpt=None):
    while not run.finished:
        run.step()
        if ckpt is not None and not run.finished:
            ckpt.save(run, {})
    return run


def assert_same_run(a, b):
    np.testing.assert_array_equal(a.archive.genotypes, b.archive.genotypes)
    np.testing.assert_array_equal(a.archive.fitness, b.archive.fitness)
    np.testing.assert_array_equal(np.array(a.metrics), np.array(b.metrics))
    for key, value in a.predictions_table().items():
        np.testing.assert_array_equal(value, b.predictions_table()[key])
    for x, y in zip(a.surrogate.buffer.arrays(), b.surrogate.buffer.arrays()):
        np.testing.assert_array_equal(x, y)
    for k, w in a.surrogate.model_state()["weights"].items():
        np.testing.assert_array_equal(w, b.surrogate.model_state()["weights"][k])


def resume(path, config=None, **kw):
    ckpt = Checkpoint(path, config or {"test": 1})
    run = make_run(**kw)
    assert ckpt.restore(run)
    ckpt.attach(run)
    return run, ckpt, run.model_snapshots


# --- the ring and the resume -------------------------------------------------------


def test_rebuilt_ring_equals_the_original_after_wraparound(tmp_path):
    # capacity 1000 = 3 1/3 episodes: the oldest surviving episode is partly overwritten
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(1000)
    buf.keep_journal()
    surrogate = SimpleNamespace(episode_buffer=lambda: buf,
                                episode_actions=lambda g, steps: targets_batch(g)[:, :steps].astype(np.float32))
    run = SimpleNamespace(surrogate=surrogate, seed=0, n_evals=0, budget=20,
                          state=lambda: {"surrogate": {"replay": buf.state()}})
    ckpt = Checkpoint(tmp_path / "r.ckpt.h5", {"test": 1})
    for n in (2, 1, 3, 1, 2):
        g = rng.random((n, 36))
        actions = targets_batch(g)
        actions[0] += 1.0  # one episode per batch not derivable from its genotype: stored
        buf.add_episodes(g, rng.normal(size=(n, T + 1, STATE_DIM)), actions)
        ckpt.save(run, {})
    assert buf.transitions_seen == 9 * T and len(buf) == 1000
    state, _, episodes = Checkpoint(tmp_path / "r.ckpt.h5", {"test": 1}).load(surrogate)
    again = ReplayBuffer.from_state({**state["surrogate"]["replay"], "episodes": episodes})
    assert again.transitions_seen == buf.transitions_seen and len(again) == len(buf)
    for x, y in zip(again.arrays(), buf.arrays()):
        assert x.dtype == y.dtype == np.float32
        np.testing.assert_array_equal(x, y)
    draws = [b.sample(50, np.random.default_rng(3)) for b in (again, buf)]
    for x, y in zip(*draws):
        np.testing.assert_array_equal(x, y)
    attrs = h5.read_file(tmp_path / "r.ckpt.h5", "daqd.checkpoint").attrs
    assert attrs["episode_rows"] == 9 and attrs["action_rows"] == 5
    with h5py.File(tmp_path / "r.ckpt.episodes.h5") as f:  # an ordinary HDF5 file, room for the budget
        assert f["episodes/states"].shape == (20, T + 1, STATE_DIM)
        assert (f["episodes/action_row"][:9] >= 0).sum() == 5


def test_journal_keeps_only_what_the_ring_may_need():
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(2 * T)
    buf.keep_journal()
    for _ in range(5):
        g = rng.random((1, 36))
        buf.add_episodes(g, rng.normal(size=(1, T + 1, STATE_DIM)), targets_batch(g))
    assert len(buf.journal()) == 2  # the two batches the ring holds
    with pytest.raises(ValueError, match="add_episodes"):
        buf.add(*(np.zeros((1, d)) for d in (STATE_DIM, ACTION_DIM, STATE_DIM)))


@pytest.mark.parametrize("evaluator", [robot, zero_action_robot], ids=["derived_actions", "stored_actions"])
def test_resumed_run_is_bit_identical(tmp_path, evaluator):
    whole = finish(make_run(evaluator=evaluator))
    part = make_run(evaluator=evaluator)
    ckpt = Checkpoint(tmp_path / "r.ckpt.h5", {"test": 1})
    ckpt.attach(part)
    for _ in range(3):  # beyond the capacity of 2000 transitions: the ring has wrapped
        part.step()
        ckpt.save(part, {})
    assert part.surrogate.buffer.transitions_seen > 2000
    resumed, ckpt, _ = resume(tmp_path / "r.ckpt.h5", evaluator=evaluator)
    assert resumed.n_evals == part.n_evals
    for x, y in zip(resumed.surrogate.buffer.arrays(), part.surrogate.buffer.arrays()):
        np.testing.assert_array_equal(x, y)
    resumed.step()
    ckpt.save(resumed, {})  # a second generation of the checkpoint, from the resumed run
    again, ckpt, _ = resume(tmp_path / "r.ckpt.h5", evaluator=evaluator)
    assert_same_run(finish(again, ckpt), whole)


# --- through discover(): model snapshots, the identical files -------------------------


class Crash(Exception):
    pass


def fake_evaluator_class(crash_after=None):
    class FakeEvaluator:
        def __init__(self, workers=1, config=None):
            self.evaluated = 0
            self.start_state = np.zeros(STATE_DIM)

        def evaluate(self, params):
            if crash_after is not None and self.evaluated >= crash_after:
                raise Crash  # as a kill: discover() leaves its checkpoint behind
            self.evaluated += len(params)
            return robot(params)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    return FakeEvaluator


TINY = DiscoverStage({"ensemble": {"hidden": [8, 8]}, "training": {"max_steps": 10},
                      "discovery": {"max_imagined_generations": 2, "batch_size": 50, "min_imagined_additions": 20}})


def _discover(monkeypatch, out, crash_after=None, algo="daqd", snapshots=(200,)):
    import daqd.hexapod.evaluator

    monkeypatch.setattr(daqd.hexapod.evaluator, "Evaluator", fake_evaluator_class(crash_after))
    from daqd.algorithms import get_algorithm

    model_out = out.with_name("model.h5") if get_algorithm(algo).writes_model else None
    return discover("omni", algo, 400, 1, out, stage=TINY, snapshots=snapshots, model_out=model_out,
                    progress=False, checkpoint_every_s=0.0)


def _datasets(path) -> dict:
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        return out


@pytest.mark.parametrize("algo", ["qd", "mqd", "daqd", "map-elites"])
def test_run_files_with_and_without_a_snapshot_differ_only_in_snapshots(tmp_path, monkeypatch, algo):
    (tmp_path / "plain").mkdir()
    (tmp_path / "watched").mkdir()
    plain, watched = tmp_path / "plain" / "run.h5", tmp_path / "watched" / "run.h5"
    _discover(monkeypatch, plain, algo=algo, snapshots=())
    _discover(monkeypatch, watched, algo=algo, snapshots=(175,))  # inside a batch of 50 (100, 150, 200, ...)
    a, b = _datasets(plain), _datasets(watched)
    assert sorted(k for k in b if k.startswith("snapshots/")) and not any(k.startswith("snapshots/") for k in a)
    assert sorted(a) == sorted(k for k in b if not k.startswith("snapshots/"))
    for key, value in a.items():
        np.testing.assert_array_equal(value, b[key], err_msg=key)
    curve = h5.read_run(plain).curve
    snap = h5.read_run(f"{watched}:175")
    assert len(snap.fitness) == curve["size"][174] and 175 not in h5.read_run(plain).metrics["n_evals"]
    if algo == "daqd":  # the model file too: the same model, and its snapshot at 175
        m_plain, m_watched = _datasets(plain.with_name("model.h5")), _datasets(watched.with_name("model.h5"))
        assert sorted(m_plain) == sorted(k for k in m_watched if not k.startswith("snapshots/"))
        for key, value in m_plain.items():
            np.testing.assert_array_equal(value, m_watched[key], err_msg=key)
        assert any(k.startswith("snapshots/eval_175/") for k in m_watched)


@pytest.mark.parametrize("algo", ["daqd", "daqd-inv"])
def test_killed_between_the_two_parts_of_a_split_batch_resumes_to_identical_files(tmp_path, monkeypatch, algo):
    import daqd.qd.discovery

    (tmp_path / "whole").mkdir()
    (tmp_path / "killed").mkdir()
    whole, out = tmp_path / "whole" / "run.h5", tmp_path / "killed" / "run.h5"
    _discover(monkeypatch, whole, algo=algo, snapshots=(175,))
    real = daqd.qd.discovery.archive_arrays

    def killed(archive):  # the snapshot is taken between the batch's two parts: die there
        raise Crash

    monkeypatch.setattr(daqd.qd.discovery, "archive_arrays", killed)
    with pytest.raises(Crash):
        _discover(monkeypatch, out, algo=algo, snapshots=(175,))
    ckpt = checkpoint_path(out)
    assert ckpt.exists() and not out.exists()
    assert h5.read_file(ckpt, "daqd.checkpoint").attrs["n_evals"] < 175  # the last whole iteration
    monkeypatch.setattr(daqd.qd.discovery, "archive_arrays", real)
    _discover(monkeypatch, out, algo=algo, snapshots=(175,))
    for name in ("run.h5", "model.h5"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


def test_model_snapshots_survive_a_resume_and_files_are_identical(tmp_path, monkeypatch, caplog):
    (tmp_path / "whole").mkdir()
    (tmp_path / "killed").mkdir()
    whole = tmp_path / "whole" / "run.h5"
    _discover(monkeypatch, whole)
    out = tmp_path / "killed" / "run.h5"
    with pytest.raises(Crash):
        _discover(monkeypatch, out, crash_after=250)  # past the snapshot at 200
    ckpt = checkpoint_path(out)
    assert ckpt.exists() and not out.exists()
    assert h5.read_file(ckpt, "daqd.checkpoint").attrs["model_snapshots"] == "[200]"
    with caplog.at_level(logging.INFO):
        _discover(monkeypatch, out)
    assert "resumed" in caplog.text
    assert not ckpt.exists() and not checkpoint.store_path(ckpt).exists()
    for name in ("run.h5", "model.h5"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    model = h5.read_file(out.with_name("model.h5"), "daqd.dynamics_model")
    assert list(model.data["snapshots"]) == ["eval_200"]


# --- keys ----------------------------------------------------------------------------


def _saved(tmp_path, config=None):
    run = make_run()
    ckpt = Checkpoint(tmp_path / "r.ckpt.h5", config or {"budget": 900, "training": {"lr": 0.001}})
    ckpt.attach(run)
    run.step()
    ckpt.save(run, {})
    return ckpt.path


def test_other_code_starts_afresh_and_says_so(tmp_path, monkeypatch, caplog):
    path = _saved(tmp_path)
    written = checkpoint.source_hash()
    monkeypatch.setattr(checkpoint, "source_hash", lambda algo=None, stage="discover": "f" * 64)
    with caplog.at_level(logging.WARNING):
        assert Checkpoint(path, {"budget": 900, "training": {"lr": 0.001}}).load() is None
    message = caplog.text
    assert "other code" in message and "starting afresh" in message
    assert written[:12] in message and "f" * 12 in message and "daqd 0.1.0" in message


def test_other_arguments_start_afresh_naming_what_differs(tmp_path, caplog):
    path = _saved(tmp_path)
    with caplog.at_level(logging.WARNING):
        assert Checkpoint(path, {"budget": 900, "training": {"lr": 0.01}}).load() is None
    assert "other arguments/config" in caplog.text and "training.lr" in caplog.text
    assert "other code" not in caplog.text


def _package_copy(dest: Path, *edited: str) -> Path:
    """A copy of the daqd package with ``edited`` files changed (a comment appended)."""
    shutil.copytree(Path(checkpoint.__file__).parent, dest, ignore=shutil.ignore_patterns("__pycache__"))
    for name in edited:
        with open(dest / name, "a") as f:
            f.write("\n# edited\n")
    return dest


def test_editing_plots_or_the_cli_keeps_a_discovery_checkpoint(tmp_path, monkeypatch):
    """The key hashes what a discovery run executes: a checkpoint written before an edit
    of the figures or the CLI loads after it; one of the loop's code does not."""
    config = {"algo": "daqd", "budget": 900, "training": {"lr": 0.001}}

    def code_of(root):
        # the package as another process would see it after the edit (stages caches per root)
        monkeypatch.setattr(checkpoint, "source_hash",
                            lambda algo=None, stage="discover": stages.source_hash(stage, algo, root))

    code_of(_package_copy(tmp_path / "before" / "daqd"))
    run = make_run()
    ckpt = Checkpoint(tmp_path / "r.ckpt.h5", config, algo="daqd")
    ckpt.attach(run)
    run.step()
    ckpt.save(run, {})

    code_of(_package_copy(tmp_path / "plots" / "daqd", "plots.py", "cli.py", "accuracy.py"))
    assert Checkpoint(ckpt.path, config, algo="daqd").load(run.surrogate) is not None
    code_of(_package_copy(tmp_path / "loop" / "daqd", "models/ensemble.py"))
    assert Checkpoint(ckpt.path, config, algo="daqd").load(run.surrogate) is None


def test_the_key_hashes_the_algorithms_code_only():
    assert checkpoint.source_hash("daqd") == stages.source_hash("discover", "daqd")
    assert checkpoint.source_hash("qd") != checkpoint.source_hash("daqd")  # DA-QD's models
    assert len(checkpoint.source_hash()) == 64
    # a transfer's checkpoint is keyed on the transfer stage: the imagination's code included
    assert checkpoint.source_hash(stage="transfer") == stages.source_hash("transfer")
    assert "models/imagination.py" in stages.stage_sources("transfer")


def test_unreadable_checkpoint_is_ignored_with_a_warning(tmp_path, caplog):
    path = tmp_path / "r.ckpt.h5"
    path.write_bytes(b"not hdf5")
    with caplog.at_level(logging.WARNING):
        assert Checkpoint(path, {}).load() is None
    assert "ignoring unreadable checkpoint" in caplog.text


# --- crash safety ------------------------------------------------------------------


def test_a_write_never_committed_loads_the_previous_state(tmp_path, monkeypatch):
    whole = finish(make_run())
    part = make_run()
    ckpt = Checkpoint(tmp_path / "r.ckpt.h5", {"test": 1})
    ckpt.attach(part)
    part.step()
    ckpt.save(part, {})
    committed = part.n_evals
    part.step()

    def crash(*args, **kwargs):  # killed after the store was appended, before the main file moved
        raise Crash

    monkeypatch.setattr(checkpoint.h5, "write_file", crash)
    with pytest.raises(Crash):
        ckpt.save(part, {})
    monkeypatch.undo()
    with h5py.File(checkpoint.store_path(ckpt.path)) as f:  # the uncommitted rows are there...
        assert part.n_evals > committed and (f["episodes/crc32"][committed : part.n_evals] != 0).all()
    resumed, ckpt, _ = resume(tmp_path / "r.ckpt.h5")  # ...and ignored
    assert resumed.n_evals == committed
    resumed.step()
    ckpt.save(resumed, {})  # overwrites them
    again, ckpt, _ = resume(tmp_path / "r.ckpt.h5")
    assert_same_run(finish(again), whole)


@pytest.mark.parametrize("damage, message", [
    ("states", "differ from their checksums"), ("crc32", "differ from their digest"),
    ("genotypes", "differ from their checksums")])
def test_a_damaged_store_is_refused(tmp_path, caplog, damage, message):
    path = _saved(tmp_path)
    rows = h5.read_file(path, "daqd.checkpoint").attrs["episode_rows"]
    with h5py.File(checkpoint.store_path(path), "r+") as f:
        ds = f[f"episodes/{damage}"]
        index = (rows - 2,) + (0,) * (ds.ndim - 1)  # a row that refills the ring
        ds[index] = ds[index] * 0.5 if damage == "genotypes" else ds[index] + 1  # genotypes stay in [0, 1]
    with caplog.at_level(logging.WARNING):
        assert Checkpoint(path, {"budget": 900, "training": {"lr": 0.001}}).load(make_run().surrogate) is None
    assert message in caplog.text


# --- cost --------------------------------------------------------------------------------


def test_a_checkpoint_writes_only_the_new_episodes(tmp_path):
    run = make_run(capacity=1_000_000, budget=2000)
    ckpt = Checkpoint(tmp_path / "r.ckpt.h5", {"test": 1})
    ckpt.attach(run)
    for _ in range(3):
        run.step()
    ckpt.save(run, {})
    store = checkpoint.store_path(ckpt.path)
    old_rows, old_disk, old_main = run.n_evals, checkpoint.disk_bytes(store), ckpt.path.stat().st_size
    assert store.stat().st_size > 2000 * (T + 1) * STATE_DIM * 4 > 3 * old_disk  # allocated, not filled
    before = store.read_bytes()
    for _ in range(2):
        run.step()
    new_rows = run.n_evals - old_rows
    ckpt.save(run, {})
    grown = checkpoint.disk_bytes(store) - old_disk
    assert new_rows * EPISODE_BYTES <= grown <= new_rows * EPISODE_BYTES + 8 * 4096
    assert ckpt.last_save["episodes"] == new_rows
    # the main file does not carry the episodes
    assert ckpt.path.stat().st_size < old_main + 200 * 1024 < EPISODE_BYTES * 10
    # the store's structure and the old rows are byte for byte what they were; only new rows changed
    after = store.read_bytes()
    with h5py.File(store) as f:
        regions = {name: (f[name].id.get_offset(), f[name][0].nbytes) for name in
                   ("episodes/genotypes", "episodes/states", "episodes/action_row", "episodes/crc32")}
    first = min(offset for offset, _ in regions.values())
    assert after[:first] == before[:first]
    for name, (offset, row) in regions.items():
        old = slice(offset, offset + old_rows * row)
        assert after[old] == before[old], name
        new = slice(old.stop, old.stop + new_rows * row)
        assert after[new] != before[new], name
    changed = np.flatnonzero(np.frombuffer(after, np.uint8) != np.frombuffer(before, np.uint8))
    inside = np.zeros(len(changed), bool)
    for offset, row in regions.values():
        inside |= (changed >= offset + old_rows * row) & (changed < offset + (old_rows + new_rows) * row)
    assert inside.all()


# --- stale temporaries ------------------------------------------------------------------


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path, caplog):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        names = {
            f".run.h5.{dead.pid}.tmp": False,
            f"run.ckpt.h5.{dead.pid}.tmp": False,
            f".run.ckpt.h5.{dead.pid}.tmp": False,
            f".run.ckpt.h5.{alive.pid}.tmp": True,  # a run still writing it
            f".run.h5.{os.getpid()}.tmp": True,
            f".other.h5.{dead.pid}.tmp": True,  # not this run's
            "run.h5.tmp": True,
        }
        for name in names:
            (tmp_path / name).write_bytes(b"x")
        with caplog.at_level(logging.INFO):
            removed = remove_stale_temporaries([tmp_path / "run.h5", tmp_path / "run.ckpt.h5", None])
        assert sorted(p.name for p in removed) == sorted(n for n, keep in names.items() if not keep)
        assert all((tmp_path / n).exists() == keep for n, keep in names.items())
        assert f"process {dead.pid}" in caplog.text
    finally:
        alive.kill()
        alive.wait()


# --- a checkpoint is data: no pickle, a checksum ------------------------------------------


def test_the_state_encoding_round_trips_every_type_it_allows():
    import torch

    state = {
        "none": None, "flags": [True, False], "big": 2**70, "neg": -3, "floats": (0.1, -0.0, float("inf"), float("nan")),
        "text": "héllo/x", "np_scalars": [np.int64(7), np.float32(0.5), np.bool_(True), np.str_("dynamics"), np.uint64(2**64 - 1)],
        "arrays": {"f4": np.arange(6, dtype=np.float32).reshape(2, 3), "zero_d": np.asarray(3), "empty": np.zeros((0, 2)),
                   "bool": np.array([True, False]), "text": np.array(["a", "bc\0"]), "strided": np.arange(10)[::3],
                   "c": np.array([1 + 2j])},
        "tensor": torch.arange(4, dtype=torch.float64), 200: {"weights": np.ones(2)}, 3.5: "float key", "a/b": 1, "~0": 2,
        "nested": [[], (), {}, [None]],
    }
    spec, data = checkpoint.encode_state(state)
    again = checkpoint.decode_state(json.loads(json.dumps(spec)), data)
    assert checkpoint.state_digest(*checkpoint.encode_state(again)) == checkpoint.state_digest(spec, data)
    assert list(again) == list(state) and again["big"] == 2**70 and type(again["floats"]) is tuple
    assert str(again["floats"]) == str(state["floats"]) and again["text"] == "héllo/x"
    assert [type(v) for v in again["np_scalars"]] == [type(v) for v in state["np_scalars"]]
    assert again["np_scalars"][3] == "dynamics" and again["np_scalars"][4] == 2**64 - 1
    for key, value in state["arrays"].items():
        assert again["arrays"][key].dtype == value.dtype and again["arrays"][key].shape == value.shape, key
        np.testing.assert_array_equal(again["arrays"][key], value)
    assert isinstance(again["tensor"], torch.Tensor) and again["tensor"].dtype == torch.float64
    assert again[200]["weights"].tolist() == [1, 1] and again[3.5] == "float key" and again["a/b"] == 1
    assert again["nested"] == [[], (), {}, [None]]


@pytest.mark.parametrize("value", [object(), {(1, 2): 3}, np.array([object()]), np.zeros(2, [("a", "f4")]), b"bytes"])
def test_the_state_encoding_refuses_what_is_not_data(value):
    with pytest.raises(TypeError, match="checkpoint state"):
        checkpoint.encode_state({"x": value})


@pytest.mark.parametrize("spec, data, message", [
    ({"t": "pickle", "v": "gASV"}, None, "unknown state node type"),
    ({"t": "array", "dtype": "|O", "shape": [1]}, np.zeros(1), "not stored"),
    ({"t": "array", "dtype": "<f8", "shape": [2]}, np.zeros(3), "stored as"),
    ({"t": "array", "dtype": "<f8", "shape": [1]}, None, "without its dataset"),
    ({"t": "dict", "items": []}, {"extra": np.zeros(1)}, "does not describe"),
    ({"t": "tensor", "dtype": "Tensor", "shape": [1]}, np.zeros(1), "tensor node of dtype"),
    ({"t": "int", "v": "1e3"}, None, "int node"),
    ({"t": "scalar", "dtype": "<i8", "hex": "00"}, None, "of 1 bytes"),
])
def test_a_crafted_spec_is_refused(spec, data, message):
    with pytest.raises(checkpoint.CheckpointError, match=message):
        checkpoint.decode_state(spec, data)


def test_a_saved_state_is_datasets_under_its_path_and_no_pickle(tmp_path):
    path = _saved(tmp_path)
    with h5py.File(path) as f:
        assert f["state/run/archive/fitness"].dtype == np.float64
        assert f["state/run/surrogate/optimizer/param0/exp_avg"].dtype == np.float32
        assert f["state/run/rng"].dtype == np.uint64 and f["state/run/rng"].shape == (6,)
        uint8 = []
        f.visititems(lambda name, obj: uint8.append(name) if isinstance(obj, h5py.Dataset) and obj.dtype == np.uint8 else None)
        assert uint8 == ["state/episodes/batch_sha256"]  # no byte blob anywhere
        assert len(f.attrs["state_sha256"]) == 64


CRAFTS = ["tampered-value", "tampered-spec", "old-pickle", "pickle-in-current-format"]


@pytest.mark.parametrize("craft", CRAFTS)
def test_a_crafted_checkpoint_runs_nothing_and_the_run_ends_identical(tmp_path, monkeypatch, caplog, craft):
    import pickle

    (tmp_path / "whole").mkdir()
    (tmp_path / "killed").mkdir()
    _discover(monkeypatch, tmp_path / "whole" / "run.h5")
    out = tmp_path / "killed" / "run.h5"
    with pytest.raises(Crash):
        _discover(monkeypatch, out, crash_after=250)
    ckpt = checkpoint_path(out)
    marker = tmp_path / "executed"

    class Payload:  # what an old (pickled) checkpoint could make daqd run
        def __reduce__(self):
            return (open, (str(marker), "w"))

    content = h5.read_file(ckpt, "daqd.checkpoint")
    if craft == "tampered-value":
        with h5py.File(ckpt, "r+") as f:
            f["state/run/archive/fitness"][0] += 1e-9
        why = "differs from its checksum"
    elif craft == "tampered-spec":  # a spec that would make an object array
        spec = content.data["state_spec"].replace('"dtype":"<f8"', '"dtype":"|O"', 1)
        with h5py.File(ckpt, "r+") as f:
            del f["state_spec"]
            f["state_spec"] = spec
        why = "are not stored"
    else:
        blob = pickle.dumps({"run": Payload()})
        attrs = dict(content.attrs)
        if craft == "old-pickle":
            attrs["format_version"] = 3
        h5.write_file(ckpt, "daqd.checkpoint", {"state": np.frombuffer(blob, np.uint8)}, attrs=attrs,
                      config=content.config, seed=content.seed)
        why = "format version 3" if craft == "old-pickle" else "no typed state"
    with caplog.at_level(logging.INFO):
        _discover(monkeypatch, out)
    assert not marker.exists()
    assert "ignoring unreadable checkpoint" in caplog.text and why in caplog.text and "starting afresh" in caplog.text
    assert "resumed" not in caplog.text
    for name in ("run.h5", "model.h5"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


def test_no_pickle_in_the_package():
    # nothing in daqd reads a pickle: a file must never be able to run code
    root = Path(checkpoint.__file__).parent
    readers = [f"{p.relative_to(root)}:{i}" for p in root.rglob("*.py")
               for i, line in enumerate(p.read_text().splitlines(), 1) if "pickle.load" in line or "Unpickler" in line]
    assert readers == []


# --- a full disk: a checkpoint that cannot be written costs nothing but itself ---------------


def test_a_checkpoint_on_a_full_disk_fails_cleanly_and_keeps_the_previous_one():
    from full_disk import on_a_full_disk

    result = on_a_full_disk('''
        import numpy as np
        from daqd.checkpoint import Checkpoint
        from daqd.hexapod.controller import targets_batch
        from daqd.models.ensemble import EnsembleConfig
        from daqd.models.surrogates import DynamicsSurrogate
        from daqd.models.training import TrainingConfig
        from daqd.qd.discovery import DiscoveryConfig
        from daqd.tasks import get_task
        from daqd.trajectory import STATE_DIM, Trajectory
        from fakes import fake_run, fake_states

        def robot(params):
            params = np.asarray(params, float)
            return Trajectory(fake_states(params), targets_batch(params))

        def make():  # a replay buffer of whole episodes: a store to create and append to
            sur = DynamicsSurrogate(get_task("omni"), np.zeros(STATE_DIM), EnsembleConfig(hidden=(8, 8)),
                                    TrainingConfig(max_steps=2, batch_size=64), seed=0)
            return fake_run("daqd", budget=40, surrogate=sur, evaluator=robot,
                            cfg=DiscoveryConfig(init_batch=4, init_threshold=100))

        def attempt(ckpt, run):
            try:
                ckpt.save(run, {})
                return "saved"
            except OSError as e:
                return f"{e.filename}: {e.strerror}"

        run = make()
        ckpt = Checkpoint("/mnt/r.ckpt.h5", {"test": 1})
        ckpt.attach(run)
        run.step()
        result["create"] = attempt(ckpt, run)  # the store, created on a full disk
        result["after_create"] = sorted(os.listdir("/mnt"))
        os.remove("/mnt/filler")
        result["retry"] = attempt(ckpt, run)  # the same checkpoint, once there is room
        result["committed"] = run.n_evals
        fill()
        run.step()
        result["append"] = attempt(ckpt, run)  # new episodes, then the main file: no room for either
        os.remove("/mnt/filler")
        again = make()
        assert Checkpoint("/mnt/r.ckpt.h5", {"test": 1}).restore(again)
        result["loaded"] = again.n_evals
        result["after"] = attempt(ckpt, run)  # and the run goes on being checkpointed
        again = make()
        assert Checkpoint("/mnt/r.ckpt.h5", {"test": 1}).restore(again)
        result["loaded_after"] = again.n_evals
        result["n_evals"] = run.n_evals
    ''', size="2m")
    assert result["create"] == "/mnt/r.ckpt.episodes.h5: cannot write the file: No space left on device", result
    assert result["after_create"] == ["filler", "old.csv"]  # no temporary, no half store
    assert result["retry"] == "saved"
    assert result["append"].startswith("/mnt/r.ckpt") and "No space left on device" in result["append"], result
    assert result["loaded"] == result["committed"] == 4  # the previous checkpoint, whole
    assert result["after"] == "saved" and result["loaded_after"] == result["n_evals"] == 8
    assert result["listing"] == ["old.csv", "r.ckpt.episodes.h5", "r.ckpt.h5"]


def test_a_run_whose_checkpoints_fail_goes_on_and_resumes_identically(tmp_path, monkeypatch, caplog):
    import errno

    (tmp_path / "whole").mkdir()
    (tmp_path / "killed").mkdir()
    _discover(monkeypatch, tmp_path / "whole" / "run.h5")
    out = tmp_path / "killed" / "run.h5"
    real, calls = h5.RowFile.write_rows, []

    def full(self, name, start, rows):  # the first two checkpoints' appends find the disk full
        calls.append(name)
        if len(calls) <= 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        return real(self, name, start, rows)

    monkeypatch.setattr(h5.RowFile, "write_rows", full)
    with caplog.at_level(logging.WARNING), pytest.raises(Crash):
        _discover(monkeypatch, out, crash_after=250)
    failed = [r.getMessage() for r in caplog.records if "no checkpoint" in r.getMessage()]
    assert len(failed) == 2 and all(str(checkpoint.store_path(checkpoint_path(out))) in m for m in failed), failed
    assert "the run goes on" in failed[0]
    assert h5.read_file(checkpoint_path(out), "daqd.checkpoint").attrs["n_evals"] > 100  # later ones were written
    with caplog.at_level(logging.INFO):
        _discover(monkeypatch, out)
    assert "resumed" in caplog.text
    for name in ("run.h5", "model.h5"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


@pytest.mark.parametrize("failing", ["write_run", "write_model"])
def test_a_failed_final_write_resumes_from_the_finished_run_without_evaluating(tmp_path, monkeypatch, failing):
    import errno

    import daqd.experiment

    (tmp_path / "whole").mkdir()
    (tmp_path / "failed").mkdir()
    _discover(monkeypatch, tmp_path / "whole" / "run.h5")
    out = tmp_path / "failed" / "run.h5"

    def full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    with monkeypatch.context() as m:
        m.setattr(daqd.experiment, failing, full)
        with pytest.raises(OSError, match="No space left"):  # only checkpoint_every_s=inf: no periodic one
            discover("omni", "daqd", 400, 1, out, stage=TINY, snapshots=(200,), model_out=out.with_name("model.h5"),
                     progress=False, checkpoint_every_s=float("inf"))
    ckpt = checkpoint_path(out)
    assert h5.read_file(ckpt, "daqd.checkpoint").attrs["n_evals"] == 400  # the finished run
    evaluated = []
    import daqd.hexapod.evaluator

    class Counting(fake_evaluator_class()):
        def evaluate(self, params):
            evaluated.append(len(params))
            return super().evaluate(params)

    monkeypatch.setattr(daqd.hexapod.evaluator, "Evaluator", Counting)
    discover("omni", "daqd", 400, 1, out, stage=TINY, snapshots=(200,), model_out=out.with_name("model.h5"),
             progress=False, checkpoint_every_s=float("inf"))
    assert evaluated == []
    assert not ckpt.exists() and not checkpoint.store_path(ckpt).exists()
    for name in ("run.h5", "model.h5"):
        assert (tmp_path / "failed" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


# --- the emitter's state is the loop's ------------------------------------------------------


def test_a_stateful_emitter_survives_a_kill_and_the_run_ends_identical(tmp_path, monkeypatch):
    import dataclasses

    import daqd.qd.emitters
    from daqd.algorithms import ALGORITHMS

    from fakes import CountingEmitter

    made = []

    def counting(typed, surrogate):
        made.append(CountingEmitter())
        return made[-1]

    monkeypatch.setitem(ALGORITHMS, "qd", dataclasses.replace(ALGORITHMS["qd"], make_emitter=counting))
    for name in ("whole", "killed", "forgetful"):
        (tmp_path / name).mkdir()
    _discover(monkeypatch, tmp_path / "whole" / "run.h5", algo="qd")
    whole = made[-1]
    assert whole.tells > 4

    for name in ("killed", "forgetful"):
        out = tmp_path / name / "run.h5"
        with pytest.raises(Crash):
            _discover(monkeypatch, out, crash_after=250, algo="qd")
        tells, _ = h5.read_file(checkpoint_path(out), "daqd.checkpoint").data["state"]["run"]["emitter"]["counts"]
        assert 0 < tells < whole.tells  # in the checkpoint, as data
        if name == "forgetful":  # the control: an emitter whose state is not restored breeds another run
            monkeypatch.setattr(CountingEmitter, "load_state", lambda self, state: None)
        _discover(monkeypatch, out, algo="qd")
        if name == "killed":
            assert (made[-1].tells, made[-1].added) == (whole.tells, whole.added)
            assert out.read_bytes() == (tmp_path / "whole" / "run.h5").read_bytes()
        else:
            assert out.read_bytes() != (tmp_path / "whole" / "run.h5").read_bytes()
