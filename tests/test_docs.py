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
