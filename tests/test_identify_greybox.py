"""Grey-box fit of an analytic 2-DOF model's physical parameters to two FRFs."""

import control as ct
import numpy as np
import pytest

from fsms.identify import FRF, fit_greybox

TRUE = np.array([1.0, 0.5, 4000.0, 1500.0, 2.0, 0.8])  # m1, m2 [kg], k1, k2 [N/m], c1, c2


def two_dof(th):
    """Chain ground-k1,c1-m1-k2,c2-m2, force on m2; outputs x1, x2 (python-control ss)."""
    m1, m2, k1, k2, c1, c2 = th
    Mi = np.diag([1 / m1, 1 / m2])
    K = np.array([[k1 + k2, -k2], [-k2, k2]])
    C = np.array([[c1 + c2, -c2], [-c2, c2]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((2, 1)), Mi @ [[0.0], [1.0]]])
    return ct.ss(A, B, np.hstack([np.eye(2), np.zeros((2, 2))]), 0)


def exact_H(th, w):
    """Independent: solve (K - w^2 M + i w C) X = F per line."""
    m1, m2, k1, k2, c1, c2 = th
    out = []
    for wi in w:
        Z = (np.array([[k1 + k2, -k2], [-k2, k2]]) - wi**2 * np.diag([m1, m2])
             + 1j * wi * np.array([[c1 + c2, -c2], [-c2, c2]]))
        out.append(np.linalg.solve(Z, [0, 1]))
    return np.array(out).T


def test_recovers_parameters_with_intervals():
    f = np.linspace(0.5, 30, 250)
    H = exact_H(TRUE, 2 * np.pi * f)
    sd = 0.02 * np.abs(H).mean(axis=1, keepdims=True) * np.ones_like(f)
    rng = np.random.default_rng(1)
    Hn = H + sd / np.sqrt(2) * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    frf = FRF(f, Hn, np.ones(H.shape), sd**2, fs=100.0, n_averages=10, output_names=("x1", "x2"))
    x0 = TRUE * np.array([1.2, 0.8, 1.3, 0.7, 2.0, 0.5])
    res = fit_greybox(two_dof, frf, x0, bounds=(np.full(6, 1e-6), np.full(6, 1e9)),
                      names=["m1", "m2", "k1", "k2", "c1", "c2"])
    assert res.converged
    np.testing.assert_allclose(res.params, TRUE, rtol=0.02)
    z = np.abs(res.params - TRUE) / res.std
    assert np.all(z < 4)  # within 4 sd (chance of failure ~ 4e-4)
    assert res.chi2_reduced == pytest.approx(1.0, abs=0.15)  # the stated noise is recovered
    assert min(res.fit_percent) > 95


def test_greybox_warns_and_checks_shapes():
    f = np.linspace(0.5, 30, 60)
    H = exact_H(TRUE, 2 * np.pi * f)
    frf = FRF(f, H, np.ones(H.shape), np.full(H.shape, 1e-8), fs=100.0, n_averages=10)
    with pytest.warns(RuntimeWarning, match="did not converge"):
        fit_greybox(two_dof, frf, TRUE * 1.5, bounds=(np.full(6, 1e-6), np.full(6, 1e9)),
                    max_nfev=2)
    with pytest.raises(ValueError, match="returned 1 responses; expected 2"):
        fit_greybox(lambda th: two_dof(th)[0, 0], frf, TRUE)
    with pytest.raises(ValueError, match="inside bounds"):
        fit_greybox(two_dof, frf, TRUE, bounds=(np.full(6, 10.0), np.full(6, 1e9)))
