"""Input signals against closed forms differentiated by SymPy, numpy and scipy."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.interpolate import CubicSpline
from scipy.signal import welch

from fsms.simulate import constant, random_signal, rest_to_rest, sweep, table

t_sym = sp.Symbol("t", real=True)


def _closed_form(expr, ts):
    """Value and first two derivatives of a SymPy expression of t at the times ts."""
    fs = [sp.lambdify(t_sym, sp.diff(expr, t_sym, k), "numpy") for k in range(3)]
    return [np.broadcast_to(np.asarray(f(ts), float), ts.shape) for f in fs]


@pytest.mark.parametrize("profile", ["quintic", "cycloidal"])
def test_rest_to_rest_profile_and_derivatives(profile):
    t0, T, A = 0.3, 1.7, -0.8
    tau = (t_sym - t0) / T
    s = (10 * tau**3 - 15 * tau**4 + 6 * tau**5 if profile == "quintic"
         else tau - sp.sin(2 * sp.pi * tau) / (2 * sp.pi))
    ts = np.linspace(t0 + 1e-6, t0 + T - 1e-6, 301)
    v, d1, d2 = rest_to_rest(A, T, t0, profile=profile).derivatives(ts)
    for got, ref in zip((v, d1, d2), _closed_form(A * s, ts)):
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    sig = rest_to_rest(A, T, t0, profile=profile)
    before, after = sig.derivatives(np.array([0.0, t0])), sig.derivatives(np.array([t0 + T, 9]))
    np.testing.assert_array_equal(np.vstack(before), 0.0)
    np.testing.assert_allclose(after[0], A)
    np.testing.assert_allclose(np.vstack(after[1:]), 0.0, atol=1e-12)


@pytest.mark.parametrize("method", ["linear", "log"])
@pytest.mark.parametrize("ramp", [0.0, 0.4])
def test_sweep_and_derivatives(method, ramp):
    t0, T, A, f0, f1, ph = 0.2, 3.0, 1.5, 0.5, 12.0, 0.3
    tau = t_sym - t0
    if method == "linear":
        phi = ph + 2 * sp.pi * (f0 * tau + (f1 - f0) * tau**2 / (2 * T))
    else:
        k = sp.Float(f1 / f0)
        phi = ph + 2 * sp.pi * f0 * T * (k ** (tau / T) - 1) / sp.log(k)
    ts_in = np.linspace(t0 + ramp + 1e-6, t0 + T - ramp - 1e-6, 401)
    sig = sweep(A, f0, f1, T, t0, method=method, ramp=ramp, phase=ph)
    got = sig.derivatives(ts_in)
    for g, ref in zip(got, _closed_form(A * sp.sin(phi), ts_in)):
        np.testing.assert_allclose(g, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))
    if ramp:
        w = (1 - sp.cos(sp.pi * tau / ramp)) / 2
        ts_r = np.linspace(t0 + 1e-6, t0 + ramp - 1e-6, 101)
        for g, ref in zip(sig.derivatives(ts_r), _closed_form(A * w * sp.sin(phi), ts_r)):
            np.testing.assert_allclose(g, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))
        # fades to zero with its derivatives at both ends
        ends = np.vstack(sig.derivatives(np.array([t0, t0 + T])))
        assert np.max(np.abs(ends[:2])) < 1e-12
    np.testing.assert_array_equal(sig(np.array([t0 - 0.1, t0 + T + 0.1])), 0.0)


def test_tables_interpolate_like_numpy_and_scipy():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.01, 0.1, 40))
    v = rng.standard_normal(40)
    q = np.linspace(t[0] - 0.5, t[-1] + 0.5, 2001)
    zoh = table(t, v, "zoh")(q)
    idx = np.clip(np.searchsorted(t, q, side="right") - 1, 0, None)
    np.testing.assert_array_equal(zoh, v[idx])
    np.testing.assert_allclose(table(t, v, "linear")(q), np.interp(q, t, v), rtol=1e-13,
                               atol=1e-13)
    inside = q[(q >= t[0]) & (q <= t[-1])]
    cs = CubicSpline(t, v)
    got = table(t, v, "cubic").derivatives(inside)
    for k in range(3):
        np.testing.assert_allclose(got[k], cs(inside, k), rtol=1e-10, atol=1e-10)
    assert table(t, v, "cubic")(np.array([t[-1] + 1.0]))[0] == pytest.approx(v[-1])


def test_signals_add_and_scale():
    a = sweep(1.0, 1.0, 3.0, 2.0)
    b = rest_to_rest(0.5, 1.0, 0.5)
    c = a + 2.0 * b - constant(0.1)
    ts = np.linspace(0, 2.5, 77)
    for k in range(3):
        np.testing.assert_allclose(c.derivatives(ts)[k],
                                   a.derivatives(ts)[k] + 2 * b.derivatives(ts)[k]
                                   - (0.1 if k == 0 else 0.0), rtol=1e-13, atol=1e-13)
    assert "sweep" in c.describe() and "rest-to-rest" in c.describe()
    np.testing.assert_allclose(c.breakpoints(), [0.0, 0.5, 1.5, 2.0])


def test_random_signal_is_band_limited_seeded_and_scaled():
    fs = 1000.0
    sig = random_signal(0.3, (5.0, 40.0), 20.0, fs, seed=7)
    t = np.arange(0, 20.0, 1 / fs)
    v = sig(t)
    assert np.sqrt(np.mean(v**2)) == pytest.approx(0.3, rel=1e-3)
    f, p = welch(v, fs, nperseg=4096)
    band = (f >= 4.0) & (f <= 45.0)
    assert p[band].sum() / p.sum() > 0.99
    np.testing.assert_array_equal(random_signal(0.3, (5.0, 40.0), 20.0, fs, seed=7)(t), v)
    assert not np.array_equal(random_signal(0.3, (5.0, 40.0), 20.0, fs, seed=8)(t), v)
    smooth = random_signal(0.01, (0.0, 10.0), 5.0, 200.0, interp="cubic", ramp=0.5)
    ends = np.vstack(smooth.derivatives(np.array([0.0, 5.0])))
    assert np.max(np.abs(ends[0])) < 1e-12  # faded in and out


@pytest.mark.parametrize("call, message", [
    (lambda: table([0, 0.2, 0.1], [1, 2, 3]), "times must increase strictly; sample 2"),
    (lambda: table([0, 0.1], [1, float("nan")]), "value 1 .* is not finite"),
    (lambda: table([0, 0.1], [1]), "different lengths"),
    (lambda: table([0, 1], [1, 2], "spline"), "interp must be one of"),
    (lambda: rest_to_rest(1.0, -1.0), "duration must be > 0"),
    (lambda: sweep(1.0, 0.0, 5.0, 1.0), "f0_hz must be > 0"),
    (lambda: sweep(1.0, 1.0, 5.0, 1.0, ramp=0.6), "ramp must be between"),
    (lambda: random_signal(1.0, (10.0, 600.0), 1.0, 1000.0), "f_hi < fs/2"),
])
def test_bad_signal_parameters(call, message):
    with pytest.raises(ValueError, match=message):
        call()
