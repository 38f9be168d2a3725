"""The import graph of fsms: one way, no cycles, nothing hidden, a light top level.

Every module of ``src/fsms`` is parsed with :mod:`ast`; an edge ``a -> b`` is any import of
fsms module ``b`` in ``a``, at module level or inside a function, absolute or relative
(``from pkg import sub`` counts as an import of the submodule ``pkg.sub``).  Imports under
``if TYPE_CHECKING:`` never run and are left out.  Two rules:

- the graph has no cycle (each one is named, with the lines that make it);
- an fsms module imported inside a function says why on the same line, ``# lazy: <why>``
  (e.g. keeping ``fsms --help`` free of SymPy); every other import is at the top, where a
  reader sees it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src"
LAZY_MARK = "# lazy:"


def _modules(src: Path, package: str) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package __init__)."""
    mods = {}
    for path in sorted((src / package).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        mods[".".join(parts)] = (path, is_pkg)
    return mods


def _is_type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports_of(mod: str, path: Path, is_pkg: bool, mods, package: str, src: Path):
    """``(edges, unmarked)`` of one module (see :func:`import_graph`)."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    here = mod if is_pkg else mod.rpartition(".")[0]
    edges: dict[str, list[tuple[int, bool, bool]]] = {}
    unmarked: list[str] = []

    def resolve(name: str) -> str | None:
        while name and name not in mods:  # `import fsms.a.b.C`-style: the module part
            name = name.rpartition(".")[0]
        return name or None

    def targets(node) -> list[str]:
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            if node.level:
                base = here.split(".")
                if node.level > 1:
                    base = base[:-(node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            # `from pkg import sub` imports the submodule; `from mod import name` the module
            names = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in mods else stem
                     for a in node.names]
        out = []
        for n in names:
            if n == package or n.startswith(package + "."):
                t = resolve(n)
                if t and t != mod and t not in out:
                    out.append(t)
        return out

    def visit(node, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                found = targets(child)
                span = lines[child.lineno - 1:child.end_lineno]
                marked = any(LAZY_MARK in ln for ln in span)
                for t in found:
                    edges.setdefault(t, []).append((child.lineno, in_function, marked))
                if found and in_function and not marked:
                    unmarked.append(f"{path.relative_to(src)}:{child.lineno}: "
                                    f"{lines[child.lineno - 1].strip()}")
            visit(child, in_function or isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(ast.parse(text, filename=str(path)), False)
    return edges, unmarked


def import_graph(src: Path, package: str = "fsms"):
    """``(edges, lazy)``: ``edges[a][b]`` is the list of ``(line, in_function, marked)`` of
    the imports of module b in module a; ``lazy`` lists the function-level imports of
    package modules without a ``# lazy:`` comment, as ``"file:line: statement"``."""
    mods = _modules(src, package)
    edges, unmarked = {}, []
    for mod, (path, is_pkg) in mods.items():
        edges[mod], lazy = _imports_of(mod, path, is_pkg, mods, package, src)
        unmarked += lazy
    return edges, unmarked


def _components(edges) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(edges[root]))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(edges.get(w, ()))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def cycles(edges) -> list[str]:
    """One shortest cycle per strongly connected component, written out with the import
    lines that make it: ``a:12 -> b:40 -> a``."""
    named = []
    for comp in _components(edges):
        inside = set(comp)
        start = comp[0]
        prev = {start: None}
        queue = deque([start])
        end = None
        while queue and end is None:
            v = queue.popleft()
            for w in edges[v]:
                if w == start:
                    end = v
                    break
                if w in inside and w not in prev:
                    prev[w] = v
                    queue.append(w)
        path = [end]
        while prev[path[-1]] is not None:
            path.append(prev[path[-1]])
        path.reverse()
        hops = [f"{a}:{edges[a][b][0][0]}" for a, b in zip(path, path[1:] + [start])]
        named.append(" -> ".join(hops + [start]) + f"   (component: {', '.join(comp)})")
    return named


# ------------------------------------------------------------------------- the rules


def test_no_import_cycles():
    found = cycles(import_graph(SRC)[0])
    assert not found, "import cycles in fsms:\n" + "\n".join(found)


def test_function_level_imports_say_why():
    unmarked = import_graph(SRC)[1]
    assert not unmarked, (f"fsms modules imported inside functions without a "
                          f"'{LAZY_MARK} <why>' comment (move them to the top):\n"
                          + "\n".join(unmarked))


def test_nothing_imports_the_top_level_package():
    """fsms/__init__ re-exports for users; inside the package a name comes from the module
    that owns it (otherwise every module depends on everything the top level offers)."""
    edges = import_graph(SRC)[0]
    users = sorted(f"{a}:{lines[0][0]}" for a, e in edges.items() if a != "fsms"
                   for b, lines in e.items() if b == "fsms")
    assert users == []


# ---------------------------------------------------------- the detector itself fires


def _write(root: Path, files: dict[str, str]) -> None:
    for name, body in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(body), encoding="utf-8")


def test_detector_finds_cycles_and_unmarked_lazy_imports(tmp_path):
    _write(tmp_path, {
        "fsms/__init__.py": "",
        "fsms/a.py": "from . import b\n",                      # a -> b (module level)
        "fsms/b.py": """\
            def f():
                from .a import thing  # lazy: the detector must still see the edge
            """,
        "fsms/sub/__init__.py": "",
        "fsms/sub/c.py": "import fsms.sub.d.Name\n",            # absolute, name stripped
        "fsms/sub/d.py": """\
            from typing import TYPE_CHECKING
            if TYPE_CHECKING:
                from . import e  # never runs: no edge
            def g():
                from fsms.sub import c
            """,
        "fsms/sub/e.py": "from ..sub import d\n",               # `from pkg import sub`
        "fsms/f.py": "from .sub import e\nimport numpy\n",     # no cycle through f
    })
    edges, unmarked = import_graph(tmp_path)
    assert set(edges["fsms.a"]) == {"fsms.b"}
    assert set(edges["fsms.b"]) == {"fsms.a"}
    assert set(edges["fsms.sub.c"]) == {"fsms.sub.d"}
    assert set(edges["fsms.sub.d"]) == {"fsms.sub.c"}  # not e (TYPE_CHECKING)
    assert set(edges["fsms.sub.e"]) == {"fsms.sub.d"}
    assert set(edges["fsms.f"]) == {"fsms.sub.e"}
    found = cycles(edges)
    assert len(found) == 2, found
    assert any(c.startswith("fsms.a:1 -> fsms.b:2 -> fsms.a") for c in found), found
    assert any("fsms.sub.c:1 -> fsms.sub.d:5 -> fsms.sub.c" in c for c in found), found
    assert unmarked == ["fsms/sub/d.py:5: from fsms.sub import c"]
    # and with the cycles cut, it is quiet
    _write(tmp_path, {"fsms/a.py": "x = 1\n", "fsms/sub/d.py": "y = 2\n"})
    edges, unmarked = import_graph(tmp_path)
    assert cycles(edges) == [] and unmarked == []


def test_detector_names_a_longer_cycle(tmp_path):
    _write(tmp_path, {"fsms/__init__.py": "", "fsms/x.py": "from .y import a\n",
                      "fsms/y.py": "from .z import b\n", "fsms/z.py": "from . import x\n",
                      "fsms/w.py": "from . import x\n"})
    (found,) = cycles(import_graph(tmp_path)[0])
    assert found.startswith("fsms.x:1 -> fsms.y:1 -> fsms.z:1 -> fsms.x"), found


# ------------------------------------------------------------------ a light top level

HEAVY = ("sympy", "scipy", "numba", "matplotlib", "h5py", "control")


def _imported_heavy(statement: str) -> list[str]:
    code = (f"import sys\n{statement}\n"
            f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"}, timeout=120)
    assert res.returncode == 0, res.stderr
    return res.stdout.split()


def test_top_level_imports_are_light():
    for stmt in ("import fsms", "import fsms.params", "import fsms.errors",
                 "import fsms; fsms.__version__; dir(fsms)"):
        assert _imported_heavy(stmt) == [], stmt
    # the lazy re-exports still arrive (and pull in what they need) ...
    assert "sympy" in _imported_heavy("import fsms; fsms.model.derive")
    # ... and only that: a model loaded from the cache needs no SymPy (decision PERF16d)
    assert "sympy" not in _imported_heavy("import fsms; fsms.build_model")


def test_lazy_reexports_are_listed():
    import fsms

    for name in fsms.__all__:
        assert name in dir(fsms), name
        assert getattr(fsms, name) is not None, name


def test_the_sampled_plant_does_not_load_the_engine():
    """fsms.simulate resolves its names on first use (decision PERF16e): the virtual rig and
    fsms control's servo loop never load the engine's integrators."""
    code = ("import sys\n"
            "from fsms.simulate.plant import VirtualPlant\n"
            "from fsms.simulate import run_sampled, Signal, BaseMotion\n"
            "import fsms.control.workflow\n"
            "assert 'fsms.simulate.engine' not in sys.modules, 'engine'\n"
            "assert 'fsms.jit.integrate' not in sys.modules, 'integrate'\n"
            "import fsms.simulate as s\n"
            "for n in s.__all__:\n"
            "    assert getattr(s, n) is not None and n in dir(s), n\n"
            "assert 'fsms.simulate.engine' in sys.modules\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]


def test_subpackages_as_attributes():
    """``import fsms`` then ``fsms.linear.plant`` (as before the top level became lazy)."""
    code = ("import fsms, sys\n"
            "assert 'fsms.lti' not in sys.modules\n"
            "assert callable(fsms.linear.plant) and fsms.lti.transfer_function\n"
            "assert not hasattr(fsms, 'no_such_module')\n"
            "print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"}, timeout=120)
    assert res.stdout.strip() == "ok", res.stderr


# ------------------------------------------------------------------ tests never hide a failure

def _silent_skips(text: str) -> list[str]:
    """Places where a test would skip instead of failing when an fsms module does not
    import: ``pytest.importorskip`` of an fsms module, or an ``except ImportError`` around an
    import of fsms whose handler skips."""
    found = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "importorskip" \
                and node.args and isinstance(node.args[0], ast.Constant) \
                and str(node.args[0].value).split(".")[0] == "fsms":
            found.append(f"importorskip at line {node.lineno}")
        if isinstance(node, ast.Try):
            imports_fsms = any(
                isinstance(n, ast.Import) and any(a.name.split(".")[0] == "fsms"
                                                  for a in n.names)
                or isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "fsms"
                for b in node.body for n in ast.walk(b))
            skips = any(isinstance(n, ast.Attribute) and n.attr in ("skip", "importorskip")
                        for h in node.handlers for n in ast.walk(h))
            if imports_fsms and skips:
                found.append(f"skip on a failed fsms import at line {node.lineno}")
    return found


def test_no_test_skips_when_an_fsms_module_fails_to_import():
    offenders = {p.name: v for p in sorted((ROOT / "tests").rglob("*.py"))
                 for v in [_silent_skips(p.read_text(encoding="utf-8"))] if v}
    assert offenders == {}
    # the check finds both forms
    # (spelled in two pieces so that a plain text search of the tree finds no such call)
    planted = ('import pytest\nctl = pytest.importorskip(' '"fsms.control")\n'
               'try:\n    from fsms.realtime import loop\nexcept ImportError:\n'
               '    pytest.skip("no loop")\n')
    assert len(_silent_skips(planted)) == 2
    assert _silent_skips('import pytest\npytest.importorskip("dask.distributed")\n') == []
