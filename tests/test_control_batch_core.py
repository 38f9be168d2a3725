"""The batch engines' plumbing: kernel templates, numba optional, threads, and the single
sources of the coupling inverse and of ZOH discretisation they share with the rest of fsms.

References: python-control's ``c2d`` and scipy's ``cont2discrete`` (ZOH), a pseudo-inverse
from ``numpy.linalg.pinv`` and the closed-form scalar damped least squares (coupling
inverse), and the engines' own numba results for their Python runs (numba absent or off).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from fsms.control.batch import batch_systems, simulate_batch
from fsms.control.batch.engine import Ranges
from fsms.control.dls import dls_inverse, dls_inverse_1, home_projector
from fsms.control.tune import tune
from fsms.lti import zoh
from fsms.model.compile import build_model
from fsms.params import load_params

SRC = Path(__file__).resolve().parent.parent / "src"


@pytest.fixture(scope="module")
def rig():
    p = load_params("table1").with_model(n_modes=2)
    return p, build_model(p)


# ------------------------------------------------------------------ ZOH


def test_zoh_matches_python_control_and_scipy():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 5, 5))
    B = rng.normal(size=(4, 5, 2))
    dt = 2e-3
    Ad, Bd = zoh(A, B, dt)
    for d in range(4):
        sd = control.c2d(control.ss(A[d], B[d], np.eye(5), 0), dt, "zoh")
        assert np.allclose(Ad[d], sd.A, rtol=1e-13, atol=1e-15)
        assert np.allclose(Bd[d], sd.B, rtol=1e-13, atol=1e-15)
        a1, b1, *_ = cont2discrete((A[d], B[d][:, :1], np.eye(5), np.zeros((5, 1))), dt, "zoh")
        ad, bd = zoh(A[d], B[d][:, 0], dt)  # one system, one input as a vector
        assert bd.shape == (5,)
        assert np.allclose(ad, a1, rtol=1e-14, atol=1e-16)
        assert np.allclose(bd, b1[:, 0], rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("A, B, dt, msg", [
    (np.zeros((2, 3)), np.zeros(2), 1e-3, "A must be square"),
    (np.zeros((2, 2)), np.zeros(3), 1e-3, "B has the wrong shape"),
    (np.zeros((2, 2)), np.zeros(2), 0.0, "dt must be > 0"),
])
def test_zoh_bad_input(A, B, dt, msg):
    with pytest.raises(ValueError, match=msg):
        zoh(A, B, dt)


# ------------------------------------------------------------------ the coupling inverse


def test_dls_scalar_form_is_the_matrix_form():
    eps = 0.2
    for c in (1.0, -0.7, 0.2, 0.19, -0.05, 1e-6, 0.0):
        ci, P = dls_inverse_1(c, eps)
        inv, singular = dls_inverse(np.array([[c]]), eps)
        assert ci == pytest.approx(float(inv[0, 0]), rel=1e-14, abs=1e-300)
        assert P == pytest.approx(float(home_projector(inv, np.array([[c]]))[0, 0]),
                                  rel=1e-12, abs=1e-12)
        assert singular == (abs(c) < eps)
        # closed form: exact inverse (and no null space: P = 1) above eps, damped below
        lam2 = 0.0 if abs(c) >= eps else eps**2 - c * c
        assert ci == pytest.approx(c / (c * c + lam2), rel=1e-14, abs=1e-300)
    C = np.array([[0.3, -0.4]])  # a redundant arm: a null space, the home term projected
    inv, singular = dls_inverse(C, 0.1)
    assert not singular and np.allclose(inv, np.linalg.pinv(C), rtol=1e-13)
    assert np.allclose(home_projector(inv, C), np.eye(2) - np.linalg.pinv(C) @ C, atol=1e-14)


# ------------------------------------------------------------------ kernel templates


def test_kernel_modules_are_the_generated_part_plus_the_template_unchanged(rig):
    from importlib import resources

    import fsms.control.batch.kernels.linear as lin_t
    import fsms.control.batch.kernels.nonlinear as nl_t
    from fsms.control.batch import linear, nonlinear

    _, m = rig
    # imported on their own the templates are modules with placeholders
    assert (nl_t.N, nl_t.NM, lin_t.S, lin_t.L) == (2, 1, 4, 16)
    assert callable(lin_t.run_linear) and callable(nl_t.run_batch)
    files = resources.files("fsms.control.batch.kernels")
    for src, head, template, names in (
            (linear.kernel_source(m.n), linear.generated_part(m.n), "linear.py",
             {"L", "S", "step", "step_torque"}),
            (nonlinear.kernel_source(m), nonlinear.generated_part(m), "nonlinear.py",
             {"N", "NM", "mm_w", "vt_w"})):
        text = files.joinpath(template).read_text("utf-8")
        assert src == head + "\n\n\n" + text
        tree = ast.parse(head)  # complete Python on its own, defining what the template takes
        defined = {t.id for node in tree.body if isinstance(node, ast.Assign)
                   for t in node.targets if isinstance(t, ast.Name)}
        assert names <= defined | {node.name for node in tree.body
                                   if isinstance(node, ast.FunctionDef)}
    assert f"S = {2 * m.n}" in linear.generated_part(m.n)
    assert f"N = {m.n}" in nonlinear.generated_part(m)


def test_ranges_cover_every_system_once():
    for n, threads, align in ((1, 1, 16), (40, 2, 16), (1000, 2, 1), (33, 8, 16), (5, 3, 1)):
        b = Ranges(n, threads, align).bounds()
        assert b[0][0] == 0 and b[-1][1] == n
        assert all(x[1] == y[0] for x, y in zip(b[:-1], b[1:]))
        assert all(a % align == 0 and a < e for a, e in b)


@pytest.mark.parametrize("engine", ["linear", "nonlinear"])
def test_threads_give_the_same_numbers(rig, engine):
    p, m = rig
    S = batch_systems(m, [p], tip_impulse=0.005)
    g = np.linspace(0.0, 30.0, 37)
    one = simulate_batch(S, g, duration=0.3, engine=engine, threads=1, record=20)
    two = simulate_batch(S, g, duration=0.3, engine=engine, threads=2, record=20)
    for k in one.metrics:
        assert np.array_equal(one.metrics[k], two.metrics[k]), k
    assert np.array_equal(one.states, two.states)


# ------------------------------------------------------------------ numba optional

TUNE_ARGS = ["tune", "--params", "table1", "--modes", "2", "--grid", "gain=0,8",
             "--duration", "0.3", "--json"]


def _run(prelude: str, args: list[str], env_extra: dict[str, str] | None = None):
    code = f"{prelude}\nimport sys\nfrom fsms.cli import main\nsys.exit(main({args!r}))"
    env = {**os.environ, "PYTHONPATH": str(SRC), **(env_extra or {})}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=900)


@pytest.mark.parametrize("engine", ["linear", "nonlinear"])
@pytest.mark.parametrize("how", ["FSMS_JIT=0", "numba unimportable"])
def test_tune_runs_without_numba(rig, engine, how):
    p, _ = rig
    ref = tune(p, gains=[0.0, 8.0], duration=0.3, engine=engine)
    args = TUNE_ARGS + ["--engine", engine]
    if how == "FSMS_JIT=0":
        res = _run("", args, {"FSMS_JIT": "0"})
    else:  # an import of numba fails, as when it is not installed
        res = _run("import sys\nsys.modules['numba'] = None", args)
    assert res.returncode == 0, res.stderr
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "numba" in err[0] and "Python" in err[0], res.stderr
    out = json.loads(res.stdout)
    assert out["best"]["gain"] == ref["best"]["gain"] == 8.0
    for a, b in zip(out["table"], ref["table"]):
        for k in ("zeta_median", "peak_joint_rad", "peak_joint_rate", "peak_accel",
                  "peak_torque"):
            assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-12), k
