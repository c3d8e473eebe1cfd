"""The repository is self-contained (issue 19): no pointer to a design file outside it, and every
in-repo citation ``docs/<file>.md#<anchor>`` names an existing file and heading."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SUFFIXES = (".py", ".md", ".toml")
EXEMPT = {"BENCHMARKS.md"}  # measured-performance log, edited separately
# Built from parts so this file does not match itself.
FORBIDDEN = ("shared/" + "DESIGN", "DESIGN" + ".md")
CITATION = re.compile(r"docs/([A-Za-z0-9_\-/]+\.md)(?:#([A-Za-z0-9_\-]+))?")
DOC_LINK = re.compile(r"\]\(([A-Za-z0-9_\-]+\.md)?#([A-Za-z0-9_\-]+)\)")  # relative links inside docs/*.md
HEADING = re.compile(r"^ {0,3}#{1,6}[ \t]+(.*?)(?:[ \t]+#+)?[ \t]*$")
FENCE = re.compile(r"^ {0,3}(```|~~~)")


def _repo_files() -> list[Path]:
    """Tracked files plus untracked ones git does not ignore (new files count before their commit)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:  # not a checkout
        pytest.skip(f"git ls-files unavailable: {exc}")
    files = sorted({ROOT / line for line in out.splitlines() if line.endswith(SUFFIXES)})
    return [f for f in files if f.is_file()]  # a tracked file deleted in the work tree is gone


def slugify(heading: str) -> str:
    """GitHub's heading anchor: lower-case, punctuation dropped (letters, digits, '_', '-' and spaces
    kept), each space -> '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(md: Path) -> set[str]:
    """Anchors of every ATX heading outside fenced code; repeated slugs get GitHub's -1, -2 … suffixes."""
    seen: dict[str, int] = {}
    found: set[str] = set()
    in_fence = False
    for line in md.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        m = None if in_fence else HEADING.match(line)
        if m:
            slug = slugify(m.group(1))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            found.add(slug if n == 0 else f"{slug}-{n}")
    return found


def test_slugify_github_rules():
    assert slugify("Contact-aware refinement") == "contact-aware-refinement"
    assert slugify("Mapping and IK baseline") == "mapping-and-ik-baseline"
    assert slugify("Object-frame transform (R^T, not R)!") == "object-frame-transform-rt-not-r"
    assert slugify("`E_pen` weights") == "e_pen-weights"


def test_no_reference_to_an_outside_design_file():
    offenders = []
    for f in _repo_files():
        rel = f.relative_to(ROOT).as_posix()
        if rel in EXEMPT:
            continue
        for i, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if any(s in line for s in FORBIDDEN):
                offenders.append(f"{rel}:{i}: {line.strip()}")
    assert not offenders, "references to a design file outside the repository:\n" + "\n".join(offenders)


def test_docs_citations_resolve():
    files = _repo_files()
    cache: dict[Path, set[str]] = {}
    broken, cited = [], 0
    for f in files:
        rel = f.relative_to(ROOT).as_posix()
        text = f.read_text(encoding="utf-8", errors="replace")
        for i, line in enumerate(text.splitlines(), 1):
            refs = [(ROOT / "docs" / m.group(1), m.group(2)) for m in CITATION.finditer(line)]
            if rel.startswith("docs/") and rel.endswith(".md"):
                refs += [
                    ((f.parent / m.group(1)) if m.group(1) else f, m.group(2))
                    for m in DOC_LINK.finditer(line)
                ]
            for target, anchor in refs:
                cited += 1
                where = f"{rel}:{i}: {target.relative_to(ROOT).as_posix()}" + (f"#{anchor}" if anchor else "")
                if not target.is_file():
                    broken.append(f"{where} (no such file)")
                    continue
                if anchor is None:
                    continue
                if target not in cache:
                    cache[target] = anchors(target)
                if anchor not in cache[target]:
                    broken.append(f"{where} (no such heading)")
    assert cited > 0, "no docs/ citations found: did the scan break?"
    assert not broken, "citations that do not resolve:\n" + "\n".join(broken)
