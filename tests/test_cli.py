"""The ``daqd`` command: resume after SIGKILL, inspect, and bad input."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from daqd.cli import main

DAQD = [sys.executable, "-m", "daqd.cli"]


def _digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


#: a DA-QD small enough to train in seconds, still through every code path
TINY_DAQD = json.dumps({"ensemble": {"hidden": [16, 16]}, "training": {"max_steps": 30},
                        "discovery": {"max_imagined_generations": 3}})


def _discover(out, *extra, algo="qd"):
    config = ["--config-json", TINY_DAQD] if algo == "daqd" else []
    return DAQD + ["discover", "--algo", algo, "--budget", "500", "--seed", "1", "--workers", "2",
                   "--out", str(out), "--snapshots", "300", "--no-progress", *config, *extra]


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
    assert _digest(out) == _digest(whole)
    assert not ckpt.exists()  # cleaned up once the run file is written

    info = json.loads(subprocess.run(DAQD + ["inspect", str(out), "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    assert info["format"] == "daqd.run" and info["n_evals"] == 500
    assert list(info["snapshots"]) == ["eval_300"]
    assert info["archive"]["size"] > 0 and info["config"]["budget"] == 500
    if algo == "daqd":
        # a prediction summary per training call whose model chose skills
        calls = info["predictions"]
        assert calls and all(c["records"] > 0 for c in calls)
        assert sum(c["records"] for c in calls) == info["metrics"]["true_pos_total"] + info["metrics"]["false_pos_total"]
        assert all(c["descriptor_error_median_l"] == pytest.approx(c["descriptor_error_median"] / 0.015) for c in calls)


@pytest.mark.slow
def test_map_elites_runs_from_the_cli(tmp_path):
    out = tmp_path / "me.h5"
    subprocess.run(DAQD + ["discover", "--algo", "map-elites", "--task", "omni", "--budget", "300", "--seed", "0",
                           "--workers", "2", "--out", str(out), "--no-progress",
                           "--config-json", '{"grid": {"cells": 40}}'], check=True, capture_output=True)
    info = json.loads(subprocess.run(DAQD + ["inspect", str(out), "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    assert info["algo"] == "map-elites" and info["n_evals"] == 300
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
