"""Every relative link of the docs resolves: README.md, CHANGELOG.md, docs/*.md and docs/history/*.md.

The docs are split into a current top doc and its history file (docs/history/); a section moved from one to the
other leaves links behind, and a link that points nowhere is a fact lost. A link [text](path#anchor) is checked
the way GitHub renders it: the path relative to the file that holds it, the anchor against the target's headings
(GitHub's slug: lower case, punctuation but '-' and '_' dropped, each space a '-'). Fenced code and inline code
are not links. External links (http:, https:, mailto:) are not fetched."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"(?<!\!)\[[^\]\n]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^\s*(```|~~~)")


def doc_files() -> list[Path]:
    files = [ROOT / "README.md", ROOT / "CHANGELOG.md"]
    files += sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "docs" / "history").glob("*.md"))
    return [f for f in files if f.is_file()]


def prose_lines(text: str, keep_code: bool = False):
    """(line number, line) of the lines outside fenced code blocks, inline code removed unless keep_code."""
    fenced = False
    for n, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield n, line if keep_code else re.sub(r"`[^`]*`", "", line)


def slug(heading: str) -> str:
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)                 # GitHub keeps letters, digits, '_', '-' and spaces
    return s.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for _, line in prose_lines(path.read_text(encoding="utf-8"), keep_code=True):
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        base = slug(m.group(1))
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.add(base if k == 0 else f"{base}-{k}")
    return out


def links(path: Path):
    for n, line in prose_lines(path.read_text(encoding="utf-8")):
        for m in LINK.finditer(line):
            yield n, m.group(1)


def broken(path: Path, root: Path = ROOT) -> list[str]:
    bad = []
    for n, target in links(path):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):      # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = path if not file_part else (path.parent / file_part).resolve()
        if not dest.exists():
            bad.append(f"{path.relative_to(root)}:{n}: {target} -> no such file")
        elif anchor and dest.is_file() and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{path.relative_to(root)}:{n}: {target} -> no heading #{anchor}")
    return bad


@pytest.mark.parametrize("path", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path):
    assert broken(path) == []


def test_the_checker_finds_a_missing_file_and_a_missing_heading(tmp_path):
    (tmp_path / "a.md").write_text("# Top\n\n## Two words, here\n\n[ok](b.md#the-b) [self](#two-words-here)\n"
                                   "[gone](c.md) [no](b.md#nope) `[code](x.md)`\n```\n[fenced](y.md)\n```\n"
                                   "[web](https://example.org/z.md)\n", encoding="utf-8")
    (tmp_path / "b.md").write_text("# The B\n", encoding="utf-8")
    assert broken(tmp_path / "a.md", tmp_path) == ["a.md:6: c.md -> no such file", "a.md:6: b.md#nope -> no heading #nope"]


def test_the_slug_is_githubs():
    assert slug("RotorPy vehicle (`--physics rotorpy`, sim_vehicle/physics_rotorpy.py)") == \
        "rotorpy-vehicle---physics-rotorpy-sim_vehiclephysics_rotorpypy"
    assert slug("11. Measured") == "11-measured"
