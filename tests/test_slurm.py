"""The workflow through a real Slurm: a one-node cluster on this host
(tests/slurm/start-cluster: Slurm 22.05 from Debian, munge, no accounting), the smoke
preset's Table I with workflow/profiles/slurm-small, every compute job an sbatch job.

    python -m pytest -q -m slurm tests/test_slurm.py

Checks that `results/table1.csv` and the run, model and transfer files behind it are
byte-identical to the local `snakemake -c2` smoke run (the session's `smoke` fixture,
tests/conftest.py, which the workflow tests share), that a job cancelled with scancel is
reported as failed, and that `--rerun-incomplete` then finishes with the same files.
Needs root and Debian (apt-get installs slurm-wlm and munge the first time, ~30 s):
elsewhere the `slurm` tests skip and say why. The profile checks at the end need no
cluster and run with the rest of the suite.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from workflows import PAPER, REPO, SMOKE, copy_workflow, hashes, snakemake
from workflows import env as _env

START_CLUSTER = REPO / "tests/slurm/start-cluster"
CHECK_FIT = REPO / "workflow/profiles/check-fit"
SMALL = "workflow/profiles/slurm-small"
PAPER_PROFILE = "workflow/profiles/slurm"
# the rules that run through Slurm; the rest (tables, figures) are localrules
COMPUTE_RULES = {"discover", "discover_model", "discover_forward", "transfer", "navigate"}
TARGET = "results/table1.csv"
# the compute jobs behind Table I: each DA-QD's discovery and transfer, each one's QD
# (Equivalent) and one QD (Upp. Baseline); the invariant DA-QD's discovery is the local
# smoke run's, copied in and marked done (SEEDED): the same rule as the authors' DA-QD's,
# which runs through Slurm, and a minute of CPU less in every test session
SEEDED = ("results/discovery/omni/daqd-inv/seed0/run.h5", "results/discovery/omni/daqd-inv/seed0/model.h5")
TABLE1_JOBS = {"discover_model": 1, "transfer": 2, "discover_forward": 3}
# the job cancelled mid-run: the forward QD upper baseline (only Table I depends on it, so
# the rerun is short)
CANCELLED = ("discover_forward", "results/discovery/forward/qd_upper/seed0/run.h5",
             "logs/discover/forward_qd_upper_seed0.log")
TIMEOUT = 3600


def slurm(test):
    """Marks a test that needs the test cluster: `slurm`, and `slow` (`-m "not slow"` skips it)."""
    return pytest.mark.slurm(pytest.mark.slow(test))


# --------------------------------------------------------------------------------------
# helpers (the workflow copy and Snakemake runs: tests/workflows.py)
# --------------------------------------------------------------------------------------


def submissions(output: str) -> dict[str, str]:
    """Slurm job id -> rule, from a run's log ('Job 3 has been submitted with SLURM jobid 12
    (log: ...)' after 'rule discover:' ... 'jobid: 3')."""
    rule_of_job, current = {}, None
    for line in output.splitlines():
        m = re.match(r"^(?:local)?rule (\S+):\s*$", line)
        if m:
            current = m.group(1)
        m = re.match(r"^\s+jobid: (\d+)\s*$", line)
        if m and current:
            rule_of_job[m.group(1)] = current
    return {
        slurm_id: rule_of_job.get(job, "?")
        for job, slurm_id in re.findall(r"Job (\d+) has been submitted with SLURM jobid (\d+)", output)
    }


def differing(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


#: what a Slurm run of TARGET must have written (and the local smoke run too)
TABLE1_FILES = {
    TARGET,
    "results/discovery/omni/daqd/seed0/run.h5",
    "results/discovery/omni/daqd/seed0/model.h5",
    "results/transfer/daqd/seed0/transfer.h5",
    "results/discovery/forward/qd_equivalent-daqd/seed0/run.h5",
    "results/discovery/omni/daqd-inv/seed0/model.h5",
    "results/transfer/daqd-inv/seed0/transfer.h5",
    "results/discovery/forward/qd_equivalent-daqd-inv/seed0/run.h5",
    CANCELLED[1],
}


def assert_as_local_and_up_to_date(wf: Path, smoke, cluster: dict) -> None:
    """Every result of the Slurm run in ``wf`` (Table I and the files behind it) is
    byte-identical to the local smoke run's, and a dry run has nothing left to do."""
    remote = hashes(wf)
    assert set(remote) >= TABLE1_FILES, sorted(remote)
    assert differing(remote, {k: smoke.hashes.get(k) for k in remote}) == []
    assert "Nothing to be done" in snakemake(wf, TARGET, "-n", "--configfile", SMOKE, "--workflow-profile", SMALL,
                                             extra_env=cluster).stdout


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cannot_run_cluster() -> str | None:
    if sys.platform != "linux":
        return "Slurm test cluster: Linux only"
    if os.geteuid() != 0:
        return "Slurm test cluster: needs root (apt-get install slurm-wlm munge, slurmd)"
    have = all(shutil.which(b) for b in ("slurmctld", "slurmd", "sbatch", "munged"))
    if not have and not (shutil.which("apt-get") and Path("/etc/debian_version").exists()):
        return "Slurm test cluster: slurm-wlm/munge not installed and no Debian apt-get to install them"
    return None


# --------------------------------------------------------------------------------------
# fixtures: the cluster and the Slurm run (the local reference: `smoke`, tests/conftest.py)
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    """A one-node Slurm for this module; yields the environment its clients need."""
    reason = _cannot_run_cluster()
    if reason:
        pytest.skip(reason)
    # short path: munged's socket lives in it (unix socket paths are limited to 107 bytes)
    state = Path(tempfile.mkdtemp(prefix="daqd-slurm-", dir="/tmp"))
    env = {
        "DAQD_SLURM_DIR": str(state),
        "DAQD_SLURM_CTLD_PORT": str(_free_port()),
        "DAQD_SLURM_SLURMD_PORT": str(_free_port()),
    }
    t0 = time.monotonic()
    proc = subprocess.run(["bash", str(START_CLUSTER), "start"], env=_env(env),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=900)
    if proc.returncode == 3:
        shutil.rmtree(state, ignore_errors=True)
        pytest.skip(proc.stderr.strip().splitlines()[-1])
    if proc.returncode != 0:
        subprocess.run(["bash", str(START_CLUSTER), "stop"], env=_env(env), timeout=120)
        shutil.rmtree(state, ignore_errors=True)
        pytest.fail(f"start-cluster failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    # start prints `export SLURM_CONF=...` (Slurm's default path, /etc/slurm/slurm.conf)
    env["SLURM_CONF"] = re.search(r"^export SLURM_CONF=(\S+)$", proc.stdout, re.M).group(1)
    print(f"\nSlurm test cluster up in {time.monotonic() - t0:.1f} s: {proc.stderr.strip()}")
    try:
        yield env
    finally:
        stop = subprocess.run(["bash", str(START_CLUSTER), "stop"], env=_env(env),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=300)
        assert stop.returncode == 0, stop.stdout
        shutil.rmtree(state, ignore_errors=True)


@pytest.fixture(scope="module")
def slurm_run(cluster, smoke):
    """Table I of the smoke preset through Slurm with the small profile, in a fresh copy
    of the workflow (not under pytest's basetemp: another pytest session on the machine
    may delete that meanwhile) holding the SEEDED files of the local run. Returns
    (workdir, Snakemake's output)."""
    base = Path(tempfile.mkdtemp(prefix="daqd-slurm-run-"))
    wf = copy_workflow(base / "wf")
    for name in SEEDED:
        (wf / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(smoke / name, wf / name)
    snakemake(wf, "--touch", *SEEDED, "--configfile", SMOKE)
    t0 = time.monotonic()
    proc = snakemake(wf, TARGET, "--configfile", SMOKE, "--workflow-profile", SMALL, extra_env=cluster,
                     check=False, timeout=TIMEOUT)
    print(f"\nsmoke Table I through Slurm: {time.monotonic() - t0:.0f} s")
    try:
        assert proc.returncode == 0, f"Slurm run failed:\n{proc.stdout}"
        yield wf, proc.stdout
    finally:
        shutil.rmtree(base, ignore_errors=True)


# --------------------------------------------------------------------------------------
# the tests
# --------------------------------------------------------------------------------------


@slurm
def test_the_test_cluster_has_no_accounting(cluster):
    """What the profiles must cope with: sacct cannot answer, squeue can."""
    env = _env(cluster)
    sacct = subprocess.run(["sacct", "-X"], env=env, capture_output=True, text=True)
    assert sacct.returncode != 0 and "accounting storage is disabled" in (sacct.stdout + sacct.stderr).lower()
    sinfo = subprocess.run(["sinfo", "-h", "-o", "%P %a %D"], env=env, capture_output=True, text=True, check=True)
    assert sinfo.stdout.split() == ["debug*", "up", "1"]
    minjobage = subprocess.run(["scontrol", "show", "config"], env=env, capture_output=True, text=True, check=True)
    assert re.search(r"MinJobAge\s*=\s*300 sec", minjobage.stdout)


@slurm
def test_check_fit_names_what_does_not_fit_a_small_node(cluster, tmp_path):
    """The paper profile's 32-thread jobs would pend forever on this node: check-fit says
    so and gives the option; the small profile fits."""
    wf = copy_workflow(tmp_path / "wf")

    def check(*args):
        return subprocess.run([sys.executable, str(CHECK_FIT), *args], cwd=wf, env=_env(cluster),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)

    cores = len(os.sched_getaffinity(0))  # the node's CPUs (start-cluster: nproc)
    paper = check("--workflow-profile", PAPER_PROFILE, "--configfile", PAPER)
    if cores < 32:
        assert paper.returncode == 1, paper.stdout
        assert re.search(rf"^discover\s+20\s+32\s+16000\s+1440\s+NO: 32 CPUs > {cores} per node", paper.stdout, re.M), paper.stdout
        assert f"--max-threads {cores}" in paper.stdout
    capped = check("--workflow-profile", PAPER_PROFILE, "--configfile", PAPER, "--max-threads", str(cores))
    assert "CPUs >" not in capped.stdout, capped.stdout
    small = check("--workflow-profile", SMALL, "--configfile", SMOKE)
    assert small.returncode == 0, small.stdout
    assert "every Slurm job fits" in small.stdout


@slurm
def test_table1_through_slurm_is_byte_identical_to_a_local_run(slurm_run, smoke, cluster):
    wf, out = slurm_run
    subs = submissions(out)
    # every compute job was an sbatch job, and nothing else was
    stats = out.split("Job stats:")[1].split("Select jobs")[0]
    counts = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\S+)\s+(\d+)\s*$", stats, re.M)}
    assert {k: v for k, v in counts.items() if k in COMPUTE_RULES} == TABLE1_JOBS, out
    assert sorted(subs.values()) == sorted(r for r, n in TABLE1_JOBS.items() for _ in range(n)), (subs, out)
    assert "Falling back to 'sacct'" not in out
    states = subprocess.run(["squeue", "--states=all", "-h", "-o", "%i|%T"], env=_env(cluster),
                            capture_output=True, text=True, check=True).stdout
    state_of = dict(line.split("|") for line in states.split())
    assert all(state_of.get(j, "COMPLETED") == "COMPLETED" for j in subs), (subs, state_of)

    assert_as_local_and_up_to_date(wf, smoke, cluster)


@slurm
def test_scancel_is_reported_and_rerun_incomplete_finishes_the_same(slurm_run, smoke, cluster):
    """Table I with the forward QD upper baseline to do again (its run file and the table
    removed from the finished Slurm run): its job is cancelled with scancel while it runs,
    and Snakemake reports the failure (with --retries 0; the profile would retry it once).
    Then the same command with `--rerun-incomplete` finishes the run, and every result is
    as in the local run."""
    wf, _ = slurm_run
    rule, run_h5, log = CANCELLED[0], wf / CANCELLED[1], wf / CANCELLED[2]
    for f in (run_h5, log, wf / TARGET):
        f.unlink(missing_ok=True)
    env = _env(cluster)
    run = subprocess.Popen(
        [sys.executable, "-m", "snakemake", TARGET, "--configfile", SMOKE, "--workflow-profile", SMALL,
         "--retries", "0"],
        cwd=wf, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        job, deadline = None, time.monotonic() + 600
        while time.monotonic() < deadline and run.poll() is None:
            running = subprocess.run(["squeue", "-h", "-t", "RUNNING", "-o", "%i"], env=env,
                                     capture_output=True, text=True).stdout.split()
            # the job's log has its first line once the simulator workers are up
            if running and log.exists() and log.read_text().strip():
                job = running[0]
                break
            time.sleep(0.5)
        assert job, f"the job never started:\n{log.read_text() if log.exists() else ''}"
        subprocess.run(["scancel", job], env=env, check=True)
        out, _ = run.communicate(timeout=TIMEOUT)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode != 0, out
    assert not run_h5.exists(), "the job finished before it was cancelled"
    assert re.search(rf"SLURM-job '{job}' failed, SLURM status is: 'CANCELLED'", out), out
    assert f"Error in rule {rule}:" in out, out

    done = snakemake(wf, TARGET, "--configfile", SMOKE, "--workflow-profile", SMALL, "--rerun-incomplete",
                     extra_env=cluster, timeout=TIMEOUT)
    assert list(submissions(done.stdout).values()) == [rule], done.stdout
    assert_as_local_and_up_to_date(wf, smoke, cluster)


# --------------------------------------------------------------------------------------
# the profiles, without a cluster
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("profile", [PAPER_PROFILE, SMALL])
def test_profiles_are_read_by_every_snakemake_9(profile):
    """`config.yaml` (every 9.x); `profile.yaml` is read only from 9.19 on. No placeholder
    account/partition, no default-resources block for `--default-resources` to drop, and
    status from squeue (works without slurmdbd)."""
    files = sorted(p.name for p in (REPO / profile).iterdir())
    assert files == ["config.yaml"]
    data = yaml.safe_load((REPO / profile / "config.yaml").read_text())
    assert "default-resources" not in data
    assert not re.search(r"<[a-z_]+>", (REPO / profile / "config.yaml").read_text())  # no <account>
    assert data["slurm-status-command"] == "squeue"
    assert data["executor"] == "slurm"
    for rule, res in data["set-resources"].items():
        assert "runtime" in res, rule
    pyproject = (REPO / "pyproject.toml").read_text()
    assert re.search(r'"snakemake>=9(\.\d+)*,<10"', pyproject)


def test_paper_profile_threads_cap_and_account_partition_options(tmp_path):
    """What docs/cluster.md tells a user to add: --max-threads for smaller nodes and
    --default-resources for account/partition (which keeps every rule's memory and runtime)."""
    wf = copy_workflow(tmp_path / "wf")
    out = snakemake(
        # (targets before --default-resources, which takes every word after it)
        wf, "results/table1.csv", "-n", "-p", "--configfile", PAPER, "--workflow-profile", PAPER_PROFILE,
        "--cores", "64", "--max-threads", "8",
        "--default-resources", "slurm_account=acct1", "slurm_partition=part1",
    ).stdout
    assert re.search(r"daqd discover --task omni --algo daqd .* --workers 8 ", out)
    assert "--workers 32" not in out
    jobs = out.split("rule discover_model:")[1].split("\n\n")[0]
    assert "slurm_account=acct1" in jobs and "slurm_partition=part1" in jobs
    assert "mem_mb=32000" in jobs and "runtime=1440" in jobs
