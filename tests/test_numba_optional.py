"""numba is optional: with it hidden (as if not installed) or switched off (FSMS_JIT=0),
``fsms simulate`` and ``fsms control`` run in plain Python, and only fsms.jit imports it.

(``fsms tune`` and the batch engines without numba: tests/test_control_batch_core.py.)
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src" / "fsms"

def _imports_numba(path: Path) -> list[str]:
    """Imports of numba in a module or in the source it generates (string literals)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Import) and any(a.name.split(".")[0] == "numba" for a in n.names):
            found.append(f"import numba at line {n.lineno}")
        if isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "numba":
            found.append(f"from numba at line {n.lineno}")
        if isinstance(n, ast.Constant) and isinstance(n.value, str) \
                and ("from numba import" in n.value or "import numba" in n.value):
            found.append(f"generated 'import numba' at line {n.lineno}")
    return found


def test_only_the_backend_imports_numba():
    offenders = {p.relative_to(SRC).as_posix(): v for p in sorted(SRC.rglob("*.py"))
                 if not p.relative_to(SRC).as_posix().startswith("jit/")
                 for v in [_imports_numba(p)] if v}
    assert offenders == {}
    assert _imports_numba(SRC / "jit" / "backend.py")  # the check finds an import


def _run(args, tmp_path, how):
    env = dict(os.environ)
    paths = [str(ROOT / "src")]
    if how == "hidden":
        site = tmp_path / "site"
        site.mkdir(exist_ok=True)
        # imported at start-up: from then on "import numba" raises ImportError
        (site / "sitecustomize.py").write_text("import sys\nsys.modules['numba'] = None\n")
        paths.insert(0, str(site))
    else:
        env["FSMS_JIT"] = "0"
    env["PYTHONPATH"] = os.pathsep.join(paths + [env.get("PYTHONPATH", "")])
    env["FSMS_CACHE_DIR"] = str(tmp_path / "cache")
    return subprocess.run([sys.executable, "-m", "fsms.cli", *args, "--json"], env=env,
                          capture_output=True, text=True, timeout=900, cwd=tmp_path)


@pytest.mark.parametrize("how", ["hidden", "FSMS_JIT=0"])
def test_simulate_runs_without_numba(tmp_path, how):
    out = _run(["simulate", "--params", "table1", "--duration", "0.5",
                "--out", str(tmp_path / "run.csv")], tmp_path, how)
    assert out.returncode == 0, out.stderr[-2000:]
    data = json.loads(out.stdout)
    assert data["backend"] == "python" and data["samples"] == 501
    assert (tmp_path / "run.csv").stat().st_size > 0
    assert "compiling" not in out.stderr  # nothing compiles, so nothing to announce


@pytest.mark.parametrize("how", ["hidden"])
def test_control_runs_without_numba(tmp_path, how):
    out = _run(["control", "--duration", "0.3"], tmp_path, how)
    assert out.returncode == 0, out.stderr[-2000:]
    data = json.loads(out.stdout)
    assert data["controller"]["type"] == "CouplingDamping"
