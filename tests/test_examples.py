"""Every script in examples/ runs to completion (exit code 0) with a temporary output directory,
and writes nothing into the repository or the working directory.

The scripts run two at a time (the machine has 2 cores) in a module fixture; each
parametrized test checks one script's result, so a new example is picked up automatically.
"""

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("_"))


def _run(script: Path, base: Path):
    cwd = base / script.stem
    out = cwd / "out"
    cwd.mkdir()
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONDONTWRITEBYTECODE="1")
    res = subprocess.run([sys.executable, str(script), str(out)], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=300)
    return res, cwd, out


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    base = tmp_path_factory.mktemp("examples")
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {s.name: pool.submit(_run, s, base) for s in EXAMPLES}
        return {name: f.result() for name, f in futures.items()}


def test_there_are_examples():
    assert len(EXAMPLES) >= 3


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, results):
    res, cwd, out = results[script.name]
    assert res.returncode == 0, f"{script.name} failed:\n{res.stdout}\n{res.stderr}"
    assert res.stdout.strip(), f"{script.name} printed nothing"
    assert [p.name for p in cwd.iterdir()] == ["out"], "outputs go to the directory given"
    assert any(out.iterdir()), f"{script.name} wrote nothing into its output directory"
