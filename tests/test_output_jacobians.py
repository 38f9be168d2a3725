"""Symbolic output Jacobians (fsms.model.codegen) against an independent complex-step
derivative and against the finite-difference linearisation they replace (issue 14,
acceptance 4)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import sympy as sp

from fsms import build_model, load_params
from fsms.lti import statespace as lti_plant


@cache
def _model(name="table1"):
    return build_model(load_params(name))


@cache
def _complex_outputs(name="table1"):
    """The outputs of the symbolic model as a numpy function (lambdify, not fsms's
    generator), so it evaluates at complex arguments."""
    m = _model(name)
    sm = m.symbolic
    exprs = [sm.outputs[k] for k in m.output_names]
    f = sp.lambdify([sm.q, sm.qd, sm.qdd, sm.base, sm.params], exprs, modules="numpy")
    return lambda q, qd, qdd: np.array(
        [np.broadcast_to(v, ()) for v in f(q, qd, qdd, m.base_at_rest.astype(complex),
                                            m.p.astype(complex))], dtype=complex)


def _complex_step(name, q0, qd0, qdd0):
    """d y / d [q, qd, qdd] by the complex step: Im y(x + i h e_j) / h, no cancellation."""
    m = _model(name)
    f = _complex_outputs(name)
    n = m.n
    h = 1e-30
    x = np.concatenate([q0, qd0, qdd0]).astype(complex)
    cols = []
    for j in range(3 * n):
        xj = x.copy()
        xj[j] += 1j * h
        cols.append(f(xj[:n], xj[n:2 * n], xj[2 * n:]).imag / h)
    return np.array(cols).T


def _fd_rows(model, q0, names, base=None):
    """The previous output rows (now fsms.lti.statespace.output_rows): central differences,
    h = 1e-3
    (``base``: the steady base state, as fsms.linear passes it about a spin)."""
    n = model.n
    h = 1e-3
    Cs = {k: np.zeros((len(names), n)) for k in ("q", "qd", "qdd")}
    z = np.zeros(n)
    for which in ("q", "qd", "qdd"):
        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            args_p = {"q": q0.copy(), "qd": z.copy(), "qdd": z.copy()}
            args_m = {"q": q0.copy(), "qd": z.copy(), "qdd": z.copy()}
            args_p[which] = args_p[which] + e
            args_m[which] = args_m[which] - e
            yp = model.outputs(args_p["q"], args_p["qd"], args_p["qdd"], base)
            ym = model.outputs(args_m["q"], args_m["qd"], args_m["qdd"], base)
            for i, name in enumerate(names):
                Cs[which][i, j] = (yp[name] - ym[name]) / (2 * h)
    return Cs["q"], Cs["qd"], Cs["qdd"]


def _q0(m, angle):
    return np.concatenate([[angle], np.zeros(m.n_modes)])


@pytest.mark.parametrize("angle", [0.0, np.pi / 3])
def test_jacobians_equal_the_complex_step(angle):
    m = _model()
    q0 = _q0(m, angle)
    z = np.zeros(m.n)
    J = m.output_jacobian_matrix(q0)
    ref = _complex_step("table1", q0, z, z)
    scale = np.maximum(np.abs(ref).max(axis=1, keepdims=True), 1e-300)
    assert np.max(np.abs(J - ref) / scale) < 1e-10


@pytest.mark.parametrize("name", ["two-link", "paper-eq17"])
def test_jacobians_equal_the_complex_step_away_from_rest(name):
    """Off rest (qd, qdd != 0) the velocity and acceleration columns carry Coriolis and
    centripetal terms: they too match."""
    m = _model(name)
    rng = np.random.default_rng(11)
    q0 = rng.normal(size=m.n) * np.r_[np.ones(m.n_links), 0.01 * np.ones(m.n_modes)]
    qd0 = rng.normal(size=m.n)
    qdd0 = rng.normal(size=m.n)
    J = m.output_jacobian_matrix(q0, qd0, qdd0)
    ref = _complex_step(name, q0, qd0, qdd0)
    scale = np.maximum(np.abs(ref).max(axis=1, keepdims=True), 1e-300)
    assert np.max(np.abs(J - ref) / scale) < 1e-10
    per = m.output_jacobians(q0, qd0, qdd0)
    for i, k in enumerate(m.output_names):
        np.testing.assert_array_equal(np.concatenate(per[k]), J[i])


@pytest.mark.parametrize("angle", [0.0, np.pi / 3])
def test_linearisation_matches_the_previous_finite_differences(angle, monkeypatch):
    m = _model()
    q0 = _q0(m, angle)
    names = ("tip_displacement", "strain", "tip_acceleration")
    new = lti_plant.output_rows(m, q0, names)
    old = _fd_rows(m, q0, names)
    for a, b in zip(new, old):
        scale = max(np.abs(b).max(), 1e-300)
        assert np.max(np.abs(a - b)) <= 1e-6 * scale
    # and the whole linear plant built on them
    sys_new = lti_plant.plant(m, q0)
    monkeypatch.setattr(lti_plant, "output_rows", _fd_rows)
    sys_old = lti_plant.plant(m, q0)
    for a, b in ((sys_new.C, sys_old.C), (sys_new.D, sys_old.D)):
        scale = np.maximum(np.abs(b).max(axis=1, keepdims=True), 1e-300)
        assert np.max(np.abs(a - b) / scale) <= 1e-6
    np.testing.assert_array_equal(sys_new.A, sys_old.A)
