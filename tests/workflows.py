"""Helpers shared by the workflow tests (test_workflow.py) and the Slurm tests
(test_slurm.py): a temporary copy of the workflow and Snakemake run in it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from files import sha256

REPO = Path(__file__).resolve().parents[1]
SMOKE = "workflow/presets/smoke.yaml"
PAPER = "workflow/presets/paper.yaml"
BUDGET3000 = "workflow/presets/budget3000.yaml"


def env(extra: dict | None = None) -> dict:
    """This process's environment with this Python's bin/ first on PATH: the rules (and
    Slurm jobs, sbatch --export=ALL) call the `daqd` console script installed here."""
    out = dict(os.environ)
    out["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{out.get('PATH', '')}"
    out.update(extra or {})
    return out


def snakemake(workdir: Path, *args, extra_env=None, check=True, timeout=900) -> subprocess.CompletedProcess:
    """`python -m snakemake ARGS` in workdir; stdout and stderr together in .stdout."""
    proc = subprocess.run(
        [sys.executable, "-m", "snakemake", *map(str, args)],
        cwd=workdir, env=env(extra_env), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, timeout=timeout,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(map(str, args))} failed ({proc.returncode}):\n{proc.stdout}")
    return proc


def copy_workflow(dest: Path, with_package=False) -> Path:
    """Snakefile, config.yaml and workflow/ copied to dest (and daqd/ with with_package)."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(REPO / "Snakefile", dest / "Snakefile")
    shutil.copy2(REPO / "config.yaml", dest / "config.yaml")
    shutil.copytree(REPO / "workflow", dest / "workflow")
    if with_package:
        shutil.copytree(REPO / "daqd", dest / "daqd", ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def hashes(wf: Path) -> dict[str, str]:
    """sha256 of every file under wf/results, by path relative to wf."""
    return {str(p.relative_to(wf)): sha256(p) for p in sorted((wf / "results").rglob("*")) if p.is_file()}


class SmokeRun(type(Path())):
    """The workdir of a finished smoke run; ``hashes`` as :func:`hashes` right after it."""

    hashes: dict
