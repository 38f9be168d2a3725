"""The uncertainty core (fsms.identify.uncertainty) against exact references: linear least
squares, whose covariance, sandwich and delete-a-group jackknife have closed forms."""

import math

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.stats import norm

from fsms.identify.frf_error import SegmentGroups
from fsms.identify.modal import Mode, format_interval
from fsms.identify.uncertainty import (
    Block,
    SearchSpace,
    conditioned_covariance,
    critical_value,
    group_residuals,
    interval,
    jackknife_covariance,
    jackknife_steps,
    lsq_covariance,
    normal_covariance,
    sandwich,
)

RNG = np.random.default_rng(17)


def design(n=60, p=3):
    t = np.linspace(0, 1, n)
    return np.column_stack([np.ones(n), t, np.sin(3 * t)])[:, :p]


def test_plain_and_sandwich_covariance_equal_the_linear_formula():
    X = design()
    exact = np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(conditioned_covariance(X).cov, exact, rtol=1e-10)
    np.testing.assert_allclose(conditioned_covariance(X, X.T @ X).cov, exact, rtol=1e-10)
    np.testing.assert_allclose(normal_covariance(X, X.T @ X), exact, rtol=1e-10)
    # heteroscedastic errors with variances v: (X'X)^-1 X' diag(v) X (X'X)^-1
    v = RNG.uniform(0.5, 2.0, X.shape[0])
    ref = exact @ (X.T * v) @ X @ exact
    np.testing.assert_allclose(conditioned_covariance(X, (X.T * v) @ X).cov, ref, rtol=1e-10)


def test_sandwich_band_correlation_is_j_r_j():
    """Residuals stacked [re(K); im(K)], each half with correlation rho_j at lag j: the
    middle matrix is J' R J with R block-diagonal Toeplitz (an independent dense build)."""
    K, p = 40, 3
    J = RNG.standard_normal((2 * K, p))
    rho = (0.5, 0.125)
    v = RNG.uniform(0.5, 2.0, K)
    T = toeplitz(np.r_[1.0, rho, np.zeros(K - 3)])
    R = np.zeros((2 * K, 2 * K))
    R[:K, :K] = R[K:, K:] = T
    s = np.sqrt(np.r_[v, v])
    R = s[:, None] * R * s[None, :]
    np.testing.assert_allclose(sandwich(J, rho, K, v), J.T @ R @ J, rtol=1e-12)
    # two blocks in lsq_covariance: the sum of the blocks' middle matrices
    J2 = RNG.standard_normal((2 * K, p))
    cond = lsq_covariance(np.vstack([J, J2]), [Block(K, rho, v), Block(K, ())], 2.0)
    A = np.vstack([J, J2])
    P = np.linalg.inv(A.T @ A)
    ref = 2.0 * P @ (J.T @ R @ J + J2.T @ J2) @ P
    np.testing.assert_allclose(cond.cov, ref, rtol=1e-10)


def test_jackknife_of_replicated_linear_least_squares_is_the_mean_covariance():
    """G replicate records y_g = X b + e_g, fit to their mean.  The delete-a-group
    estimates are exact re-fits (the model is linear), and the jackknife covariance equals
    X^+ (S / G) X^+' with S the replicates' sample covariance -- an algebraic identity."""
    X = design()
    G = 8
    Y = X @ [1.0, -2.0, 0.5] + 0.1 * RNG.standard_normal((G, X.shape[0]))
    b = np.linalg.lstsq(X, Y.mean(0), rcond=None)[0]
    # residuals of the full fit against each delete-a-group mean
    ybar_del = (Y.sum(0) - Y) / (G - 1)
    R = X @ b - ybar_del
    steps = jackknife_steps(X, R)
    refits = np.array([np.linalg.lstsq(X, yd, rcond=None)[0] for yd in ybar_del])
    np.testing.assert_allclose(b + steps, refits, rtol=1e-10, atol=1e-12)
    Xp = np.linalg.pinv(X)
    ref = Xp @ (np.cov(Y.T) / G) @ Xp.T
    np.testing.assert_allclose(jackknife_covariance(steps), ref, rtol=1e-9)


def test_group_residuals_are_delete_a_group_h1_estimates():
    """H1 of all groups but g is sum Gxy / sum Gxx over the others: with unit Gxx the
    mean of the other groups' cross spectra (exact)."""
    n_g, K = 5, 7
    f = np.linspace(1, 7, K)
    gxy = RNG.standard_normal((n_g, 1, K)) + 1j * RNG.standard_normal((n_g, 1, K))
    groups = SegmentGroups(counts=np.ones(n_g), Gxx=np.ones((n_g, K)), Gyy=np.ones((n_g, 1, K)),
                           Gxy=gxy, f=f, estimator="H1")
    G = np.full(K, 0.3 + 0.1j)
    sig = np.linspace(1, 2, K)
    R = group_residuals(groups, f, 0, G, sig, math.sqrt(2))
    for g in range(n_g):
        Hg = (gxy[:, 0].sum(0) - gxy[g, 0]) / (n_g - 1)
        e = (G - Hg) / sig * math.sqrt(2)
        np.testing.assert_allclose(R[g], np.r_[e.real, e.imag], rtol=1e-12)
    with pytest.raises(ValueError, match="do not match its segment groups"):
        group_residuals(groups, f + 0.5, 0, G, sig)


def test_unresolved_direction_is_flagged_not_inverted():
    X = design()
    J = np.column_stack([X, X[:, 1] * (1 + 1e-12)])  # two columns the data cannot separate
    c = conditioned_covariance(J)
    assert c.unbounded[1] and c.unbounded[3] and not c.unbounded[0]
    assert c.cov[1, 1] > 1e10 * c.cov[0, 0]
    # the resolved parameters keep their covariance in the model whose columns 1 and 3
    # are one (their sum is what the data fix)
    np.testing.assert_allclose(c.cov[np.ix_([0, 2], [0, 2])],
                               np.linalg.inv(X.T @ X)[np.ix_([0, 2], [0, 2])], rtol=1e-6)


def test_one_interval_convention():
    z = critical_value(0.9)
    assert z == pytest.approx(norm.ppf(0.95))
    assert critical_value(0.9, 7) > z  # Student t
    lo, hi = interval(2.0, 0.1, z)  # positive: symmetric in log
    assert math.log(2.0) - math.log(lo) == pytest.approx(math.log(hi) - math.log(2.0))
    assert math.log(hi / 2.0) == pytest.approx(z * 0.1 / 2.0)
    assert interval(-2.0, 0.1, z) == pytest.approx((-2 - z * 0.1, -2 + z * 0.1))
    assert interval(2.0, 0.1, z, log=False) == pytest.approx((2 - z * 0.1, 2 + z * 0.1))
    assert interval(2.0, math.inf, z) == (0.0, math.inf)
    lo, hi = interval(np.array([1.0, -1.0]), np.array([0.5, 0.5]), z, np.array([True, True]))
    assert lo[0] > 0 and lo[1] == pytest.approx(-1 - z * 0.5)
    # to first order (sd << x) the two conventions agree
    lo, hi = interval(2.0, 1e-4, z)
    assert (lo, hi) == pytest.approx((2 - z * 1e-4, 2 + z * 1e-4), rel=1e-8)


def test_search_space_round_trip():
    x0 = np.array([2.0, -1.0, 0.5])
    sp = SearchSpace(x0, np.array([1e-3, -5.0, -1.0]), np.array([10.0, 5.0, 1.0]))
    assert sp.logp.tolist() == [True, False, False]
    th = np.array([3.0, 0.5, -0.2])
    np.testing.assert_allclose(sp.theta(sp.to_q(th)), th, rtol=1e-14)
    h = 1e-6
    q = sp.to_q(th)
    num = (sp.theta(q + h) - sp.theta(q - h)) / (2 * h)
    np.testing.assert_allclose(sp.dtheta(q), num, rtol=1e-8)


def test_mode_flags_and_intervals():
    ok = Mode(2 * math.pi * 2.0, 0.02, 2 * math.pi * 1e-3, 1e-3)
    assert not ok.spurious and ok.flags == ()
    lo, hi = ok.f_ci
    assert lo > 0 and math.log(hi / 2.0) == pytest.approx(math.log(2.0 / lo))
    bound = Mode(2 * math.pi * 2.0, 2.7e-9, 2 * math.pi * 1e-3, 1e-10)
    assert bound.spurious and "stability bound" in bound.flags[0]
    wide = Mode(2 * math.pi * 2.0, 0.02, 2 * math.pi * 1e-3, 0.05)
    d = wide.to_dict()
    assert wide.spurious and d["spurious"] and d["zeta_ci"] == [None, None]
    assert d["f_ci"][0] is not None
    assert format_interval(d["zeta_ci"]) == "unbounded"
    assert format_interval(d["f_ci"], ".3g") == f"{d['f_ci'][0]:.3g} .. {d['f_ci'][1]:.3g}"
    unknown = Mode(2 * math.pi * 2.0, 0.02)  # no uncertainty: unknown, not unbounded
    assert not unknown.spurious
