"""The compiled back end: agreement with the model's Python path, the Jacobian against the
linear model of fsms.linear, the on-disk cache, and the pure-Python fallback."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from fsms import build_model, linearize, load_params
from fsms.jit import backend, modules
from fsms.simulate import BaseMotion, rhs_function, simulate, sweep
from fsms.simulate import _backend as be


@cache
def model(name, modes=None):
    p = load_params(name)
    return build_model(p.with_model(n_modes=modes) if modes else p)


@pytest.mark.parametrize("name, modes", [("table1", None), ("two-link", 2), ("paper", None),
                                         ("paper-eq17", None)])
def test_compiled_rhs_equals_the_model_accelerations(name, modes):
    """The kernels' flat model functions and in-place solve against NumericModel's
    generated functions (executed as Python) and numpy.linalg.solve."""
    m = model(name, modes)
    rng = np.random.default_rng(3)
    nl = m.n_links
    base = BaseMotion(slew=sweep(0.7, 0.3, 2.0, 5.0), radial=sweep(0.05, 0.2, 1.0, 5.0)) \
        if m.has_base_motion else None
    torque = [sweep(0.2, 1.0, 4.0, 5.0, phase=0.4 + j) for j in range(nl)]
    f = rhs_function(m, torque=torque if nl > 1 else torque[0], base=base)
    for _ in range(20):
        t = float(rng.uniform(0.1, 4.9))
        x = rng.normal(size=2 * m.n) * np.r_[np.ones(nl), 0.02 * np.ones(m.n_modes),
                                              np.ones(nl), 0.5 * np.ones(m.n_modes)]
        u = np.array([s(t) for s in torque])
        b = None
        if base is not None:
            r, rd, rdd = base.radial.derivatives(t)
            _, thd, thdd = base.slew.derivatives(t)
            b = np.array([m.base_at_rest[0] + r, rd, rdd, thd, thdd])
        ref = np.concatenate([x[m.n:], m.accelerations(x[:m.n], x[m.n:], u, b)])
        np.testing.assert_allclose(f(t, x), ref, rtol=1e-11, atol=1e-11 * np.max(np.abs(ref)))


@pytest.mark.parametrize("joints", ["free", "locked"])
def test_jacobian_at_rest_is_the_linear_state_matrix(joints):
    """At rest the velocity terms vanish to first order: df/dx = [[0, I], [-M^-1 K,
    -M^-1 D]] with M from fsms.linear.linearize (locked: on the beam's coordinates only)."""
    m = model("table1")
    n, nl = m.n, m.n_links
    rng = np.random.default_rng(5)
    G = rng.normal(size=(n, n))
    D = 0.01 * G @ G.T  # any damping matrix
    f = rhs_function(m, joints=joints, damping=D)
    J = f.jacobian(0.0, np.zeros(2 * n))
    lin = linearize(m, None, joints)
    keep = list(range(n)) if joints == "free" else list(range(nl, n))
    k = len(keep)
    Dk = D[np.ix_(keep, keep)]
    A = np.block([[np.zeros((k, k)), np.eye(k)],
                  [-np.linalg.solve(lin.M, lin.K), -np.linalg.solve(lin.M, Dk)]])
    rows = keep + [n + i for i in keep]
    np.testing.assert_allclose(J[np.ix_(rows, rows)], A, rtol=1e-5,
                               atol=1e-7 * np.abs(A).max())
    if joints == "locked":  # the locked joint neither moves nor accelerates
        np.testing.assert_array_equal(J[[0, n], :], 0.0)


def test_kernels_are_cached_as_module_files():
    m = model("table1")
    mod = be.kernels(m)
    path = mod.__file__
    assert os.path.dirname(path) == str(modules.jit_dir())
    assert os.path.isfile(path)
    if backend.available():
        cached = os.listdir(os.path.join(os.path.dirname(path), "__pycache__"))
        stem = os.path.splitext(os.path.basename(path))[0]
        assert any(f.startswith(stem) and f.endswith(".nbi") for f in cached)


_FALLBACK = r"""
import json, sys
{block}
import numpy as np
from fsms import build_model, load_params
from fsms.jit import backend as jit
from fsms.simulate import simulate, sweep, tip_deflection
m = build_model(load_params("table1").with_model(n_modes=2))
res = simulate(m, 0.05, x0=tip_deflection(m, 0.01), torque=sweep(0.01, 1, 5, 0.05),
               rtol=1e-8, dt=1e-2)
print(json.dumps({{"backend": jit.backend(), "x": res.x.tolist(), "status": res.status}}))
"""


@pytest.mark.parametrize("how", ["import numba fails", "FSMS_JIT=0"])
def test_runs_without_numba(tmp_path, how):
    m = model("table1", 2)
    from fsms.simulate import tip_deflection

    ref = simulate(m, 0.05, x0=tip_deflection(m, 0.01), torque=sweep(0.01, 1, 5, 0.05),
                   rtol=1e-8, dt=1e-2)
    env = dict(os.environ)
    block = ""
    if how == "FSMS_JIT=0":
        env["FSMS_JIT"] = "0"
    else:
        block = "sys.modules['numba'] = None  # any 'import numba' now raises ImportError"
    env["FSMS_CACHE_DIR"] = str(tmp_path)  # also: a fresh cache
    out = subprocess.run([sys.executable, "-c", _FALLBACK.format(block=block)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["backend"] == "python" and data["status"] == "success"
    # the same algorithm; the compiled code contracts a*b+c to FMA, so rounding (and with
    # it the step sizes) differ: agreement to the integration tolerance, not to the last bit
    np.testing.assert_allclose(np.array(data["x"]), ref.x, rtol=0,
                               atol=1e-6 * np.max(np.abs(ref.x)))


def test_modal_damping_gives_each_locked_mode_its_ratio():
    """The eigenvalues of the locked-arm state matrix with D = modal_damping(zeta) have
    exactly the requested ratios; one ratio for all reproduces beam.damping_ratio."""
    from fsms.params import replace_beam
    from fsms.simulate import modal_damping

    m = model("table1")
    zeta = np.array([0.01, 0.02, 0.05, 0.1])
    D = modal_damping(m, zeta)[1:, 1:]
    M = m.mass_matrix(np.zeros(m.n))[1:, 1:]
    K = np.asarray(m.K)[1:, 1:]
    k = M.shape[0]
    A = np.block([[np.zeros((k, k)), np.eye(k)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    ev = np.linalg.eigvals(A)
    ev = ev[ev.imag > 0]
    ev = ev[np.argsort(np.abs(ev))]
    np.testing.assert_allclose(-ev.real / np.abs(ev), zeta, rtol=1e-9)
    rig = build_model(replace_beam(load_params("table1"), damping_ratio=0.03))
    np.testing.assert_allclose(modal_damping(rig, 0.03), rig.D, rtol=1e-12, atol=1e-15)


def test_rhs_function_variants_and_checks():
    m = model("table1")
    f = rhs_function(m)
    x = np.linspace(-0.01, 0.02, 2 * m.n)
    out = np.empty(2 * m.n)
    f.into(0.0, x, out)
    np.testing.assert_array_equal(out, f(0.0, x))
    with pytest.raises(ValueError, match="wrong size"):
        f(0.0, x[:-1])
    with pytest.raises(ValueError, match="2 n entries"):
        f.into(0.0, x, out[:-1])
    with pytest.raises(ValueError, match="Python callables"):
        rhs_function(m, torque=lambda t: 0.0)
