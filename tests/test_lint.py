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


# A backend of the user's own ("module://..."), interactive in kind but drawable headless:
# matplotlib accepts it like TkAgg or QtAgg, and any switch away from it would show.
_USER_BACKEND = """\
from matplotlib.backend_bases import FigureManagerBase, _Backend
from matplotlib.backends.backend_agg import FigureCanvasAgg


class FigureCanvasUser(FigureCanvasAgg):
    manager_class = FigureManagerBase


@_Backend.export
class _BackendUser(_Backend):
    FigureCanvas = FigureCanvasUser
    FigureManager = FigureManagerBase

    @staticmethod
    def mainloop():
        pass
"""

_EVERY_PLOT = """\
import sys
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

matplotlib.rcParams["backend"] = "module://userbackend"  # as a user selects it
plt.figure()  # the user's own figure: pyplot's list must stay exactly this
backend, fignums = matplotlib.get_backend(), plt.get_fignums()
out = Path(sys.argv[1])

from matplotlib.figure import Figure

from fsms import build_model, load_params
from fsms.identify import damping_from_decay, estimate_frf, fit_tf, stabilization
from fsms.identify.plot import plot_decay, plot_frf, plot_stabilization
from fsms.lti import transfer_function
from fsms.report.demo import plot_mode_shapes
from fsms.report.plots import bode_plot, pole_zero_plot
from fsms.simulate.result import SimulationResult

rng = np.random.default_rng(1)
fs, n = 200.0, 8192
u = rng.standard_normal(n)
w, z = 2 * np.pi * 12.0, 0.05  # a resonance, discretised by the bilinear map
from scipy.signal import bilinear, lfilter
b, a = bilinear([w * w], [1, 2 * z * w, w * w], fs)
y = lfilter(b, a, u)
frf = estimate_frf(u, y, fs, nperseg=1024)
figs = [plot_frf(frf, [fit_tf(frf, 2, 0)]), plot_stabilization(stabilization(frf, (2, 4)))]
t = np.arange(4000) / fs
x = np.exp(-z * w * t) * np.cos(w * np.sqrt(1 - z * z) * t)
figs.append(plot_decay(x, fs, damping_from_decay(x, fs)))
m = 50
res = SimulationResult(t[:m], np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2)),
                       np.zeros((m, 1)), np.zeros((m, 5)), np.zeros(m), np.zeros((m, 1)),
                       {}, ("q_r1", "q_f1"))
figs += [res.plot(), res.plot(out / "sim.png")]
model = build_model(load_params("unitau"))
h = transfer_function(model, "Va", "gauge")
figs += [bode_plot(h), bode_plot(h, out / "bode.png"), pole_zero_plot(h),
         pole_zero_plot(h, out / "pz.png")]
plot_mode_shapes(model, out / "modes.png")
assert all(isinstance(f, Figure) for f in figs), [type(f) for f in figs]
for name in ("sim.png", "bode.png", "pz.png", "modes.png"):
    assert (out / name).stat().st_size > 1000, name
assert matplotlib.get_backend() == backend, (matplotlib.get_backend(), backend)
assert plt.get_fignums() == fignums, plt.get_fignums()
print("ok", len(figs))
"""


def test_every_plot_leaves_the_users_interactive_backend_and_figures_alone(tmp_path):
    """Each plotting function returns a pyplot-free Figure; a backend the user chose
    (interactive: not Agg) and pyplot's figure list are the same after all of them."""
    import sys

    (tmp_path / "userbackend.py").write_text(_USER_BACKEND, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT / "src")]))
    env.pop("MPLBACKEND", None)
    env.setdefault("FSMS_CACHE_DIR", str(ROOT / ".pytest_cache" / "fsms-models"))
    res = subprocess.run([sys.executable, "-c", _EVERY_PLOT, str(tmp_path)],
                         capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.split()[0] == "ok"


def test_no_pyplot_in_the_library():
    """No module of fsms imports pyplot (figures come from fsms._figures)."""
    import ast

    offenders = []
    for p in (ROOT / "src" / "fsms").rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [f"{node.module}.{a.name}" for a in node.names]
                     if isinstance(node, ast.ImportFrom) and node.module else [])
            if any(n.startswith("matplotlib.pyplot") for n in names):
                offenders.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []
