"""The code base passes ruff (configuration in pyproject.toml)."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.skipif(shutil.which("ruff") is None, reason="ruff not installed")
def test_ruff_clean():
    res = subprocess.run(["ruff", "check", "src", "tests", "benchmarks"], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_library_code_leaves_matplotlib_backend_alone():
    """Plots written to files are pyplot-free Figures (fsms._figures); nothing in the
    package switches the user's matplotlib backend."""
    import subprocess as sp
    import sys

    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "src" / "fsms").rglob("*.py")
                 if "matplotlib." + "use(" in p.read_text(encoding="utf-8")]
    assert offenders == []
    # and a plot written to a file neither changes the backend nor registers a figure
    code = ("import matplotlib, matplotlib.pyplot as plt\n"
            "import numpy as np, sys\n"
            "from fsms.report.plots import bode_plot\n"
            "class H:  # the ZPK interface bode_plot reads\n"
            "    input, output = 'u', 'y'\n"
            "    def __call__(self, s): return 1 / (s * s + 0.2 * s + 1)\n"
            "    def modes(self): return [{'f_hz': 1 / (2 * np.pi)}]\n"
            "bode_plot(H(), sys.argv[1], np.logspace(-2, 0, 50))\n"
            "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
            "assert plt.get_fignums() == []\n")
    tmp = ROOT / ".pytest_cache" / "bode-lint.png"
    tmp.parent.mkdir(exist_ok=True)
    env = dict(os.environ, MPLBACKEND="svg")  # the user's backend: must stay
    res = sp.run([sys.executable, "-c", code, str(tmp)], capture_output=True, text=True,
                 env=env)
    assert res.returncode == 0, res.stderr
    assert tmp.stat().st_size > 1000
