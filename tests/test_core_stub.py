"""python/hsr/_core.pyi against the compiled module hsr._core, both ways.

pybind11-stubgen is not available here, so the stub is written by hand; this test keeps it
honest. The reference is the module itself: its public names (``dir``), each class's own
members (``vars``) and each function's parameters as pybind11 prints them in the first line
of ``__doc__`` (names, and defaults where the stub gives a literal one).
"""

import ast
import os
import re

import pytest
from hsr import _core

STUB = os.path.join(os.path.dirname(__file__), os.pardir, "python", "hsr", "_core.pyi")

# Members pybind11 adds to every class or enum, which a stub need not repeat.
_PYBIND_EXTRA = {"__members__", "__entries"}


def _stub():
    with open(STUB, encoding="utf-8") as f:
        return ast.parse(f.read())


def _members(node):
    """Names a stub class declares: methods, annotated attributes and nested classes."""
    out = {}
    for item in node.body:
        if isinstance(item, (ast.FunctionDef, ast.ClassDef)):
            out[item.name] = item
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            out[item.target.id] = item
    return out


def _public(names):
    return {n for n in names if not n.startswith("_") or n in ("__init__", "__eq__", "__ne__", "__hash__", "__int__")}


def _split_top(s):
    """Split a parameter list at the commas outside brackets and quotes."""
    parts, depth, cur = [], 0, ""
    for ch in s:
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        parts.append(cur.strip())
    return parts


def _doc_params(func, name):
    """[(name, default or None)] from pybind11's signature line, self left out."""
    doc = (func.__doc__ or "").strip()
    m = re.match(rf"{re.escape(name)}\((.*)\) ->", doc.splitlines()[0] if doc else "")
    assert m, f"{name}: no pybind11 signature in its docstring: {doc[:80]!r}"
    out = []
    for p in _split_top(m.group(1)):
        pname = p.split(":", 1)[0].strip()
        default = p.split(" = ", 1)[1].strip() if " = " in p else None
        if pname != "self":
            out.append((pname, default))
    return out


def _stub_params(fn):
    a = fn.args
    args = [x.arg for x in a.args if x.arg != "self"]
    defaults = [None] * (len(args) - len(a.defaults)) + list(a.defaults)
    return list(zip(args, defaults))


def _check_signature(obj, fn, where):
    got = _doc_params(obj, fn.name)
    want = _stub_params(fn)
    assert [n for n, _ in got] == [n for n, _ in want], f"{where}: parameters differ: module {got}, stub"
    for (n, gd), (_, wd) in zip(got, want):
        assert (gd is None) == (wd is None), f"{where}: default of {n!r}: module {gd}, stub {wd}"
        if isinstance(wd, ast.Constant) and wd.value is not Ellipsis:
            assert float(gd) == float(wd.value), f"{where}: default of {n!r}: module {gd}, stub {wd.value}"


def test_every_public_name_is_in_the_stub_and_back():
    stub = _members(_stub())
    module = {n for n in dir(_core) if not n.startswith("_")}
    assert set(stub) - module == set(), "in the stub, not in the module"
    assert module - set(stub) == set(), "in the module, not in the stub"


def _classes():
    return [n for n, v in _members(_stub()).items() if isinstance(v, ast.ClassDef)]


@pytest.mark.parametrize("name", _classes())
def test_class_members_match(name):
    node = _members(_stub())[name]
    cls = getattr(_core, name)
    stub = _public(_members(node))
    own = _public(vars(cls)) - _PYBIND_EXTRA
    if "__init__" in own and not (vars(cls)["__init__"].__doc__ or "").startswith("__init__("):
        own.discard("__init__")  # pybind11's "no constructor defined" placeholder
    if "__members__" in vars(cls):  # a pybind11 enum: its values, name and value are its API
        own -= {"__init__", "__eq__", "__ne__", "__hash__", "__int__", "name", "value"}
        stub -= {"__init__", "__eq__", "__ne__", "__hash__", "__int__", "name", "value"}
        own |= set(cls.__members__)
    assert stub - own == set(), f"{name}: in the stub, not in the module"
    assert own - stub == set(), f"{name}: in the module, not in the stub"
    for member, item in _members(node).items():
        if isinstance(item, ast.ClassDef):
            inner = {m for m in _members(item)}
            assert inner == set(getattr(cls, member).__members__), f"{name}.{member}"
        elif isinstance(item, ast.FunctionDef) and member in vars(cls):
            obj = vars(cls)[member]
            if isinstance(obj, property) or any(
                isinstance(d, ast.Name) and d.id == "property" for d in item.decorator_list
            ):
                continue
            if "__members__" in vars(cls) or member.startswith("__") and member != "__init__":
                continue
            fn = getattr(cls, member)
            _check_signature(fn, item, f"{name}.{member}")


@pytest.mark.parametrize("name", [n for n, v in _members(_stub()).items() if isinstance(v, ast.FunctionDef)])
def test_function_signatures_match(name):
    _check_signature(getattr(_core, name), _members(_stub())[name], name)
