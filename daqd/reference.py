"""Reference results: a finished run's tables and figures, copied beside the facts that
made them, so that they can be committed (``results/reference/``) and compared with.

Only the small, readable artefacts are copied (CSV, Markdown, PNG); HDF5 files stay
out of the repository. The provenance file names the commit, whether the working tree
had uncommitted changes, the configuration files (copied too), the machine, and the
time every Snakemake job took (from its ``benchmark:`` file), so that each number in the
reference can be traced to the code and settings that made it.
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import subprocess
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from daqd import atomic
from daqd.errors import InputError

#: what a reference holds, relative to the results folder (the model check's per-run CSVs
#: are the model-check figure's data)
PATTERNS = ("*.csv", "*.md", "figures/*.png", "model_check/*/*.csv")
PROVENANCE = "PROVENANCE.md"
JOB_TIMES = "job_times.csv"


def artefacts(results: Path, out: Path) -> list[Path]:
    """The results folder's tables and figures (relative paths, sorted), never a file
    under ``out`` itself."""
    results, out = Path(results), Path(out).resolve()
    found = set()
    for pattern in PATTERNS:
        for path in results.glob(pattern):
            if path.is_file() and out not in path.resolve().parents:
                found.add(path.relative_to(results))
    return sorted(found)


def _git(repo: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return done.stdout.rstrip("\n")


#: what a run is made of: a change here between the run's commit and HEAD is named
PIPELINE_PATHS = ("daqd", "workflow", "Snakefile", "config.yaml", "pyproject.toml")


def commit(repo: Path, rev: str = "HEAD") -> dict:
    """The run's commit (``rev``, default HEAD) and subject, the paths with uncommitted
    changes (the results folder aside: it is what is being copied), and the pipeline files
    that changed between ``rev`` and HEAD (a reference written after later commits)."""
    head = _git(repo, "rev-parse", "--verify", f"{rev}^{{commit}}")
    if head is None:
        if rev != "HEAD" and _git(repo, "rev-parse", "HEAD") is not None:
            raise InputError(f"--commit {rev}: not a commit of {repo}")
        return {"commit": None, "subject": None, "dirty": [], "changed_since": []}
    status = _git(repo, "status", "--porcelain", "--untracked-files=no") or ""
    dirty = [line[3:] for line in status.splitlines() if not line[3:].startswith("results/")]
    changed = (_git(repo, "diff", "--name-only", head, "HEAD", "--", *PIPELINE_PATHS) or "").splitlines()
    return {"commit": head, "subject": _git(repo, "log", "-1", "--format=%s", head), "dirty": dirty,
            "changed_since": changed}


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpus": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "system": platform.platform()}


def job_times(benchmarks: Path) -> pd.DataFrame:
    """One row per Snakemake job that wrote a ``benchmark:`` file: its path (which names
    rule, task and seed) and seconds; empty when there are none."""
    rows = []
    for path in sorted(Path(benchmarks).rglob("*.tsv")):
        table = pd.read_csv(path, sep="\t")
        if "s" not in table.columns or table.empty:
            raise InputError(f"{path}: not a Snakemake benchmark file (no 's' column)")
        rows.append({"job": path.relative_to(benchmarks).with_suffix("").as_posix(), "seconds": float(table["s"].iloc[-1])})
    return pd.DataFrame(rows, columns=["job", "seconds"])


def write_reference(results, out, configs=(), benchmarks=None, repo=".", command: str | None = None,
                    wall_time_s: float | None = None, rev: str = "HEAD", documents=()) -> list[Path]:
    """Copy ``results``' tables and figures into ``out`` (emptied first: a reference is
    one run's, never a mixture), with ``configs`` and the provenance; then refill the
    marked blocks of every file of ``documents`` (``quote_tables``). Returns the files
    written, relative to ``out``."""
    results, out, repo = Path(results), Path(out), Path(repo)
    if out.resolve() in (results.resolve(), *results.resolve().parents):
        raise InputError(f"--out {out} would hold the results folder {results}: give a folder inside it or elsewhere")
    files = artefacts(results, out)
    if not files:
        raise InputError(f"{results} holds no tables or figures ({', '.join(PATTERNS)}): run the pipeline first")
    configs = [Path(c) for c in configs]
    for c in configs:
        if not c.is_file():
            raise InputError(f"config file {c} does not exist")
    if out.exists() and any(out.iterdir()) and not (out / PROVENANCE).is_file():
        raise InputError(f"{out} is not empty and holds no {PROVENANCE}: not a reference folder, left as it is")
    held = {f.as_posix() for f in files} | {PROVENANCE}
    for document in documents:
        read_quoting(document, held.__contains__, results)
    times = job_times(benchmarks) if benchmarks is not None and Path(benchmarks).is_dir() else None
    code = commit(repo, rev)
    # everything is read and checked before the old reference is removed
    if out.exists():
        shutil.rmtree(out)
    written = []
    for rel in files:
        atomic.copy_file(results / rel, out / rel)
        written.append(rel)
    for c in configs:
        target = Path("config") / c.name
        atomic.copy_file(c, out / target)
        written.append(target)
    if times is not None:
        atomic.write_csv(times, out / JOB_TIMES, index=False)
        written.append(Path(JOB_TIMES))
    facts = {**code, "machine": machine(), "command": command, "wall_time_s": wall_time_s,
             "written": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}
    atomic.write_text(out / PROVENANCE, provenance_text(facts, written, times, configs))
    for document in documents:
        quote_tables(document, out)
    return sorted([*written, Path(PROVENANCE)])


def provenance_text(facts: dict, files, times: pd.DataFrame | None, configs) -> str:
    m = facts["machine"]
    lines = [
        "# Reference results: provenance",
        "",
        "Written by `daqd reference`; the files beside this one are copies of a pipeline run's",
        "tables and figures. Rerunning the command below at the commit below reproduces them",
        "(byte for byte on the same kind of machine: docs/results.md, \"Speed\").",
        "",
        f"- commit of the run: `{facts['commit']}`" + (f" ({facts['subject']})" if facts["subject"] else ""),
        "- pipeline files changed since, up to the commit holding this reference: "
        + (", ".join(f"`{d}`" for d in facts["changed_since"]) if facts["changed_since"] else "none"),
        "- uncommitted changes: " + (", ".join(f"`{d}`" for d in facts["dirty"]) if facts["dirty"] else "none"),
        f"- command: `{facts['command']}`" if facts["command"] else "- command: not recorded",
        "- configuration: " + (", ".join(f"`config/{Path(c).name}`" for c in configs) if configs else "not recorded"),
        f"- machine: {m['cpus']} CPUs ({m['cpu']}), Python {m['python']}, {m['system']}",
        f"- written: {facts['written']}",
    ]
    if facts["wall_time_s"] is not None:
        lines.append(f"- wall time of the command: {_duration(facts['wall_time_s'])}")
    if times is not None and len(times):
        lines += ["", f"Job times (`{JOB_TIMES}`, from Snakemake's benchmark files): {len(times)} jobs, "
                  f"{_duration(times['seconds'].sum())} summed.", ""]
        groups = times.assign(group=times["job"].str.replace(r"[_/]?seed\d+$", "", regex=True))
        summary = groups.groupby("group")["seconds"].agg(["count", "min", "max"])
        lines += ["| jobs | count | min | max |", "|---|---|---|---|"]
        lines += [f"| `{g}` | {int(r['count'])} | {_duration(r['min'])} | {_duration(r['max'])} |"
                  for g, r in summary.iterrows()]
    lines += ["", "Files:", ""] + [f"- `{Path(f).as_posix()}`" for f in files]
    return "\n".join(lines) + "\n"


# --- the documents' copies of the reference ----------------------------------------

#: where copies of the reference may live, relative to the repository: the front door
#: shows the headline table, docs/results.md the rest
DOCUMENTS = ("README.md", "docs/*.md")

#: a block that holds a copy of part of a reference file NAME.md: ``table`` its table
#: lines, ``note`` the text under its table (the facts the generator states in words)
BLOCK = re.compile(r"(?P<open>^<!-- reference (?P<kind>table|note): (?P<name>[\w./-]+\.md) -->\n)(?P<body>.*?)"
                   r"(?P<close>^<!-- end reference (?P=kind) -->$)", re.S | re.M)
OPENER = re.compile(r"^<!-- reference (?P<kind>table|note):", re.M)


def quoted_tables(text: str) -> list[str]:
    """The reference files a document quotes (the names in its marked blocks, table and
    note alike, in order); a marker without its end is an error."""
    blocks = list(BLOCK.finditer(text))
    for kind in ("table", "note"):
        if sum(m.group("kind") == kind for m in blocks) != sum(m.group("kind") == kind for m in OPENER.finditer(text)):
            raise InputError(f"a '<!-- reference {kind}: NAME.md -->' marker has no '<!-- end reference {kind} -->' after it")
    return [m.group("name") for m in blocks]


def table_lines(markdown: str) -> str:
    """The Markdown table of a generated file, without the note under it."""
    return "".join(line + "\n" for line in markdown.splitlines() if line.startswith("|"))


def note_lines(markdown: str) -> str:
    """The text under a generated file's last table (its lines, blank ones at either end
    dropped): the numbers a generator states in words rather than in a table."""
    lines = markdown.splitlines()
    last = max((i for i, line in enumerate(lines) if line.startswith("|")), default=-1)
    below = lines[last + 1:]
    while below and not below[0].strip():
        below.pop(0)
    while below and not below[-1].strip():
        below.pop()
    return "".join(line + "\n" for line in below)


QUOTE = {"table": table_lines, "note": note_lines}


def documents(repo=".") -> list[Path]:
    """The repository's documents (``DOCUMENTS``) that hold a marked block, sorted: what
    ``daqd reference --docs`` refills when no file is named."""
    repo = Path(repo)
    found = {p for pattern in DOCUMENTS for p in repo.glob(pattern) if p.is_file()}
    return sorted(p for p in found if OPENER.search(p.read_text(encoding="utf-8")))


def read_quoting(document, holds, where) -> tuple[str, list[str]]:
    """``document``'s text and the files it quotes, once each passes ``holds(name)``
    (else an error naming the files and ``where`` they were looked for)."""
    text = Path(document).read_text(encoding="utf-8")
    names = quoted_tables(text)
    missing = [n for n in dict.fromkeys(names) if not holds(n)]
    if missing:
        raise InputError(f"{document} quotes {', '.join(missing)}, which {where} does not hold")
    return text, names


def quote_tables(document, reference) -> list[str]:
    """Replace every marked block of ``document`` with its part of the reference file it
    names; the document is rewritten only if every named file exists, and atomically.
    Returns the names filled."""
    document, reference = Path(document), Path(reference)
    text, names = read_quoting(document, lambda name: (reference / name).is_file(), reference)
    filled = BLOCK.sub(lambda m: m.group("open") + QUOTE[m.group("kind")]((reference / m.group("name")).read_text(encoding="utf-8"))
                       + m.group("close"), text)
    atomic.write_text(document, filled)
    return names


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"
