"""The repository stands alone: no file points outside it, and every
``docs/<file>.md §N`` citation resolves to a heading of that docs file."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
THIS = Path(__file__).resolve()

# paths that only exist outside a user's clone
FORBIDDEN = {
    # spelt in parts so that this file does not itself name what it forbids
    "../" + "shared": re.compile(re.escape("../" + "shared")),
    "/work/" + "shared": re.compile(re.escape("/work/" + "shared")),
    "DESIGN" + ".md": re.compile(re.escape("DESIGN" + ".md")),
    # a session's instructions, which the repository does not hold
    "the " + "brief": re.compile(r"\bthe " + "brief" + r"\b", re.I),
    # a bare reference/ path (not the tail of a longer path such as a/reference/)
    "reference/": re.compile(r"(?<![\w./-])reference/"),
}

# docs/<file>.md, optionally followed by section numbers: "§2", "§1.4, §7", "§6–§8", "§1 and §3"
CITATION = re.compile(
    r"docs/(?P<file>[\w.-]+?\.md)(?P<sections>(?:\s*(?:,|;|–|-|and|&)?\s*§\s*\d+(?:\.\d+)*)*)"
)
SECTION = re.compile(r"§\s*(\d+(?:\.\d+)*)")


def repo_files() -> list[Path]:
    """Tracked files plus untracked ones that are not ignored."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=ROOT, check=True, capture_output=True, text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:  # not a git checkout
        pytest.skip(f"git ls-files unavailable: {exc}")
    files = []
    for name in sorted(set(filter(None, out.split("\0")))):
        path = ROOT / name
        if path.is_file() and path.resolve() != THIS:
            files.append(path)
    return files


def text_of(path: Path) -> str | None:
    """The file's text, or None for binary files."""
    data = path.read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def texts() -> dict[Path, str]:
    return {p: t for p in repo_files() if (t := text_of(p)) is not None}


def headings(doc: Path) -> list[str]:
    return [line for line in doc.read_text(encoding="utf-8").splitlines() if re.match(r"#{1,6}\s", line)]


def has_section(doc: Path, number: str) -> bool:
    """A heading that starts with the section number: '## 6. …', '### 6.2 …', '## §6 …'."""
    pattern = re.compile(r"#{1,6}\s+§?\s*" + re.escape(number) + r"(?:\.(?!\d)|\s|$)")
    return any(pattern.match(h) for h in headings(doc))


def citations(text: str):
    """(docs file name, [section numbers]) for every docs citation in a text."""
    for m in CITATION.finditer(text):
        yield m.group("file"), SECTION.findall(m.group("sections"))


def test_no_file_points_outside_the_repository():
    bad = []
    for path, text in texts().items():
        for lineno, line in enumerate(text.splitlines(), 1):
            for label, pattern in FORBIDDEN.items():
                if pattern.search(line):
                    bad.append(f"{path.relative_to(ROOT)}:{lineno}: mentions {label!r}: {line.strip()[:120]}")
    assert not bad, "files cite paths a clone does not have:\n" + "\n".join(bad)


def test_docs_citations_resolve():
    bad = []
    n = 0
    for path, text in texts().items():
        for lineno, line in enumerate(text.splitlines(), 1):
            for name, sections in citations(line):
                n += 1
                doc = DOCS / name
                where = f"{path.relative_to(ROOT)}:{lineno}"
                if not doc.is_file():
                    bad.append(f"{where}: docs/{name} does not exist")
                    continue
                for number in sections:
                    if not has_section(doc, number):
                        bad.append(f"{where}: docs/{name} has no heading for §{number}")
    assert not bad, "broken docs citations:\n" + "\n".join(bad)
    assert n > 0, "found no docs/ citations at all: is the pattern right?"


LINK = re.compile(r"\]\((?P<target>[^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading line."""
    text = re.sub(r"^#{1,6}\s+", "", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def test_docs_links_resolve():
    """Relative links in docs/*.md point to existing files and, with #anchor, to a heading."""
    bad = []
    for doc in sorted(DOCS.glob("*.md")):
        for lineno, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
            for m in LINK.finditer(line):
                target = m.group("target")
                if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
                    continue
                name, _, anchor = target.partition("#")
                path = (doc.parent / name).resolve() if name else doc
                where = f"docs/{doc.name}:{lineno}"
                if not path.exists():
                    bad.append(f"{where}: {target}: no such file")
                elif anchor and anchor not in {slug(h) for h in headings(path)}:
                    bad.append(f"{where}: {target}: no heading with that anchor")
    assert not bad, "broken links in docs/:\n" + "\n".join(bad)


def test_citation_pattern():
    found = list(citations("see docs/rte.md §1.4, §7 and docs/authors-code.md §6–§8; docs/README.md"))
    assert found == [("rte.md", ["1.4", "7"]), ("authors-code.md", ["6", "8"]), ("README.md", [])]
    assert FORBIDDEN["reference/"].search("`reference/rte.md`")
    assert not FORBIDDEN["reference/"].search("a/reference/b and the reference code")
    assert slug("## 4. The unstructured archive (`unstructured_container.py`)") == (
        "4-the-unstructured-archive-unstructured_containerpy"
    )


# --- repository paths named in the documents ------------------------------------------

WORKFLOW_FILES = ("Snakefile", *(f"workflow/rules/{p.name}" for p in sorted((ROOT / "workflow" / "rules").glob("*.smk"))))
# `snakemake --report FILE` writes the report: no rule names it
UNRULED_OUTPUTS = {"results/report.html"}
INLINE = re.compile(r"`([^`\n]+)`")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
BRACES = re.compile(r"\{([^{}]*,[^{}]*)\}")


def documents() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md")), *sorted((ROOT / "notes").glob("*.md"))]


def top_level() -> set[str]:
    """The repository's tracked top-level entries: a path is the repository's when it starts
    with one of them (`daqd/h5.py`, `config.yaml`), and someone else's otherwise (the authors'
    `src/map_elites/...`, sferes2's `qd/container/archive.hpp`, `/etc/slurm/slurm.conf`)."""
    return {p.relative_to(ROOT).parts[0] for p in repo_files()} | {THIS.relative_to(ROOT).parts[0]}


def expand(token: str) -> list[str]:
    """`a/{b,c}.py` → `a/b.py`, `a/c.py` (Snakemake-style wildcards such as `{S}` stay)."""
    m = BRACES.search(token)
    if not m:
        return [token]
    return [p for alt in m.group(1).split(",") for p in expand(token[:m.start()] + alt + token[m.end():])]


def output_patterns() -> list[re.Pattern]:
    """Every `results/...` path the workflow's rules write, its wildcards as one path part each."""
    found = set(UNRULED_OUTPUTS)
    for name in WORKFLOW_FILES:
        found |= set(re.findall(r"\"(results/[^\"]+)\"", (ROOT / name).read_text(encoding="utf-8")))
    return [re.compile(re.sub(r"\\\{[^}]*\\\}", "[^/]+", re.escape(p))) for p in sorted(found)]


def path_problem(path: str, patterns) -> str | None:
    """Why a documented repository path is wrong, or None. Tracked paths must exist (globs
    must match); `results/` outside `results/reference/` is not committed, so those paths must
    be ones a rule writes (or a folder that holds such a path)."""
    if path.startswith("results/") and not path.startswith("results/reference/") and path != "results/":
        sample = re.sub(r"\{[^}]*\}", "X", path)
        glob = re.compile(re.escape(sample).replace(r"\*", "[^/]*"))
        for p in patterns:
            written = re.sub(r"\[\^/\]\+", "X", p.pattern).replace("\\", "")
            if p.fullmatch(sample) or glob.fullmatch(written) or (sample.endswith("/") and written.startswith(sample)):
                return None
        return "no rule of the workflow writes it"
    if re.search(r"\{[^}]*\}", path):  # a wildcard outside results/: one of the files must exist
        path = re.sub(r"\{[^}]*\}", "*", path)
    if any(c in path for c in "*?["):
        return None if any(ROOT.glob(path.rstrip("/"))) else "matches no file"
    return None if (ROOT / path).exists() else "does not exist"


def named_paths(text: str, tops: set[str]):
    """(line number, path) for every inline-code token of a Markdown text that names a
    repository path: it starts with a tracked top-level entry and either holds a `/` or is a
    top-level file. Fenced code blocks (commands, whose arguments are often files a run
    writes, with shell globs) are left out, as are abbreviated paths (`…`, `...`). The
    tails people write after a path are dropped: a pytest node id (`::test_x`), a snapshot
    count (`run.h5:50000`), a trailing colon or full stop."""
    text = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    for lineno, line in enumerate(text.splitlines(), 1):
        for m in INLINE.finditer(line):
            token = m.group(1).strip()
            if " " in token or "…" in token or "..." in token or "=" in token:
                continue
            token = token.split("::")[0]
            token = re.sub(r":(\d+|\[[^]]*\])$", "", token).rstrip(".,:;")
            first = token.split("/")[0]
            if first not in tops or ("/" not in token and not (ROOT / token).is_file()):
                continue
            for path in expand(token):
                yield lineno, path


def test_repository_paths_named_in_the_documents_exist():
    """Every repository path the README, docs/*.md and notes/*.md name in inline code exists.

    A path is recognised by its first part: one of the repository's tracked top-level entries
    (`daqd/`, `docs/`, `tests/`, `workflow/`, `results/`, `config.yaml`, ...), so that the
    authors' and RTE's paths, which the docs cite in plenty, are not taken for ours; `{a,b}`
    alternatives are expanded, globs must match a file. `results/` is the pipeline's output
    and only `results/reference/` is committed: any other `results/` path is checked against
    the paths the workflow's rules write (their wildcards matching any one path part), so a
    renamed output breaks the test and an unbuilt one does not. Relative Markdown links in
    the README and notes are checked too, anchors included (docs/ links: test_docs_links_resolve)."""
    tops, patterns = top_level(), output_patterns()
    bad, n = [], 0
    for doc in documents():
        text = doc.read_text(encoding="utf-8")
        where = doc.relative_to(ROOT)
        for lineno, path in named_paths(text, tops):
            n += 1
            if (why := path_problem(path, patterns)) is not None:
                bad.append(f"{where}:{lineno}: `{path}` {why}")
        if doc.parent != DOCS:
            for lineno, line in enumerate(text.splitlines(), 1):
                for m in LINK.finditer(line):
                    target = m.group("target")
                    if re.match(r"[a-z]+:", target):
                        continue
                    name, _, anchor = target.partition("#")
                    linked = doc.parent / name if name else doc
                    if not linked.exists():
                        bad.append(f"{where}:{lineno}: link {target} does not exist")
                    elif anchor and anchor not in {slug(h) for h in headings(linked)}:
                        bad.append(f"{where}:{lineno}: link {target}: no heading with that anchor")
    assert not bad, "documents name paths the repository does not have:\n" + "\n".join(bad)
    assert n > 100, f"found only {n} paths: is the pattern right?"


def test_path_recognition():
    tops = {"daqd", "results", "config.yaml", "tests"}
    text = ("`daqd/{h5,rng}.py` `tests/test_hexapod.py::test_x` `src/map_elites/mbqd.py` `run.h5` "
            "`results/discovery/omni/qd/seed0/run.h5:50000` `daqd/models/`.\n```\n`daqd/nothing.py`\n```\n"
            "`…/seed{S}/model.h5` `config.yaml` `daqd inspect x/y`")
    assert [p for _, p in named_paths(text, tops)] == [
        "daqd/h5.py", "daqd/rng.py", "tests/test_hexapod.py", "results/discovery/omni/qd/seed0/run.h5",
        "daqd/models/", "config.yaml"]
    patterns = output_patterns()
    assert path_problem("results/discovery/{omni,forward}/{algo}/seed{S}/run.h5".replace("{omni,forward}", "omni"), patterns) is None
    assert path_problem("results/figures/*.png", patterns) is None
    assert path_problem("results/model_check/", patterns) is None
    assert path_problem("results/tabel1.csv", patterns) == "no rule of the workflow writes it"
    assert path_problem("results/reference/table1.csv", patterns) is None
    assert path_problem("results/reference/nothing.csv", patterns) == "does not exist"
    assert path_problem("daqd/hexapod/**", patterns) is None
    assert path_problem("workflow/rules/*.smk", patterns) is None
    assert path_problem("daqd/nothing/", patterns) == "does not exist"


def test_the_package_map_names_every_module():
    """docs/architecture.md §3 lists each module of the package (it once omitted several), and
    each module it lists exists. A cell's bare names are in the folder of the name before
    them: `models/ensemble.py`, `training.py` is models/training.py."""
    text = (DOCS / "architecture.md").read_text(encoding="utf-8")
    section = text[text.index("## 3. Package map"):text.index("## 4.")]
    listed = set()
    for row in section.splitlines():
        if not row.startswith("| `"):
            continue
        folder = ""
        for token in INLINE.findall(row.split("|")[1]):
            for name in expand(token):
                if "/" in name:
                    folder = name.rsplit("/", 1)[0] + "/"
                    listed.add(name)
                else:
                    listed.add(folder + name)
    missing_files = sorted(p for p in listed if not (ROOT / "daqd" / p).exists())
    assert not missing_files, f"the package map lists modules that do not exist: {missing_files}"
    modules = {p.relative_to(ROOT / "daqd").as_posix() for p in (ROOT / "daqd").rglob("*.py") if p.name != "__init__.py"}
    covered = {m for m in modules if m in listed or any(m.startswith(d) for d in listed if d.endswith("/"))}
    assert modules == covered, f"modules the package map does not list: {sorted(modules - covered)}"


def test_the_docs_index_lists_every_document():
    index = (DOCS / "README.md").read_text(encoding="utf-8")
    linked = set(re.findall(r"\]\(([\w.-]+\.md)\)", index))
    missing = sorted(p.name for p in DOCS.glob("*.md") if p.name != "README.md" and p.name not in linked)
    assert not missing, f"docs/README.md does not list {missing}"
    notes = sorted(p.name for p in (ROOT / "notes").glob("*.md") if f"`{p.name}`" not in index)
    assert not notes, f"docs/README.md does not name the notes {notes}"
