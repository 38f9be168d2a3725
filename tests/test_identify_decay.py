"""Free-decay damping (acceptance 4): zeta = 0.018 and 0.038 within 5 % at 20 dB SNR."""

import sys
from pathlib import Path

import numpy as np
import pytest

from fsms.errors import DataError
from fsms.identify import damping_from_decay, detect_decay_start

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_damping_cli import FS, decay  # noqa: E402


@pytest.mark.parametrize("zeta", [0.018, 0.038])
@pytest.mark.parametrize("method", ["logdec", "hilbert", "nls", "pencil"])
def test_paper_damping_within_5_percent(zeta, method):
    for seed in range(5):
        res = damping_from_decay(decay([(1.0, 2.0, zeta)], seed=seed), FS, method=method)
        m = res.modes[0]
        assert m.zeta == pytest.approx(zeta, rel=0.05), (seed, m.zeta)
        assert m.f_hz == pytest.approx(2.0 * np.sqrt(1), rel=0.005)
        lo, hi = m.zeta_ci
        assert lo < m.zeta < hi


def test_decay_start_and_stop():
    x = decay([(1.0, 2.0, 0.018)], pre=1.5)
    start, stop, noise = detect_decay_start(x, FS)
    assert 1.5 * FS <= start <= 1.5 * FS + FS / 2 / 2  # first extreme within a quarter period
    # the envelope exp(-zeta w t) reaches 5 x noise at t = ln(1/(5 noise)) / (zeta w)
    t_end = np.log(1 / (5 * noise)) / (0.018 * 2 * np.pi * 2.0)
    assert stop / FS - 1.5 == pytest.approx(t_end, rel=0.15)
    assert noise == pytest.approx(np.std(x[: int(1.4 * FS)]), rel=0.1)


def test_two_close_modes_separated_by_pencil():
    x = decay([(1.0, 2.0, 0.018), (0.7, 2.3, 0.03)], T=30.0)
    res = damping_from_decay(x, FS, method="pencil", n_modes=2)
    (m1, m2) = res.modes
    assert m1.f_hz == pytest.approx(2.0 * np.sqrt(1 - 0.018**2) / np.sqrt(1 - 0.018**2),
                                    rel=0.002)
    assert m2.f_hz == pytest.approx(2.3, rel=0.002)
    assert m1.zeta == pytest.approx(0.018, rel=0.05)
    assert m2.zeta == pytest.approx(0.03, rel=0.05)


def test_single_mode_methods_refuse_two_modes_and_warn_on_nonconvergence():
    x = decay([(1.0, 2.0, 0.018)])
    with pytest.raises(ValueError, match="single-mode"):
        damping_from_decay(x, FS, method="logdec", n_modes=2)
    with pytest.warns(RuntimeWarning, match="did not converge"):
        damping_from_decay(x, FS, method="nls", max_nfev=1)


@pytest.mark.parametrize("x, fragment", [
    (np.zeros(100), "constant"),
    (np.r_[np.ones(50), np.nan], "NaN"),
    (np.ones(5), "at least 16 samples"),
])
def test_bad_decay_input(x, fragment):
    with pytest.raises(ValueError, match=fragment):
        damping_from_decay(x, FS)


def _forced_noise(seed, f=2.0, zeta=0.018, T=20.0):
    """The stationary response of the same 2 Hz mode driven by white noise (no impulse,
    no release): the oscillator's exact discretisation (impulse invariance) of a white
    force, after a settling time of many decay times."""
    rng = np.random.default_rng(seed)
    wn, dt = 2 * np.pi * f, 1 / FS
    r, wd = np.exp(-zeta * wn * dt), wn * np.sqrt(1 - zeta**2)
    a1, a2 = 2 * r * np.cos(wd * dt), -r * r
    n_settle = int(10 / (zeta * wn) * FS)
    e = rng.standard_normal(n_settle + int(T * FS))
    x = np.zeros_like(e)
    for k in range(2, x.size):
        x[k] = a1 * x[k - 1] + a2 * x[k - 2] + e[k]
    return x[n_settle:]


@pytest.mark.parametrize("method", ["logdec", "hilbert", "nls", "pencil"])
def test_forced_noise_is_not_a_free_decay(method):
    """A random (forced) response has the mode's frequency but no decay: every method used
    to return a confident zeta for it (Hilbert -0.0034 with an all-negative interval)."""
    for seed in range(5):
        with pytest.raises(DataError, match="not a free decay"):
            damping_from_decay(_forced_noise(seed), FS, method=method)
    # the free decay of the same mode still passes (the test above, and here)
    assert damping_from_decay(decay([(1.0, 2.0, 0.018)]), FS, method=method).modes


@pytest.mark.parametrize("n", [1, 2, 7, 64, 1001])
def test_analytic_signal_is_scipys_hilbert(n):
    """The decay fits' own analytic signal equals scipy.signal.hilbert (even, odd, tiny)."""
    from scipy.signal import hilbert

    from fsms.identify.decay import _analytic

    x = np.random.default_rng(n).standard_normal(n)
    np.testing.assert_allclose(_analytic(x), hilbert(x), rtol=0, atol=1e-12)
