"""Rational fits: exact recovery, DaISy 96-009, interval coverage (few seeds), warnings."""

import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sg

from fsms.identify import (
    FRF,
    estimate_frf,
    fit_tf,
    frf_from_record,
    paper_structure,
    read_record,
    simulation_fit,
    stabilization,
)

# the DaISy record lives in shared/ beside the repository (as in CI)
DAISY = str(Path(__file__).resolve().parents[2] / "shared" / "data"
            / "daisy-96-009-robot-arm.csv")
needs_daisy = pytest.mark.skipif(not Path(DAISY).is_file(),
                                 reason="shared/data/ (DaISy record) not beside the repo")


def _two_mode(f1=2.0, f2=26.0, z1=0.018, z2=0.018):
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    num = np.polyadd(np.polymul([w1**2], [1, 2 * z2 * w2, w2**2]),
                     np.polymul([0.3 * w2**2], [1, 2 * z1 * w1, w1**2]))
    den = np.polymul([1, 2 * z1 * w1, w1**2], [1, 2 * z2 * w2, w2**2])
    return num, den


def _exact_frf(H, f, fs):
    return FRF(f, H[None, :], np.ones((1, f.size)), np.full((1, f.size), 1e-6), fs, 100.0)


def test_exact_continuous_recovery():
    num, den = _two_mode()
    f = np.linspace(0.2, 60, 800)
    _, H = sg.freqs(num, den, 2 * np.pi * f)
    fit = fit_tf(_exact_frf(H, f, 200.0), 4, 2)
    np.testing.assert_allclose(fit.den, den / den[0], rtol=1e-7)
    np.testing.assert_allclose(fit.num, num / den[0], rtol=1e-7)
    assert [m.f_hz for m in fit.modes] == pytest.approx([2 * np.sqrt(1), 26.0], rel=1e-8)
    assert [m.zeta for m in fit.modes] == pytest.approx([0.018, 0.018], rel=1e-6)
    assert fit.fit_percent > 99.9999


def test_paper_eq13_structure_zero_at_origin():
    # eq. 13 shape: s K a(s) / ([s a(s) + k b(s)] c(s)); exact data, the zero at s = 0 kept
    a, b, c = [1.0, 2.0, 900.0], [1.0, 30.0, 400.0], [1.0, 0.45, 158.0]
    num = np.polymul([5.0, 0.0], a)
    den = np.polymul(np.polyadd(np.polymul([1.0, 0.0], a), np.polymul([50.0], b)), c)
    f = np.linspace(0.1, 20, 600)
    _, H = sg.freqs(num, den, 2 * np.pi * f)
    fit = fit_tf(_exact_frf(H, f, 100.0), **paper_structure("eq13"))
    np.testing.assert_allclose(np.sort_complex(fit.poles), np.sort_complex(np.roots(den)),
                               rtol=1e-6)
    assert fit.num[-1] == 0.0 and len(fit.num) == 4
    assert fit.modes[0].f_hz == pytest.approx(np.sqrt(158.0) / 2 / np.pi, rel=1e-7)
    with pytest.raises(ValueError, match="structure must be one of"):
        paper_structure("eq15")


def test_exact_discrete_recovery_and_delay():
    fs = 100.0
    z = np.exp(np.array([-0.3 + 12.5j, -0.3 - 12.5j, -2 + 60j, -2 - 60j]) / fs)
    den = np.real(np.poly(z))
    num = np.array([0.0, 0.02, 0.05, 0.01])
    f = np.linspace(0.1, 45, 500)
    _, H = sg.freqz(num, den, worN=2 * np.pi * f / fs)
    fit = fit_tf(_exact_frf(H, f, fs), 4, 3, discrete=True)
    np.testing.assert_allclose(np.sort_complex(fit.poles), np.sort_complex(z), atol=1e-9)
    assert fit.modes[0].omega == pytest.approx(abs(-0.3 + 12.5j), rel=1e-8)
    # a pure delay of 7 ms on a continuous second-order system is found
    w = 2 * np.pi * f
    Hc = 400 / ((1j * w) ** 2 + 2 * 0.05 * 20 * 1j * w + 400) * np.exp(-1j * w * 0.007)
    fd = fit_tf(_exact_frf(Hc, f, fs), 2, 0, delay=True)
    assert fd.delay == pytest.approx(0.007, rel=1e-6)


@needs_daisy
def test_daisy_four_poles_two_resonances_fit_90():
    # acceptance 3: DaISy 96-009, one whole period (odd-line excitation), 4-pole model
    rec = read_record(DAISY, fs=1.0)
    frf = frf_from_record(rec, "u", "y", periodic=True)
    assert frf.info["period_samples"] == 1024 and frf.info["noise_from"] == "unexcited lines"
    fit = fit_tf(frf, 4, 4)
    assert len(fit.modes) == 2 and all(m.zeta < 0.02 for m in fit.modes)
    # the two peaks of the measured FRF (independent: argmax of |H| in each band)
    f, H = frf.f, np.abs(frf.H[0])
    p1 = f[np.argmax(np.where(f < 0.09, H, 0))]
    p2 = f[np.argmax(np.where(f > 0.09, H, 0))]
    assert fit.modes[0].f_hz == pytest.approx(p1, abs=0.002)
    assert fit.modes[1].f_hz == pytest.approx(p2, abs=0.002)
    fp, _ = simulation_fit(fit, rec.signal("u"), rec.signal("y"), 1.0, periodic=True)
    assert fp >= 90.0


def test_coverage_small_seed_study():
    # acceptance 1's machinery (the 50-seed study is benchmarks/bench_identify_coverage.py)
    num, den = _two_mode()
    fs, T = 400.0, 300.0
    t = np.arange(int(T * fs)) / fs
    truth = [2.0, 0.018, 26.0, 0.018]
    hits = np.zeros(4)
    for seed in range(4):
        rng = np.random.default_rng(100 + seed)
        u = rng.standard_normal(t.size)
        y = sg.lsim((num, den), u, t, interp=False)[1]  # input held: exact discrete model
        y = y + rng.standard_normal(t.size) * np.std(y) / 10  # 20 dB SNR
        fit = fit_tf(estimate_frf(u, y, fs, nperseg=int(50 * fs)), 4, 4, fmin_hz=0.3, fmax_hz=40,
                     discrete=True)
        m1, m2 = fit.modes
        est = [m1.f_hz, m1.zeta, m2.f_hz, m2.zeta]
        cis = [m1.f_ci, m1.zeta_ci, m2.f_ci, m2.zeta_ci]
        for k in range(4):
            tol = 0.005 if k % 2 == 0 else 0.10
            assert est[k] == pytest.approx(truth[k], rel=tol)
            hits[k] += cis[k][0] <= truth[k] <= cis[k][1]
    assert hits.sum() >= 11  # of 16 (90 % intervals: expected 14.4, P(<= 10) ~ 0.3 %)


def test_nonconvergence_warns():
    num, den = _two_mode()
    f = np.linspace(0.2, 60, 400)
    _, H = sg.freqs(num, den, 2 * np.pi * f)
    H = H * (1 + 0.05 * np.random.default_rng(0).standard_normal(f.size))
    with pytest.warns(RuntimeWarning, match="did not converge"):
        fit_tf(_exact_frf(H, f, 200.0), 4, 2, max_nfev=1)


def test_stabilization_finds_the_modes():
    num, den = _two_mode()
    f = np.linspace(0.2, 60, 600)
    _, H = sg.freqs(num, den, 2 * np.pi * f)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        chart = stabilization(_exact_frf(H, f, 200.0), orders=[4, 6, 8])
    f_stable = np.concatenate([fz[st] for fz, st in zip(chart.f_hz, chart.stable)])
    assert np.any(np.abs(f_stable - 2.0) < 0.01) and np.any(np.abs(f_stable - 26.0) < 0.1)
    from fsms.identify.plot import plot_stabilization

    fig = plot_stabilization(chart)
    assert len(fig.axes) == 2 and len(fig.axes[0].lines) == 2 * len(chart.orders)


@pytest.mark.parametrize("args, kw, fragment", [
    ((0, 0), {}, "n_poles must be >= 1"),
    ((2, 3), {}, "n_zeros must be between 0 and n_poles"),
    ((2, 1), {"method": "x"}, "method must be one of"),
    ((2, 1), {"fmin_hz": 100.0}, "too few"),
    ((2, 1), {"delay": -1.0}, "delay must be"),
])
def test_bad_arguments(args, kw, fragment):
    f = np.linspace(1, 50, 100)
    frf = _exact_frf(1 / (1j * f + 1), f, 200.0)
    with pytest.raises(ValueError, match=fragment):
        fit_tf(frf, *args, **kw)
