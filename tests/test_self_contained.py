"""The repository stands alone: no code, configuration, test, benchmark or page points at material the repository
does not contain (the development digests and their section or error numbers, line numbers of a transcription of
the thesis, tracker issue numbers, acceptance-test IDs, paths outside the tree). Code cites the sources' equation
numbers and docs/theory/*.md instead. Pure file reading: fast, no network. Pages get the link checks of
tests/test_docs.py besides."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DIRS = ("sim", "server", "web", "docs", "tests", "bench", "config")
FILES = ("README.md", "Makefile", "pyproject.toml", "Dockerfile")
TEXT = {".py", ".js", ".html", ".css", ".md", ".toml", ".json", ".txt", ".cfg", ".ini", ".sh", ".yml", ".yaml"}
SKIP = {"node_modules", "__pycache__", ".pytest_cache"}

# Files exempt from the check (none today); each entry needs a reason beside it.
ALLOWED: set[str] = set()

# Written with character classes so this file does not contain the strings it forbids.
# Outside material anywhere: digest folders, tracker issues, acceptance-test IDs, lines of a transcription.
OUTSIDE = re.compile(r"shared[/]|spec[/]|[Ii]ssues? #?[0-9]|AT-[0-9]|(?<![\w.])L[0-9]{3,4}\b")
# Digest file names in code (pages are checked, link-aware, by tests/test_docs.py). Three of them are also pages of
# docs/theory/; a mention of those is fine only as a path under theory/.
DIGESTS = re.compile(r"(?<![\w/-])(vessel-environment|console|anchors|stack|style|fossen-unified-model"
                     r"|allocation|controller|observer)[.]md\b")


def files():
    out = [ROOT / f for f in FILES if (ROOT / f).is_file()]
    for d in DIRS:
        out += [p for p in (ROOT / d).rglob("*") if p.is_file() and p.suffix in TEXT
                and not SKIP & set(p.relative_to(ROOT).parts)]
    return sorted(out)


def rel(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


def hits(path: Path) -> list[str]:
    is_page = path.suffix == ".md"
    out = []
    for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        if OUTSIDE.search(line) or (not is_page and DIGESTS.search(line)):
            out.append(f"{rel(path)}:{i}: {line.strip()}")
    return out


CHECKED = [p for p in files() if rel(p) not in ALLOWED and p != Path(__file__).resolve()]


def test_the_tree_is_scanned():
    names = {rel(p) for p in CHECKED}
    assert {"README.md", "sim/plant/vessel.py", "server/app.py", "web/js/ab.js", "config/allocation.toml",
            "bench/step.py", "docs/theory/allocation.md", "tests/test_docs.py"} <= names
    assert not any("node_modules" in n for n in names)


@pytest.mark.parametrize("path", CHECKED, ids=rel)
def test_no_references_to_outside_material(path):
    found = hits(path)
    assert not found, "\n".join(found)


def test_allow_list_names_existing_files():
    missing = [f for f in sorted(ALLOWED) if not (ROOT / f).is_file()]
    assert not missing, f"remove from ALLOWED: {missing}"


def test_patterns_catch_what_they_should():
    bad = ["see " + "shared" + "/spec", "(" + "issue" + " 7)", "(" + "issues" + " 3/4)", "AT" + "-7 checks",
           "(L" + "2835)", "allocation" + ".md §5.4", "console" + ".md §3", "vessel-environment" + ".md §6"]
    good = ["docs/theory/allocation.md §7", "Lindegaard (2003) eq. (3.29)", "L2-induced gain", "Table E.1",
            "web/css/console.css"]
    assert all(OUTSIDE.search(s) or DIGESTS.search(s) for s in bad)
    assert not any(OUTSIDE.search(s) or DIGESTS.search(s) for s in good)
