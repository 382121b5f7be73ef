"""A griffe extension: module attributes documented by ``#:`` comments get them as docstrings.

hsr documents its constants the Sphinx way, with ``#:`` lines right above the assignment
(``names.py``, ``rl/config.py``, ...). griffe reads only a string literal after an assignment,
so without this the documentation site (mkdocs.yml) and the docstring test
(tests/test_docs_site.py) would see those constants as undocumented.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import griffe


def comment_docstring(lines: list[str], lineno: int) -> str | None:
    """The text of the ``#:`` lines right above line ``lineno`` (1-based), or None."""
    found = []
    i = lineno - 2
    while i >= 0 and lines[i].lstrip().startswith("#:"):
        found.append(lines[i].lstrip()[2:].strip())
        i -= 1
    return " ".join(reversed(found)) or None


class CommentDocstrings(griffe.Extension):
    """Sets an attribute's docstring from its ``#:`` comment where it has no docstring."""

    def on_attribute_instance(
        self, *, node: ast.AST | griffe.ObjectNode, attr: griffe.Attribute, agent: Any, **kwargs: Any
    ) -> None:
        if attr.docstring is not None or attr.lineno is None or not isinstance(node, ast.AST):
            return
        path = attr.filepath
        lines = attr.lines_collection[path] if isinstance(path, Path) and path in attr.lines_collection else None
        text = comment_docstring(list(lines), attr.lineno) if lines else None
        if text:
            attr.docstring = griffe.Docstring(text, parent=attr)
