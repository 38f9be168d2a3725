"""Validation metrics and residual tests (fsms.identify.validate) against known sequences."""

import math

import numpy as np
import pytest
import scipy.signal as sg

from fsms.errors import InputError
from fsms.identify import (
    cross_correlation_test,
    fit_oe,
    nrmse_percent,
    simulation_fit,
    validate_model,
    whiteness_test,
)
from fsms.identify.validate import steady_state_fit

N = 2000


def test_nrmse_percent_definition():
    y = np.sin(np.arange(100) / 5.0) + 0.3
    assert nrmse_percent(y, y) == 100.0
    assert nrmse_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)
    half = y.mean() + 0.5 * (y - y.mean())
    assert nrmse_percent(y, half) == pytest.approx(50.0)
    with pytest.raises(InputError, match="constant"):
        nrmse_percent(np.ones(10), np.zeros(10))


def test_whiteness_of_white_noise_holds_at_its_level():
    outside, rejected = 0, 0
    for seed in range(200):
        w = whiteness_test(np.random.default_rng(seed).standard_normal(N))
        outside += w["n_outside"]
        rejected += not w["white"]
    # each lag leaves its 99 % bound with probability 1 %: 5000 lags
    assert 0.005 < outside / (200 * 25) < 0.016
    assert rejected / 200 < 0.08


def test_whiteness_rejects_coloured_residuals_and_measures_their_correlation():
    for seed in range(20):
        e = sg.lfilter([1.0], [1.0, -0.3], np.random.default_rng(seed).standard_normal(N))
        w = whiteness_test(e)
        assert not w["white"] and w["p_value"] < 1e-6
        # AR(1): rho(k) = 0.3**k
        assert w["r"][0] == pytest.approx(0.3, abs=3 / math.sqrt(N))
        assert w["r"][1] == pytest.approx(0.09, abs=3 / math.sqrt(N))


def test_cross_correlation_detects_a_delayed_input_in_the_residuals():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(N)
    e = rng.standard_normal(N)
    assert cross_correlation_test(u, e)["independent"]
    e2 = e + 0.3 * np.concatenate([np.zeros(3), u[:-3]])
    x = cross_correlation_test(u, e2)
    assert not x["independent"]
    k = x["lags"].index(3)
    assert x["r"][k] == pytest.approx(0.3 / math.sqrt(1.09), abs=3 / math.sqrt(N))


def test_cross_correlation_bound_holds_for_coloured_input_and_residuals():
    # independent AR(0.9) sequences: the plain 1/sqrt(N) bound is far too tight, the
    # sum r_uu r_ee one holds its level
    outside, naive = 0, 0
    for seed in range(100):
        rng = np.random.default_rng(1000 + seed)
        u = sg.lfilter([1.0], [1.0, -0.9], rng.standard_normal(N))
        e = sg.lfilter([1.0], [1.0, -0.9], rng.standard_normal(N))
        x = cross_correlation_test(u, e)
        outside += x["n_outside"]
        naive += int(np.sum(np.abs(x["r"]) > 2.5758 / math.sqrt(N)))
    lags = 100 * 51
    assert outside / lags < 0.03
    assert naive / lags > 0.2


def test_steady_state_of_a_discrete_model_equals_simulate_tf_periodic():
    rng = np.random.default_rng(2)
    b, a = [0.0, 0.02, 0.015], [1.0, -1.8, 0.9]
    u = rng.standard_normal(512)
    y = np.fft.irfft(np.fft.rfft(u) * sg.freqz(b, a, worN=2 * np.pi * np.fft.rfftfreq(512))[1],
                     512)
    fit = fit_oe(u, sg.lfilter(b, a, u), 1.0, 2, 2, discrete=True)
    ss, ym = steady_state_fit(fit, u, y, 1.0)
    ref, ym_ref = simulation_fit(fit, u, y, 1.0, periodic=True)
    assert ss == pytest.approx(ref, abs=1e-9) and ym == pytest.approx(ym_ref, abs=1e-9)
    assert ss > 99.999


def test_validate_model_from_rest_names_its_metric():
    rng = np.random.default_rng(3)
    b, a = [0.0, 0.02, 0.015], [1.0, -1.8, 0.9]
    u = rng.standard_normal(600)
    y = sg.lfilter(b, a, u)
    fit = fit_oe(u, y, 1.0, 2, 2, discrete=True)
    v = validate_model(fit, u, y, 1.0, initial_state="zero")
    assert v.metric == "NRMSE fit of the simulated output from rest"
    assert v.fit_percent > 99.999 and v.to_dict()["whiteness"]["level"] == 0.99
    with pytest.raises(InputError, match="initial_state"):
        validate_model(fit, u, y, 1.0, initial_state="guess")
