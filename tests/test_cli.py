"""The ``daqd`` command: resume after SIGKILL, inspect, and bad input."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from daqd.cli import main

from files import h5_differences, sha256

DAQD = [sys.executable, "-m", "daqd.cli"]


#: a DA-QD small enough to train in seconds, still through every code path
TINY_DAQD = json.dumps({"ensemble": {"hidden": [16, 16]}, "training": {"max_steps": 30},
                        "discovery": {"max_imagined_generations": 3}})


def _discover(out, *extra, algo="qd"):
    """200 evaluations: the initial batch of 100, then 100 of a batch of 200 (the snapshot at
    150 falls inside it)."""
    config = ["--config-json", TINY_DAQD] if algo == "daqd" else []
    return DAQD + ["discover", "--algo", algo, "--budget", "200", "--seed", "1", "--workers", "2",
                   "--out", str(out), "--snapshots", "150", "--no-progress", *config, *extra]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["qd", "daqd"])
def test_killed_run_resumes_to_the_identical_file(tmp_path, algo):
    whole = tmp_path / "whole.h5"
    subprocess.run(_discover(whole, algo=algo), check=True, capture_output=True)

    out = tmp_path / "killed.h5"
    ckpt = tmp_path / "killed.ckpt.h5"
    proc = subprocess.Popen(_discover(out, "--checkpoint-every", "0", algo=algo), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 120
    while not ckpt.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ckpt.exists(), "no checkpoint appeared"
    time.sleep(0.3)  # let it get into the next iteration
    os.killpg(proc.pid, signal.SIGKILL)  # the run and its simulator workers
    proc.wait()
    assert not out.exists()

    done = subprocess.run(_discover(out, algo=algo), check=True, capture_output=True, text=True)
    assert "resumed" in done.stderr
    assert sha256(out) == sha256(whole), (h5_differences(out, whole), done.stderr)
    assert not ckpt.exists()  # cleaned up once the run file is written

    if algo == "qd":
        # a snapshot observes: without --snapshots (the real simulator) every dataset but
        # /snapshots is the same, the per-evaluation /curve included
        import h5py
        import numpy as np

        plain = tmp_path / "plain.h5"
        subprocess.run([a for a in _discover(plain, algo=algo) if a not in ("--snapshots", "150")], check=True,
                       capture_output=True)

        def datasets(path):
            with h5py.File(path, "r") as f:
                found = {}
                f.visititems(lambda k, v: found.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
                return found

        a, b = datasets(plain), datasets(out)
        assert sorted(a) == sorted(k for k in b if not k.startswith("snapshots/")) and "curve/qd_score" in a
        for key, value in a.items():
            np.testing.assert_array_equal(value, b[key], err_msg=key)
        assert 150 not in a["metrics/n_evals"]  # 150 fell inside a batch

    info = json.loads(subprocess.run(DAQD + ["inspect", str(out), "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    assert info["format"] == "daqd.run" and info["n_evals"] == 200
    assert list(info["snapshots"]) == ["eval_150"]
    assert info["archive"]["size"] > 0 and info["config"]["budget"] == 200
    if algo == "daqd":
        # a prediction summary per training call whose model chose skills
        calls = info["predictions"]
        assert calls and all(c["records"] > 0 for c in calls)
        assert sum(c["records"] for c in calls) == info["metrics"]["true_pos_total"] + info["metrics"]["false_pos_total"]
        assert all(c["descriptor_error_median_l"] == pytest.approx(c["descriptor_error_median"] / 0.015) for c in calls)


@pytest.mark.slow
def test_killed_transfer_resumes_to_the_identical_file(tmp_path):
    import numpy as np

    from daqd.experiment import write_model
    from daqd.models.ensemble import EnsembleConfig
    from daqd.models.surrogates import DynamicsSurrogate
    from daqd.models.training import TrainingConfig
    from daqd.tasks import get_task

    from fakes import FakeEvaluator

    sur = DynamicsSurrogate(get_task("omni"), np.zeros(48), EnsembleConfig(hidden=(16, 16)), TrainingConfig(max_steps=20),
                            seed=0)
    genotypes = np.random.default_rng(0).uniform(size=(10, 36))
    sur.observe(genotypes, FakeEvaluator()(genotypes))
    sur.maybe_train(0)
    model = write_model(tmp_path / "model.h5", sur, {"task": "omni"}, seed=0)

    def command(out, *extra):
        return DAQD + ["transfer", "--model", str(model), "--imagined", "600", "--seed", "1", "--workers", "2",
                       "--out", str(out), "--no-progress", "--config-json",
                       json.dumps({"discovery": {"init_batch": 50, "batch_size": 50}, "few_shot": 3}), *extra]

    whole = tmp_path / "whole.h5"
    subprocess.run(command(whole), check=True, capture_output=True)
    out = tmp_path / "killed.h5"
    ckpt = tmp_path / "killed.ckpt.h5"
    proc = subprocess.Popen(command(out, "--checkpoint-every", "0"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 120
    while not ckpt.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ckpt.exists(), "no checkpoint appeared"
    time.sleep(0.3)  # into the next imagined generation
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()

    done = subprocess.run(command(out), check=True, capture_output=True, text=True)
    assert "resumed" in done.stderr
    assert sha256(out) == sha256(whole), (h5_differences(out, whole), done.stderr)
    assert not ckpt.exists()


@pytest.mark.slow
def test_map_elites_runs_from_the_cli(tmp_path):
    out = tmp_path / "me.h5"
    subprocess.run(DAQD + ["discover", "--algo", "map-elites", "--task", "omni", "--budget", "150", "--seed", "0",
                           "--workers", "2", "--out", str(out), "--no-progress",
                           "--config-json", '{"grid": {"cells": 40}}'], check=True, capture_output=True)
    info = json.loads(subprocess.run(DAQD + ["inspect", str(out), "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    assert info["algo"] == "map-elites" and info["n_evals"] == 150
    assert info["config"]["grid"] == {"cells": 40} and "archive" not in info["config"]
    from daqd import h5
    from daqd.qd.grid import GridArchive

    run = h5.read_run(out)
    cells = GridArchive(0.0, 1.0, 40, 2, 36).cell_of(run.descriptors)
    assert len(set(cells.tolist())) == len(cells) == info["archive"]["size"] > 0  # one elite per cell


def test_bad_input_is_named_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "run.h5"
    args = ["discover", "--algo", "qd", "--budget", "100", "--out", str(out), "--no-progress"]
    assert main(args + ["--config-json", '{"discovery": {"batch_sise": 10}}']) == 2
    assert "batch_sise" in capsys.readouterr().err
    assert main(args + ["--config-json", '{"archive": {"l": -1}}']) == 2
    assert "archive" in capsys.readouterr().err
    assert main(args + ["--config-json", '{"sim": {"physics_step": 0.05}}']) == 2
    assert "physics_step" in capsys.readouterr().err
    assert main(args + ["--config-json", "{nope"]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        main(["discover", "--algo", "qd", "--budget", "0", "--out", str(out)])
    with pytest.raises(SystemExit):
        main(["discover", "--algo", "nsga", "--budget", "10", "--out", str(out)])
    assert main(["inspect", str(tmp_path / "missing.h5")]) == 2
    bogus = tmp_path / "bogus.h5"
    bogus.write_text("hello")
    assert main(["inspect", str(bogus)]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err
    assert main(["transfer", "--model", str(bogus), "--imagined", "10", "--out", str(tmp_path / "t.h5")]) == 2
    assert not (tmp_path / "t.h5").exists()


def test_snapshot_beyond_budget_is_refused(tmp_path, capsys):
    out = tmp_path / "run.h5"
    code = main(["discover", "--algo", "qd", "--budget", "100", "--snapshots", "500", "--out", str(out), "--no-progress"])
    assert code == 2 and "outside" in capsys.readouterr().err
    assert not out.exists()


def test_random_run_never_imports_torch(tmp_path):
    # the model configs are validated for every stage; only DA-QD/M-QD may pay for torch
    code = (
        "import sys; from daqd.experiment import discover; "
        f"discover('omni', 'random', 10, 0, {str(tmp_path / 'r.h5')!r}, progress=False); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.split()[-1] == "False"


# -- reliability: input refused before any compute, one line per error ---------------------


def test_config_file_and_json_merge_key_by_key(tmp_path):
    from daqd.stage_config import stage_config

    f = tmp_path / "stage.yaml"
    f.write_text("archive: {eps: 0.2, l: 0.03}\ndiscovery: {batch_size: 50}\n")
    merged = stage_config(str(f), '{"archive": {"k": 3}}')
    assert merged == {"archive": {"eps": 0.2, "l": 0.03, "k": 3}, "discovery": {"batch_size": 50}}


@pytest.mark.parametrize("flag, value, named", [
    ("--budget", "1.5e0", "--budget"), ("--budget", "1.23456e2", "--budget"), ("--budget", "1e400", "--budget"),
    ("--seed", "-1", "--seed"), ("--seed", str(2**63), "--seed"), ("--checkpoint-every", "nan", "--checkpoint-every"),
    ("--workers", "1000", "--workers"), ("--threads", "0", "--threads"), ("--threads", "99999", "--threads"),
])
def test_numbers_that_are_not_what_they_say_are_refused(tmp_path, capsys, flag, value, named):
    out = tmp_path / "run.h5"
    args = {"--budget": "100", "--seed": "0"}
    args[flag] = value
    argv = ["discover", "--algo", "qd", "--out", str(out), "--no-progress"] + [a for kv in args.items() for a in kv]
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


def test_exponent_budgets_that_are_integers_are_accepted():
    from daqd.cli import _positive_int

    assert _positive_int("5e4") == 50_000 and _positive_int("1000") == 1000


def test_outputs_that_cannot_be_written_are_refused_before_compute(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    base = ["discover", "--algo", "qd", "--budget", "100", "--no-progress"]
    assert main(base + ["--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main(base + ["--out", str(a_file / "run.h5")]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    assert main(base + ["--algo", "daqd", "--out", str(tmp_path / "r.h5"), "--model-out", str(tmp_path)]) == 2
    assert "--model-out" in capsys.readouterr().err
    # a model file from an algorithm that trains none (M-QD and the DA-QDs write one)
    assert main(base + ["--out", str(tmp_path / "q.h5"), "--model-out", str(tmp_path / "m.h5")]) == 2
    err = capsys.readouterr().err
    assert "qd trains no model" in err and "mqd, daqd, daqd-inv" in err
    assert not (tmp_path / "q.h5").exists() and not (tmp_path / "m.h5").exists()
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert main(base + ["--out", str(locked / "run.h5")]) == 2
        assert "permission denied" in capsys.readouterr().err
    assert main(["aggregate", "navigation", "--trials", str(a_file), "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


@pytest.mark.parametrize("extra, named", [
    (["--config-json", "[1, 2]"], "JSON object"),
    (["--config-json", '{"archive": 5}'], "archive"),
    (["--config", "DIR"], "not a file"),
    (["--config", "BROKEN"], "not valid YAML"),
])
def test_bad_stage_configs_get_one_line(tmp_path, capsys, extra, named):
    broken = tmp_path / "broken.yaml"
    broken.write_text("archive: {eps: [\n")
    extra = [{"DIR": str(tmp_path), "BROKEN": str(broken)}.get(a, a) for a in extra]
    code = main(["discover", "--algo", "qd", "--budget", "10", "--out", str(tmp_path / "r.h5"), "--no-progress", *extra])
    err = capsys.readouterr().err
    assert code == 2 and named in err and len(err.strip().splitlines()) == 1, err


def test_damaged_or_foreign_files_get_one_line(tmp_path, capsys):
    import h5py
    import numpy as np

    from daqd import h5

    path = h5.write_file(tmp_path / "run.h5", "daqd.run", {"metrics": {"n_evals": np.arange(3)}},
                         attrs={"task": "omni", "algo": "qd", "n_evals": 3})
    assert main(["plot", "repertoire", "--run", str(path), "--out", str(tmp_path / "f.png")]) == 2
    err = capsys.readouterr().err
    assert "without archive" in err and str(path) in err and len(err.strip().splitlines()) == 1
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = "2"
    assert main(["inspect", str(path)]) == 2
    assert "not an integer" in capsys.readouterr().err
    csv = tmp_path / "t.csv"
    csv.write_text("a,b\n1,2\n")
    assert main(["plot", "navigation", "--csv", str(csv), "--out", str(tmp_path / "n.png")]) == 2
    err = capsys.readouterr().err
    assert "lacks columns" in err and "daqd aggregate navigation" in err


def test_a_version_2_run_file_is_refused_naming_the_file_and_the_version(tmp_path, capsys):
    import h5py

    from daqd.cli import main as daqd_main

    from fakes import fake_run
    from daqd.experiment import write_run

    run = fake_run("qd", 300, 0)
    while not run.finished:
        run.step()
    path = write_run(tmp_path / "old.h5", run, {})
    with h5py.File(path, "r+") as f:  # as a run written before per-evaluation curves
        f.attrs["format_version"] = 2
        del f["curve"]
    for args in (["inspect", str(path)],
                 ["aggregate", "sample-efficiency", "--runs", str(path), "--out", str(tmp_path / "se.csv")]):
        assert daqd_main(args) == 2
        err = capsys.readouterr().err
        assert str(path) in err and "version 2" in err and "reads version 3" in err and "rerun" in err, err
    assert not (tmp_path / "se.csv").exists()


def test_multi_line_errors_are_folded():
    from daqd.cli import _one_line
    from daqd.errors import DaqdError

    text = _one_line(DaqdError("three problems:\n  a\n  b\nthe last one"))
    assert "\n" not in text and text.startswith("three problems:") and "the last one" in text
    assert _one_line(FileNotFoundError(2, "no such file", "/x/run.h5")) == "/x/run.h5: no such file"


# -- a refusal is one line and exit 2; a bug keeps its traceback -----------------------------


def _failing(monkeypatch, error):
    import daqd.inspect

    def describe(path):
        raise error

    monkeypatch.setattr(daqd.inspect, "describe", describe)


@pytest.mark.parametrize("error", [KeyError("archive"), TypeError("bad operand"), RuntimeError("worker died"),
                                   ValueError("an internal check"), OSError(5, "Input/output error")])
def test_an_error_that_is_no_refusal_is_a_bug_and_keeps_its_traceback(tmp_path, capsys, monkeypatch, error):
    _failing(monkeypatch, error)
    with pytest.raises(type(error)):
        main(["inspect", str(tmp_path / "any.h5")])
    assert capsys.readouterr().err == ""


def test_a_dead_simulator_worker_is_one_line_exit_1_and_says_whether_a_rerun_resumes(tmp_path, capsys, monkeypatch):
    import daqd.experiment
    from daqd.errors import WorkerDied

    died = WorkerDied("simulator worker 1 (w1, pid 7) was killed by SIGKILL")
    _failing(monkeypatch, died)
    assert main(["inspect", str(tmp_path / "any.h5")]) == 1
    err = capsys.readouterr().err
    assert err == f"daqd inspect: failed: {died}; no output was written; rerun the command\n"

    def discover(*args, **kwargs):
        raise died

    monkeypatch.setattr(daqd.experiment, "discover", discover)
    run = ["discover", "--algo", "qd", "--budget", "10", "--out", str(tmp_path / "run.h5"), "--no-progress"]
    assert main(run) == 1
    err = capsys.readouterr().err
    assert err.startswith("daqd discover: failed: simulator worker 1") and len(err.splitlines()) == 1
    assert err.endswith("rerunning the same command resumes from its last checkpoint, if it wrote one\n")
    with pytest.raises(WorkerDied):
        main(["--debug", *run])


@pytest.mark.parametrize("error, named", [
    ("config", "archive.l must be"), ("format", "not a daqd file"), ("input", "lacks columns"),
    ("os", "/data/run.h5: Permission denied"),
])
def test_refusals_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, error, named):
    from daqd.aggregate import InputError as AggregateInputError
    from daqd.config import ConfigError
    from daqd.errors import DaqdError, InputError
    from daqd.h5 import FormatError

    assert AggregateInputError is InputError  # importable where it was
    made = {"config": ConfigError("archive.l must be > 0"), "format": FormatError("r.h5: not a daqd file"),
            "input": InputError("t.csv: lacks columns ['x']"), "os": PermissionError(13, "Permission denied", "/data/run.h5")}
    assert isinstance(made[error], (DaqdError, OSError))
    _failing(monkeypatch, made[error])
    assert main(["inspect", str(tmp_path / "any.h5")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("daqd inspect: error: ") and named in err and len(err.strip().splitlines()) == 1, err
    _failing(monkeypatch, made[error])
    with pytest.raises(type(made[error])):
        main(["--debug", "inspect", str(tmp_path / "any.h5")])


def test_every_user_facing_error_class_is_a_daqd_error_and_still_a_value_error():
    from daqd.aggregate import InputError
    from daqd.checkpoint import CheckpointError
    from daqd.config import ConfigError
    from daqd.errors import DaqdError
    from daqd.h5 import FormatError
    from daqd.navigation.maze import MazeError

    for cls in (ConfigError, FormatError, CheckpointError, MazeError, InputError):
        assert issubclass(cls, DaqdError) and issubclass(cls, ValueError), cls


def test_exit_codes_of_the_command(tmp_path):
    # a missing budget is bad input (2, one line); a bug exits 1 with its traceback
    missing = subprocess.run(DAQD + ["discover", "--algo", "qd", "--out", str(tmp_path / "r.h5"), "--no-progress"],
                             capture_output=True, text=True)
    assert missing.returncode == 2, missing.stderr
    assert missing.stderr.strip() == "daqd discover: error: give --budget N or --budget-from TRANSFER.h5"
    bug = ("import sys, daqd.inspect; from daqd.cli import main\n"
           "def describe(path): return {}['archive']\n"
           "daqd.inspect.describe = describe\n"
           f"sys.exit(main(['inspect', {str(tmp_path / 'x.h5')!r}]))\n")
    done = subprocess.run([sys.executable, "-c", bug], capture_output=True, text=True)
    assert done.returncode == 1 and "Traceback" in done.stderr and "KeyError: 'archive'" in done.stderr, done.stderr


@pytest.mark.slow
def test_workers_stop_soon_after_their_parent_is_killed(tmp_path):
    script = (
        "import os, numpy as np; from daqd.hexapod.evaluator import Evaluator\n"
        "with Evaluator(workers=1) as ev:\n"
        "    print(ev._procs[0].pid, flush=True)\n"
        "    ev.evaluate(np.random.default_rng(0).random((400, 36)))\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    worker = int(proc.stdout.readline())
    time.sleep(1.0)  # the worker is inside its batch of 400 episodes (~40 s of work)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    def running(pid):
        try:  # a zombie (exited, not yet reaped by whoever adopted it) counts as stopped
            return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        if not running(worker):
            break
        time.sleep(0.2)
    else:
        os.kill(worker, signal.SIGKILL)
        raise AssertionError("the worker kept computing after its parent died")


# -- no output may be an input or another output of the same command ------------------------

#: (argv with {tmp}-relative names, the two names the refusal must give); every input named
#: here exists (a text file, so that a command which got past the check would fail otherwise)
SAME_FILE = {
    "discover-out-is-model-out": (["discover", "--algo", "daqd", "--budget", "10", "--out", "x.h5",
                                   "--model-out", "x.h5"], ("--model-out", "--out")),
    "discover-model-out-is-checkpoint": (["discover", "--algo", "daqd", "--budget", "10", "--out", "r.h5",
                                          "--model-out", "r.ckpt.h5"], ("--model-out", "checkpoint of --out")),
    "discover-model-out-is-episode-store": (["discover", "--algo", "daqd", "--budget", "10", "--out", "r.h5",
                                             "--model-out", "r.ckpt.episodes.h5"], ("--model-out", "episode store")),
    "discover-out-is-budget-from": (["discover", "--algo", "qd", "--budget-from", "t.h5", "--out", "t.h5"],
                                    ("--out", "--budget-from")),
    "discover-out-is-config": (["discover", "--algo", "qd", "--budget", "10", "--config", "c.yaml", "--out", "c.yaml"],
                               ("--out", "--config")),
    "transfer": (["transfer", "--model", "m.h5", "--imagined", "10", "--out", "m.h5"], ("--out", "--model")),
    "navigate": (["navigate", "--repertoire", "c.h5:50", "--out", "c.h5"], ("--out", "--repertoire")),
    "table1": (["aggregate", "table1", "--transfer", "t.h5", "--qd-equivalent", "e.h5", "--qd-upper", "u.h5",
                "--out", "t.h5"], ("--out", "--transfer")),
    "table1-long-is-an-input": (["aggregate", "table1", "--transfer", "t.h5", "--qd-equivalent", "e.h5", "--qd-upper",
                                 "tab_long.csv", "--out", "tab.csv"], ("beside --out", "--qd-upper")),
    "sample-efficiency": (["aggregate", "sample-efficiency", "--runs", "a.h5", "b.h5", "--out", "b.h5"],
                          ("--out", "--runs")),
    "sample-efficiency-md-is-out": (["aggregate", "sample-efficiency", "--runs", "a.h5", "--out", "se.md"],
                                    ("beside --out", "--out")),
    "ratio": (["aggregate", "sample-efficiency-ratio", "--runs", "a.h5", "--out", "a.h5"], ("--out", "--runs")),
    "navigation": (["aggregate", "navigation", "--trials", "t.h5", "--out", "t.h5"], ("--out", "--trials")),
    "plot-sample-efficiency": (["plot", "sample-efficiency", "--csv", "s.csv", "--out", "s.csv"], ("--out", "--csv")),
    "plot-repertoire": (["plot", "repertoire", "--run", "r.h5:10", "--out", "r.h5"], ("--out", "--run")),
    "plot-navigation": (["plot", "navigation", "--csv", "n.csv", "--out", "n.csv"], ("--out", "--csv")),
    "plot-navigation-paths": (["plot", "navigation-paths", "--csv", "n.csv", "--out", "n.csv"], ("--out", "--csv")),
    "plot-model-accuracy": (["plot", "model-accuracy", "--runs", "a.h5", "b.h5", "--out", "b.h5"], ("--out", "--runs")),
    "render": (["render", "r.gif", "--out", "r.gif"], ("--out", "FILE")),
    "render-repertoire": (["render", "t.h5", "--repertoire", "r.gif:5", "--out", "r.gif"], ("--out", "--repertoire")),
    "reference": (["reference", "--results", "res", "--config", "ref/config/c.yaml", "--out", "ref"],
                  ("--config", "--out")),
}


def _in(tmp_path, argv):
    """argv with its file names under tmp_path; every name that is not an option's value
    meant as output (--out, --model-out) created as a small text file."""
    outputs = {"--out", "--model-out"}
    done, inputs = [], []
    for i, a in enumerate(argv):
        if (a.endswith((".h5", ".csv", ".yaml", ".gif", ".md")) or ":" in a) and not a.startswith("-"):
            path = tmp_path / a
            if argv[i - 1] not in outputs:
                inputs.append(tmp_path / a.split(":")[0])
            a = str(path)
        elif argv[i - 1] == "--out" and argv[0] == "reference" or a == "res":
            a = str(tmp_path / a)
        done.append(a)
    for path in inputs:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"input {path.name}\n")
    return done, inputs


@pytest.mark.parametrize("case", list(SAME_FILE))
def test_an_output_that_is_an_input_or_another_output_is_refused(tmp_path, capsys, case):
    argv, named = SAME_FILE[case]
    argv, inputs = _in(tmp_path, argv)
    before = {p: p.read_bytes() for p in inputs}
    listing = sorted(tmp_path.rglob("*"))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ("same file" in err or "lies in" in err), err
    assert all(n in err for n in named), err
    assert {p: p.read_bytes() for p in inputs} == before  # nothing was read as a result, nor replaced
    assert sorted(tmp_path.rglob("*")) == listing


@pytest.mark.parametrize("link", ["hard", "symbolic"])
def test_links_to_an_input_are_the_input(tmp_path, capsys, link):
    trial = tmp_path / "t.h5"
    trial.write_text("input\n")
    alias = tmp_path / "sub" / "alias.h5"
    alias.parent.mkdir()
    (os.link if link == "hard" else os.symlink)(trial, alias)
    assert main(["aggregate", "navigation", "--trials", str(trial), "--out", str(alias)]) == 2
    err = capsys.readouterr().err
    assert "same file" in err and str(alias) in err and str(trial) in err
    assert trial.read_text() == "input\n"


def test_distinct_files_pass_the_check(tmp_path):
    from daqd.cli import check_distinct

    (tmp_path / "a.h5").write_text("a")
    check_distinct([("--runs", tmp_path / "a.h5"), ("--runs", tmp_path / "a.h5")],  # an input twice: not an output
                   [("--out", tmp_path / "o.csv"), ("--model-out", None)], [("--out", tmp_path / "ref")])



# -- the small things a new user runs into ---------------------------------------------------


@pytest.mark.parametrize("budget, message", [([], "give --budget N or --budget-from"),
                                             (["--budget", "7", "--budget-from", "T"], "not both")])
def test_budget_missing_or_given_twice_is_refused(tmp_path, capsys, budget, message):
    transfer = tmp_path / "t.h5"
    transfer.write_text("a transfer file would be read for its budget")
    budget = [str(transfer) if a == "T" else a for a in budget]
    assert main(["discover", "--algo", "qd", "--out", str(tmp_path / "r.h5"), "--no-progress", *budget]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("config, key", [('{"discovery": {"iso_sigma": Infinity}}', "discovery.iso_sigma"),
                                         ('{"archive": {"eps": NaN}}', "archive.eps"),
                                         ('{"training": {"lr": -Infinity}}', "training.lr")])
def test_non_finite_numbers_in_a_config_are_refused(tmp_path, capsys, config, key):
    code = main(["discover", "--algo", "daqd", "--budget", "10", "--out", str(tmp_path / "r.h5"), "--no-progress",
                 "--config-json", config])
    err = capsys.readouterr().err
    assert code == 2 and "expected a finite number" in err and key in err, err


@pytest.mark.parametrize("flag", ["--out", "--model-out"])
def test_an_empty_output_name_is_named(tmp_path, capsys, flag):
    argv = {"--out": str(tmp_path / "r.h5"), "--model-out": str(tmp_path / "m.h5"), flag: ""}
    assert main(["discover", "--algo", "daqd", "--budget", "10", "--no-progress", *[a for kv in argv.items() for a in kv]]) == 2
    err = capsys.readouterr().err
    assert f"{flag}: an empty file name" in err and "PosixPath" not in err, err


def test_pybullet_prints_no_banner():
    done = subprocess.run([sys.executable, "-c", "import daqd.hexapod.sim, daqd.render; print('imported')"],
                          check=True, capture_output=True, text=True)
    assert done.stdout.strip() == "imported" and "build time" not in done.stderr and done.stderr == "", done.stderr


def test_budget_from_records_the_transfer_it_came_from(tmp_path, monkeypatch):
    # what Table I pairs QD (Equivalent) by (daqd.aggregate.check_table1_inputs)
    import numpy as np

    import daqd.experiment
    from daqd import h5
    from daqd.stage_config import file_sha256

    transfer = h5.write_file(tmp_path / "t.h5", "daqd.transfer", {"x": np.zeros(1)}, attrs={"imagined_size": 42},
                             seed=3)
    called = {}
    monkeypatch.setattr(daqd.experiment, "discover", lambda *a, **kw: called.update(args=a, kwargs=kw))
    assert main(["discover", "--task", "forward", "--algo", "qd", "--budget-from", str(transfer), "--seed", "3",
                 "--out", str(tmp_path / "r.h5"), "--no-progress"]) == 0
    assert called["args"][2] == 42
    assert called["kwargs"]["budget_from"] == {"file": str(transfer), "seed": 3, "imagined_size": 42,
                                               "sha256": file_sha256(transfer)}


@pytest.mark.parametrize("algo, config, key", [("qd", {"ensemble": {"hiddn": 1}}, "hiddn"),
                                               ("daqd", {"invariant": {"heading_stat": True}}, "heading_stat"),
                                               ("map-elites", {"archive": {"l": -1}}, "archive.l")])
def test_sections_the_algorithm_does_not_read_are_checked_too(tmp_path, capsys, algo, config, key):
    out = tmp_path / "r.h5"
    code = main(["discover", "--algo", algo, "--budget", "10", "--out", str(out), "--no-progress",
                 "--config-json", json.dumps(config)])
    err = capsys.readouterr().err
    assert code == 2 and key in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_a_binary_config_file_is_named(tmp_path, capsys):
    binary = tmp_path / "config.yaml"
    binary.write_bytes(b"\x89HDF\r\n\x1a\n\xff\xfe\x00\x00")
    code = main(["discover", "--algo", "qd", "--budget", "10", "--out", str(tmp_path / "r.h5"), "--no-progress",
                 "--config", str(binary)])
    err = capsys.readouterr().err
    assert code == 2 and str(binary) in err and "not a text file" in err and "codec" not in err, err
    assert len(err.strip().splitlines()) == 1, err


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="no /proc")
def test_an_output_where_no_file_can_be_created_is_refused_before_compute(tmp_path, capsys, monkeypatch):
    import daqd.experiment

    # as root sees it: os.access says yes to every directory, /proc included
    monkeypatch.setattr(os, "access", lambda *a, **kw: True)
    monkeypatch.setattr(daqd.experiment, "discover", lambda *a, **kw: pytest.fail("computed before refusing"))
    code = main(["discover", "--algo", "qd", "--budget", "10", "--out", "/proc/run.h5", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "/proc/run.h5" in err and "cannot create a file in /proc" in err, err
    # the probe leaves nothing behind where it may write
    assert main(["aggregate", "navigation", "--trials", str(tmp_path / "missing.h5"),
                 "--out", str(tmp_path / "new" / "nav.csv")]) == 2
    assert list(tmp_path.iterdir()) == []
