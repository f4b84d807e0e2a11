"""Documentation stands alone: every relative Markdown link in README.md and docs/**/*.md resolves to a file
(or folder) of the repository, links to a heading name a heading that exists, and no page points at material
the repository does not contain. Pure file reading: fast, no network."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = sorted([ROOT / "README.md", *(p for p in (ROOT / "docs").rglob("*.md") if "node_modules" not in p.parts)])

FENCE = re.compile(r"^(```|~~~)")
CODE_SPAN = re.compile(r"`[^`]*`")
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$")
HTML_ANCHOR = re.compile(r"<a\s+(?:id|name)=\"([^\"]+)\"")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
# Outside material: the development digests and seeds, tracker issue numbers, acceptance-test IDs.
# Written with character classes so this file does not contain the strings it forbids.
OUTSIDE = re.compile(r"shared[/]|\.\./shared\b|spec[/]|[Ii]ssue [0-9]|AT-[0-9]")
# File names of those digests. Three of them are also pages of docs/theory/, so a mention of those counts as
# outside unless it is a link that resolves or a path under theory/.
DIGESTS = re.compile(r"(?<![\w/-])(vessel-environment|console|anchors|stack|style|fossen-unified-model)\.md\b")
THEORY_NAMES = re.compile(r"(?<![\w/-])(allocation|controller|observer)\.md\b")


def prose_lines(path: Path):
    """(line number, text) outside fenced code blocks, with code spans blanked."""
    fenced = False
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if FENCE.match(line.strip()):
            fenced = not fenced
            continue
        if not fenced:
            yield i, CODE_SPAN.sub("", line)


def slug(text: str) -> str:
    """GitHub's heading anchor: rendered text, lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)        # links -> their text
    text = re.sub(r"<[^>]+>", "", text).replace("`", "").replace("*", "")
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    fenced = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line.strip()):
            fenced = not fenced
            continue
        if fenced:
            continue
        out.update(HTML_ANCHOR.findall(line))
        m = HEADING.match(line)
        if m:
            s = slug(m.group(2))
            n = seen.get(s, 0)
            seen[s] = n + 1
            out.add(s if n == 0 else f"{s}-{n}")
    return out


def links(path: Path):
    for i, line in prose_lines(path):
        for target in INLINE_LINK.findall(line):
            yield i, target
        m = REF_DEF.match(line)
        if m:
            yield i, m.group(1)


def test_pages_exist():
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/architecture.md", "docs/experiments.md", "docs/theory/README.md",
            "docs/theory/errata.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    bad = []
    for i, target in links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):         # http:, https:, mailto: ...
            continue
        path_part, _, anchor = target.partition("#")
        dest = (page.parent / path_part).resolve() if path_part else page
        where = f"{page.relative_to(ROOT)}:{i}: {target}"
        if ROOT not in dest.parents and dest != ROOT:
            bad.append(f"{where} (outside the repository)")
        elif not dest.exists():
            bad.append(f"{where} (no such file)")
        elif anchor and dest.is_file() and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{where} (no heading or anchor '{anchor}' in {dest.relative_to(ROOT)})")
    assert not bad, "\n".join(bad)


def _without_resolving_links(page: Path, line: str) -> str:
    """The line with every inline link whose target exists removed (its text included)."""
    def drop(m):
        target = m.group(1).partition("#")[0]
        return "" if not target or (page.parent / target).exists() else m.group(0)
    return INLINE_LINK.sub(drop, line)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_references_to_outside_material(page):
    text = page.read_text(encoding="utf-8").splitlines()
    hits = [f"{page.relative_to(ROOT)}:{i}: {line.strip()}" for i, line in enumerate(text, 1)
            if OUTSIDE.search(line) or DIGESTS.search(line)]
    hits += [f"{page.relative_to(ROOT)}:{i}: {line.strip()}" for i, line in enumerate(text, 1)
             if THEORY_NAMES.search(_without_resolving_links(page, line))]
    assert not hits, "\n".join(hits)


def test_slug_follows_github():
    assert slug("2.2 Actuators (App. E.2, Tables E.2–E.3) [T]") == "22-actuators-app-e2-tables-e2e3-t"
    assert slug("The unified model of Fossen (2005)") == "the-unified-model-of-fossen-2005"
    assert slug("Observer and control") == "observer-and-control"
