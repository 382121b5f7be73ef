"""python/hsr/_core.pyi against the compiled module hsr._core, both ways.

pybind11-stubgen is not available here, so the stub is written by hand; this test keeps it
honest. The reference is the module itself: its public names (``dir``), each class's own
members (``vars``) and each function's parameters as pybind11 prints them in the first line
of ``__doc__``: names (keyword-only and ``*args`` included), defaults, parameter types and
return types, and each property's type from its getter's signature line.

Types are compared after one normalisation of both spellings (``_norm``):

- ``hsr._core.`` is dropped, ``npt.`` / ``np.`` read ``numpy.typing.`` / ``numpy.``,
  ``collections.abc.`` is dropped, spaces are ignored and ``A | B`` is an unordered set;
- pybind11's ``typing.SupportsInt | typing.SupportsIndex`` is ``int`` and
  ``typing.SupportsFloat | typing.SupportsIndex`` is ``float`` (what it accepts for an int and
  a double);
- ``typing.Annotated[numpy.typing.NDArray[T], "shape"]`` (an Eigen return) and
  ``typing.Annotated[numpy.typing.ArrayLike, T, "shape"]`` (an Eigen argument, converted to T)
  are ``numpy.typing.NDArray[T]``: the shape is not a type;
- a parameter pybind11 prints as ``object`` (the binding converts it itself) may have any
  type in the stub: only its name and default are compared;
- a bare ``tuple`` / ``list`` / ``dict`` from pybind11 (a py::tuple) is compared with the
  stub's base type only (``tuple[int, ...]`` is a ``tuple``).

Defaults: a literal one must be equal (and of the same type) to the module's; ``...`` is
accepted only where the module's default is not a literal (an object's repr).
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


_BARE = {"tuple", "list", "dict"}


def _split_union(s):
    parts, depth, cur = [], 0, ""
    for ch in s:
        depth += ch in "[("
        depth -= ch in "])"
        if ch == "|" and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return parts + [cur]


def _norm(t):
    """One spelling of a type, for pybind11's and the stub's alike (see the module docstring)."""
    t = t.replace(" ", "").replace("hsr._core.", "").replace("collections.abc.", "")
    t = re.sub(r"\bnpt\.", "numpy.typing.", t)
    t = re.sub(r"\bnp\.", "numpy.", t)
    t = t.replace("typing.SupportsInt|typing.SupportsIndex", "int")
    t = t.replace("typing.SupportsFloat|typing.SupportsIndex", "float")
    t = re.sub(r'typing\.Annotated\[numpy\.typing\.NDArray\[([\w.]+)\],"[^"]*"\]', r"numpy.typing.NDArray[\1]", t)
    t = re.sub(r'typing\.Annotated\[numpy\.typing\.ArrayLike,([\w.]+),"[^"]*"\]', r"numpy.typing.NDArray[\1]", t)
    parts = _split_union(t)
    return "|".join(sorted(parts)) if len(parts) > 1 else t


def _same_type(module_t, stub_t, param):
    """Whether the stub's type (an ast node) spells the module's (pybind11's string)."""
    if stub_t is None:
        return False  # the stub must annotate every parameter and return
    m, s = _norm(module_t), _norm(ast.unparse(stub_t))
    if param and m == "object":
        return True
    if m in _BARE:
        return s.split("[", 1)[0] == m
    return m == s


def _signature_line(func, name):
    doc = (func.__doc__ or "").strip()
    line = doc.splitlines()[0] if doc else ""
    m = re.match(rf"{re.escape(name)}\((.*)\) -> (.*)$", line)
    assert m, f"{name}: no pybind11 signature in its docstring: {doc[:80]!r}"
    return m.group(1), m.group(2)


def _doc_params(func, name):
    """([(name, type, default or None)], return type) from pybind11's signature line; self is
    left out, ``/`` and ``*`` markers and ``*args`` / ``**kwargs`` are kept as names."""
    params, ret = _signature_line(func, name)
    out = []
    for p in _split_top(params):
        pname, _, rest = p.partition(":")
        pname = pname.strip()
        ptype, _, default = rest.partition(" = ")
        out.append((pname, ptype.strip() or None, default.strip() or None))
    if out and out[0][0] == "self":
        out = out[1:]
        if out and out[0][0] == "/":  # only self positional-only: a method's self anyway
            out = out[1:]
    return out, ret


def _stub_params(fn):
    """[(name, annotation, default node or None)] of a stub function, in pybind11's order:
    positional-only, ``/``, positional, ``*args`` or ``*``, keyword-only, ``**kwargs``."""
    a = fn.args
    pos = [*a.posonlyargs, *a.args]
    defaults = [None] * (len(pos) - len(a.defaults)) + list(a.defaults)
    out = [(x.arg, x.annotation, d) for x, d in zip(pos, defaults)]
    n_posonly = len(a.posonlyargs)
    if out and out[0][0] == "self":
        out = out[1:]
        n_posonly = max(0, n_posonly - 1)
    if n_posonly:
        out.insert(n_posonly, ("/", None, None))
    if a.vararg is not None:
        out.append(("*" + a.vararg.arg, a.vararg.annotation, None))
    elif a.kwonlyargs:
        out.append(("*", None, None))
    out += [(x.arg, x.annotation, d) for x, d in zip(a.kwonlyargs, a.kw_defaults)]
    if a.kwarg is not None:
        out.append(("**" + a.kwarg.arg, a.kwarg.annotation, None))
    return out


def _check_default(where, n, module_d, stub_d):
    assert (module_d is None) == (stub_d is None), f"{where}: default of {n!r}: module {module_d}, stub {stub_d}"
    if module_d is None:
        return
    try:
        literal = ast.literal_eval(module_d)
    except (ValueError, SyntaxError):
        # not a literal (an object's repr): the stub writes ``...``
        assert isinstance(stub_d, ast.Constant) and stub_d.value is Ellipsis, (
            f"{where}: default of {n!r}: module {module_d}, stub {ast.unparse(stub_d)} (write ...)"
        )
        return
    assert isinstance(stub_d, ast.Constant) and stub_d.value is not Ellipsis, (
        f"{where}: default of {n!r}: module {module_d}, stub {ast.unparse(stub_d)} (write the literal)"
    )
    assert type(stub_d.value) is type(literal) and stub_d.value == literal, (
        f"{where}: default of {n!r}: module {module_d}, stub {stub_d.value!r}"
    )


def _check_signature(obj, fn, where):
    got, ret = _doc_params(obj, fn.name)
    want = _stub_params(fn)
    assert [n for n, _, _ in got] == [n for n, _, _ in want], (
        f"{where}: parameters differ: module {[n for n, _, _ in got]}, stub {[n for n, _, _ in want]}"
    )
    for (n, gt, gd), (_, wt, wd) in zip(got, want):
        _check_default(where, n, gd, wd)
        if n in ("/", "*"):
            continue
        assert gt is not None, f"{where}: {n!r} has no type in pybind11's signature"
        assert _same_type(gt, wt, param=True), (
            f"{where}: type of {n!r}: module {gt}, stub {None if wt is None else ast.unparse(wt)}"
        )
    assert _same_type(ret, fn.returns, param=False), (
        f"{where}: return type: module {ret}, stub {None if fn.returns is None else ast.unparse(fn.returns)}"
    )


def _check_property(prop, item, where):
    """A property's (or a def_readwrite field's) type: its getter's return type."""
    doc = (prop.fget.__doc__ or "").strip().splitlines()
    m = re.match(r"\w*\((.*)\) -> (.*)$", doc[0] if doc else "")
    assert m, f"{where}: no pybind11 signature for the getter: {doc[:1]!r}"
    stub_t = item.returns if isinstance(item, ast.FunctionDef) else item.annotation
    assert _same_type(m.group(2), stub_t, param=False), (
        f"{where}: type: module {m.group(2)}, stub {None if stub_t is None else ast.unparse(stub_t)}"
    )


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
        elif "__members__" in vars(cls):
            continue  # an enum's values and members: checked by name above
        elif member in vars(cls) and isinstance(vars(cls)[member], property):
            is_stub_property = isinstance(item, ast.AnnAssign) or any(
                isinstance(d, ast.Name) and d.id == "property" for d in item.decorator_list
            )
            assert is_stub_property, f"{name}.{member}: a property in the module, a method in the stub"
            _check_property(vars(cls)[member], item, f"{name}.{member}")
        elif isinstance(item, ast.FunctionDef) and member in vars(cls):
            if member.startswith("__") and member != "__init__":
                continue
            assert not any(isinstance(d, ast.Name) and d.id == "property" for d in item.decorator_list), (
                f"{name}.{member}: a property in the stub, not in the module"
            )
            fn = getattr(cls, member)
            _check_signature(fn, item, f"{name}.{member}")


@pytest.mark.parametrize("name", [n for n, v in _members(_stub()).items() if isinstance(v, ast.FunctionDef)])
def test_function_signatures_match(name):
    _check_signature(getattr(_core, name), _members(_stub())[name], name)


def test_every_class_has_checked_members():
    """Guard against a vacuous comparison: the loop above checks signatures and types."""
    stub = _members(_stub())
    n_sig = n_prop = 0
    for cname, node in stub.items():
        if not isinstance(node, ast.ClassDef) or "__members__" in vars(getattr(_core, cname)):
            continue
        for member, item in _members(node).items():
            obj = vars(getattr(_core, cname)).get(member)
            n_prop += isinstance(obj, property)
            n_sig += isinstance(item, ast.FunctionDef) and obj is not None and not isinstance(obj, property)
    assert n_sig >= 25 and n_prop >= 40, (n_sig, n_prop)


@pytest.mark.parametrize(
    "module_t,stub_src,param,same",
    [
        ("typing.SupportsInt | typing.SupportsIndex", "int", True, True),
        ("typing.SupportsFloat | typing.SupportsIndex", "int", True, False),
        ("typing.SupportsFloat | typing.SupportsIndex | None", "None | float", True, True),
        ('typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]', "npt.NDArray[np.float64]", False, True),
        ('typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]', "npt.NDArray[np.float32]", False, False),
        ('typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"]', "npt.NDArray[np.float64]", True, True),
        ("hsr._core.Estimator.Method", "Estimator.Method", False, True),
        ("hsr._core.Layout", "ScanSpec", True, False),
        ("object", "npt.NDArray[np.floating]", True, True),
        ("object", "float", False, False),
        ("tuple", "tuple[int, ...]", False, True),
        ("tuple", "list[float]", False, False),
        ("list[int]", "list[float]", False, False),
        ("collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]", "Sequence[float]", True, True),
    ],
)
def test_type_normalisation(module_t, stub_src, param, same):
    """The normalisation itself, on pybind11's spellings found in hsr._core."""
    assert _same_type(module_t, ast.parse(stub_src, mode="eval").body, param) is same
