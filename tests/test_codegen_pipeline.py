"""The generated-code pipeline has one writer/loader (fsms.jit.modules) and one generator
(fsms.model.codegen), and nothing rewrites generated source with regexes or placeholders.

The checks read every module of src/fsms as a syntax tree.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from fsms import build_model, load_params

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src" / "fsms"
LOADER = "jit/modules.py"

_LOAD_CALLS = {"spec_from_file_location", "module_from_spec", "exec_module", "exec",
               "spec_from_loader", "run_path", "import_module"}
_WRITE_CALLS = {"write_text", "write_bytes", "replace", "rename", "link", "fdopen"}
_CODE_HINTS = ("(", ":", "\n", "@", "def ", "[")


@cache
def _modules() -> dict[str, ast.Module]:
    return {p.relative_to(SRC).as_posix(): ast.parse(p.read_text(encoding="utf-8"))
            for p in sorted(SRC.rglob("*.py"))}


def _call_name(node: ast.Call) -> str:
    f = node.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""


def _strings(node: ast.AST):
    for n in ast.walk(node):
        if isinstance(n, ast.Constant) and isinstance(n.value, str):
            yield n.value


def _loads_modules(tree: ast.Module) -> list[str]:
    """Calls that import or execute code from text or a file path."""
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Call):
            name = _call_name(n)
            if name in _LOAD_CALLS and name != "import_module":
                found.append(f"{name}() at line {n.lineno}")
            if name == "compile" and isinstance(n.func, ast.Name) and any(
                    s == "exec" for a in n.args for s in _strings(a)):
                found.append(f"compile(..., 'exec') at line {n.lineno}")
    return found


def _writes_python_files(tree: ast.Module) -> list[str]:
    """A module that writes files and makes up names of ``.py`` files (a computed name
    ending in .py, or the suffix ".py" itself)."""
    writes = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and (
        _call_name(n) in _WRITE_CALLS or (_call_name(n) == "open" and any(
            s.startswith(("w", "a", "x")) for a in n.args[1:2] for s in _strings(a))))]
    names_py = [n for n in ast.walk(tree)
                if (isinstance(n, ast.Constant) and n.value == ".py")
                or (isinstance(n, ast.JoinedStr) and n.values
                    and isinstance(n.values[-1], ast.Constant)
                    and str(n.values[-1].value).endswith(".py"))]
    if writes and names_py:
        return [f"writes at line {writes[0].lineno}, names a .py file at line "
                f"{names_py[0].lineno}"]
    return []


def _rewrites_source(tree: ast.Module) -> list[str]:
    """Regexes, placeholders and textual substitution of code-like text."""
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Import) and any(a.name == "re" for a in n.names):
            found.append(f"import re at line {n.lineno}")
        if isinstance(n, ast.ImportFrom) and n.module == "re":
            found.append(f"from re import at line {n.lineno}")
        if isinstance(n, ast.Call) and _call_name(n) in ("replace", "split", "sub") \
                and isinstance(n.func, ast.Attribute):
            if any(any(h in s for h in _CODE_HINTS) for a in n.args[:1] for s in _strings(a)):
                found.append(f".{_call_name(n)}() of code-like text at line {n.lineno}")
    for s in _strings(tree):
        if "@@" in s or any(w.startswith("@") and w.endswith("@") and len(w) > 2
                            and w[1:-1].replace("_", "").isupper() for w in s.split()):
            found.append(f"placeholder in {s[:40]!r}")
    return found


@cache
def _pipeline_files() -> tuple[str, ...]:
    """Modules that take part in generating code: they import the loader, the generator or
    the kernel backend."""
    out = set()
    for rel, tree in _modules().items():
        for n in ast.walk(tree):
            if isinstance(n, ast.ImportFrom) and n.module and (
                    n.module.endswith(("jit.modules", "model.codegen", "_backend"))
                    or (n.module in ("jit", "..jit") or n.module.endswith(".jit"))):
                out.add(rel)
    return tuple(sorted(out | {rel for rel in _modules() if rel.startswith(("jit/", "model/"))}))


def _violations(rel: str) -> list[str]:
    tree = _modules()[rel]
    found = [] if rel == LOADER else _loads_modules(tree) + _writes_python_files(tree)
    if rel in _pipeline_files():
        found += _rewrites_source(tree)
    return found


def test_the_checks_see_what_they_look_for():
    """The detectors fire on the forms they exist for (else the tests below prove nothing)."""
    bad = ast.parse(
        "import re\n"
        "import importlib.util\n"
        "def load(path, src):\n"
        "    path.with_suffix('.py').write_text(src)\n"
        "    spec = importlib.util.spec_from_file_location('m', path)\n"
        "    exec(compile(src, 'x', 'exec'), {})\n"
        "    return src.replace('def f(', 'def g(').replace('@XLOAD@', '')\n")
    assert len(_loads_modules(bad)) == 3
    assert _writes_python_files(bad) == ["writes at line 4, names a .py file at line 4"]
    assert len(_rewrites_source(bad)) == 4
    assert _loads_modules(_modules()[LOADER])  # the loader itself does load
    assert _writes_python_files(_modules()[LOADER])


def test_one_writer_and_loader_and_no_rewriting():
    problems = {rel: v for rel in _modules() for v in [_violations(rel)] if v}
    assert problems == {}
    assert "simulate/_backend.py" in _pipeline_files()
    assert "model/compile.py" in _pipeline_files()


def test_every_generated_module_goes_through_the_loader():
    """Each module that assembles generated source hands it to load_generated."""
    users = sorted(rel for rel, tree in _modules().items() if any(
        isinstance(n, ast.Call) and _call_name(n) == "load_generated" for n in ast.walk(tree)))
    assert "simulate/_backend.py" in users and "model/compile.py" in users


# ------------------------------------------------------------------ the forms of codegen


@cache
def _model(name):
    return build_model(load_params(name))


@pytest.mark.parametrize("name", ["table1", "two-link", "paper-eq17"])
def test_flat_form_equals_array_form(name):
    """The flat functions the kernels inline, run as Python, against the array form that
    NumericModel calls (both rendered from the same lowered expressions)."""
    from fsms.simulate import _backend as be

    m = _model(name)
    n, nout = m.n, len(m.output_names)
    offs = {"W_QS": 0, "W_QDS": n, "W_QDD": 2 * n, "W_BASE": 3 * n, "W_M": 3 * n + 5}
    offs["W_HV"] = offs["W_M"] + n * n
    offs["W_FB"] = offs["W_HV"] + n
    offs["W_Y"] = offs["W_FB"] + n
    ns = {"math": __import__("math"), **offs}
    for src in be.model_functions(m):
        exec(src, ns)  # noqa: S102 - test of generated text
    rng = np.random.default_rng(2)
    q, qd, qdd = rng.normal(size=(3, n))
    base = np.array([0.4, 0.1, -0.3, 0.7, 0.2])
    wk = np.zeros(offs["W_Y"] + nout)
    wk[:n], wk[n:2 * n], wk[2 * n:3 * n], wk[3 * n:3 * n + 5] = q, qd, qdd, base
    cf = np.array(m.p)
    for fn in ("mm_w", "vt_w", "bf_w", "out_w"):
        assert ns[fn](cf, wk) == 0
    np.testing.assert_array_equal(wk[offs["W_M"]:offs["W_HV"]], m.mass_matrix(q).ravel())
    np.testing.assert_array_equal(wk[offs["W_HV"]:offs["W_FB"]], m.velocity_terms(q, qd))
    np.testing.assert_array_equal(wk[offs["W_FB"]:offs["W_Y"]], m.base_forcing(q, qd, base))
    np.testing.assert_array_equal(wk[offs["W_Y"]:],
                                  list(m.outputs(q, qd, qdd, base).values()))


def test_kernel_module_is_generated_part_plus_the_template_unchanged():
    from importlib import resources

    from fsms.simulate import _backend as be

    template = resources.files("fsms.simulate").joinpath("_kernels.py").read_text("utf-8")
    src = be.kernel_source(_model("table1"))
    assert src.endswith(template)
    head = src[: -len(template)]
    ast.parse(head)  # the generated part is complete Python on its own
    assert "def mm_w(cf, wk):" in head and "def out_c(cf, wk):" in head


def test_the_template_is_an_importable_module():
    """Imported on its own (no numba: nothing to compile) the template has placeholders."""
    code = ("import fsms.simulate._kernels as k\n"
            "print(k.N, k.NX, k.W_SIZE, callable(k.run_adaptive))\n"
            "try:\n"
            "    k.mm_w(None, None)\n"
            "except RuntimeError as e:\n"
            "    print('placeholder:', e)\n")
    env = {**os.environ, "FSMS_JIT": "0",
           "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "1 2 " + lines[0].split()[2] + " True"
    assert lines[1].startswith("placeholder: kernel template imported on its own")
