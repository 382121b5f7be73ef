"""The documentation site's contract (mkdocs.yml, `make docs`): every public name of the
documented modules has a docstring the API reference can show, every chapter of docs/ is in
the site's navigation, and the ``#:`` comment extension reads what it claims to."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

griffe = pytest.importorskip("griffe", reason="the docs extra (make install) brings griffe")
import griffe_comments  # noqa: E402

#: The modules whose public names the site documents (docs/api/).
DOCUMENTED = ("hsr", "hsr.io", "hsr.sim", "hsr.rl", "hsr.stats")


def test_comment_docstring_reads_the_lines_right_above():
    lines = ["x = 1", "#: first", "#: second", "Y = 2", "", "#: lone", "", "Z = 3"]
    assert griffe_comments.comment_docstring(lines, 4) == "first second"
    assert griffe_comments.comment_docstring(lines, 8) is None  # a blank line breaks the comment
    assert griffe_comments.comment_docstring(lines, 1) is None


def _public_names(modname: str) -> list[str]:
    """The module's ``__all__`` at run time (the contract), or its public attributes."""
    mod = importlib.import_module(modname)
    return list(getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")])


def test_every_public_name_has_a_docstring_the_site_shows():
    pkg = griffe.load(
        "hsr",
        search_paths=[str(ROOT / "python")],
        extensions=griffe.load_extensions(griffe_comments.CommentDocstrings),
        allow_inspection=False,
        resolve_aliases=True,
        resolve_external=False,
    )
    undocumented = []
    for modname in DOCUMENTED:
        mod = pkg if modname == "hsr" else pkg[modname.removeprefix("hsr.")]
        assert mod.exports is not None, f"{modname} has no __all__"
        names = _public_names(modname)
        assert names, modname
        for name in names:
            obj = mod[name]
            target = obj.final_target if obj.is_alias else obj
            if target.docstring is None or not target.docstring.value.strip():
                undocumented.append(f"{modname}.{name}")
    assert not undocumented, f"no docstring: {undocumented}"


def test_every_chapter_is_in_the_navigation():
    yaml = pytest.importorskip("yaml")

    class Loader(yaml.SafeLoader):
        pass

    # mkdocs.yml may hold python tags (none today); any unknown tag reads as None
    Loader.add_multi_constructor("", lambda loader, suffix, node: None)
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=Loader)

    def pages(nav):
        for item in nav:
            for value in item.values() if isinstance(item, dict) else [item]:
                yield from pages(value) if isinstance(value, list) else [value]

    in_nav = set(pages(config["nav"]))
    chapters = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert chapters, "no chapters found"
    assert chapters <= in_nav, f"chapters missing from mkdocs.yml's nav: {sorted(chapters - in_nav)}"
    for page in in_nav:
        assert (ROOT / "docs" / page).is_file(), page


#: A comment or docstring that tells history: an issue number or a calendar date.
HISTORY = re.compile(r"\b[Ii]ssues? #?\d+\b|\b20\d\d-[01]\d-[0-3]\d\b")


def test_history_marks():
    assert HISTORY.search("the fix of issue 12") and HISTORY.search("before 2026-12-18")
    assert not HISTORY.search("issue_count = 12") and not HISTORY.search("version 2026.1")


def test_the_code_says_what_and_why_not_history():
    """Comments and docstrings in python/, cpp/ and tools/ cite no issue number and no date:
    history belongs in git, the method in docs/."""
    found = []
    for folder in ("python", "cpp", "tools"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix not in {".py", ".pyi", ".cpp", ".hpp", ".h", ".txt", ".cmake"} or not path.is_file():
                continue
            for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                if HISTORY.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, "\n".join(found)
