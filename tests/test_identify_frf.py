"""FRF estimation against scipy.signal.csd, exact DTFTs, closed-form coherence, B&P errors."""

from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sg

from fsms.identify import detect_period, estimate_frf, read_record

# the DaISy record lives in shared/ beside the repository (as in CI)
DAISY = str(Path(__file__).resolve().parents[2] / "shared" / "data"
            / "daisy-96-009-robot-arm.csv")
needs_daisy = pytest.mark.skipif(not Path(DAISY).is_file(),
                                 reason="shared/data/ (DaISy record) not beside the repo")


def test_h1_matches_scipy_csd_three_outputs():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(50_000)
    Y = np.vstack([sg.lfilter([1, 0.3], [1, -0.8], u), sg.lfilter([0.5], [1, 0.2], u),
                   rng.standard_normal(u.size)]) + 0.1 * rng.standard_normal((3, u.size))
    frf = estimate_frf(u, Y, 200.0, nperseg=512, window="hann")
    _, Pxx = sg.welch(u, 200.0, window="hann", nperseg=512)
    for k in range(3):
        _, Pxy = sg.csd(u, Y[k], 200.0, window="hann", nperseg=512)
        _, Pyy = sg.welch(Y[k], 200.0, window="hann", nperseg=512)
        np.testing.assert_allclose(frf.H[k, 1:], (Pxy / Pxx)[1:], rtol=1e-10)
        np.testing.assert_allclose(frf.coherence[k, 1:], (abs(Pxy) ** 2 / Pxx / Pyy)[1:],
                                   rtol=1e-10)
        np.testing.assert_allclose(frf.Gxx[1:], Pxx[1:], rtol=1e-10)


def test_converges_to_exact_dtft_and_errors_are_calibrated():
    # y = FIR(u): the exact FRF is the DTFT of b; the spread over seeds matches B&P's variance
    b = np.array([0.2, 0.5, 0.3, -0.1])
    fs, n, nper = 100.0, 32_768, 256
    errs, preds = [], []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal(n)
        y = np.convolve(u, b)[:n] + 0.3 * rng.standard_normal(n)
        frf = estimate_frf(u, y, fs, nperseg=nper)
        _, Hx = sg.freqz(b, worN=2 * np.pi * frf.f / fs)
        errs.append(np.abs(frf.H[0] - Hx) ** 2)
        preds.append(frf.variance[0])
    ratio = np.mean(errs, axis=0)[5:-5].mean() / np.mean(preds, axis=0)[5:-5].mean()
    assert ratio == pytest.approx(1.0, abs=0.15)  # 12 seeds x 119 lines
    # closed-form coherence for white input and white noise: |H|^2 / (|H|^2 + s_n^2)
    g2 = np.abs(Hx) ** 2 / (np.abs(Hx) ** 2 + 0.09)
    np.testing.assert_allclose(frf.coherence[0, 5:-5], g2[5:-5], atol=0.08)


def test_h2_with_input_noise_and_hv_between():
    rng = np.random.default_rng(3)
    n = 200_000
    x = rng.standard_normal(n)
    y = 2.0 * x
    um = x + 0.5 * rng.standard_normal(n)  # noise on the measured input: H1 biased low
    f1 = estimate_frf(um, y, 1.0, nperseg=256, estimator="H1")
    f2 = estimate_frf(um, y, 1.0, nperseg=256, estimator="H2")
    fv = estimate_frf(um, y, 1.0, nperseg=256, estimator="Hv")
    assert np.median(f1.H.real) == pytest.approx(2.0 / 1.25, rel=0.02)  # H / (1 + Snn/Sxx)
    assert np.median(f2.H.real) == pytest.approx(2.0, rel=0.02)
    assert 1.6 < np.median(fv.H.real) < 2.0


def test_periodic_is_leakage_free():
    # noise-free multisine through an IIR filter, 4 periods after the transient: exact DTFT
    rng = np.random.default_rng(4)
    P = 512
    k = np.arange(1, 200)
    one = np.fft.irfft(np.r_[0, np.exp(2j * np.pi * rng.random(k.size)), np.zeros(P // 2 - 199)],
                       P)
    u = np.tile(one, 6)
    b, a = [0.1, 0.2], [1, -1.2, 0.5]
    y = sg.lfilter(b, a, u)[2 * P:]
    frf = estimate_frf(u[2 * P:], y, 10.0, periodic=True)
    assert frf.info["period_samples"] == P and frf.info["n_periods"] == 4
    _, Hx = sg.freqz(b, a, worN=2 * np.pi * frf.f / 10.0)
    np.testing.assert_allclose(frf.H[0], Hx, rtol=1e-6)  # transient decayed to < 1e-6


@needs_daisy
def test_daisy_period_is_the_whole_record():
    rec = read_record(DAISY, fs=1.0)
    assert detect_period(rec.signal("u")) == (1024, 1)
    with pytest.raises(ValueError, match="no periodicity"):
        detect_period(np.random.default_rng(0).standard_normal(1024))


def test_output_subset_keeps_segment_groups_consistent():
    # the jackknife of a fit on output 1 of a 2-output FRF must use output 1's segments
    rng = np.random.default_rng(6)
    u = rng.standard_normal(40_000)
    Y = np.vstack([rng.standard_normal(u.size), sg.lfilter([0.2], [1, -1.5, 0.8], u)])
    frf = estimate_frf(u, Y, 100.0, nperseg=1024)
    from fsms.identify import fit_tf

    a = fit_tf(frf, 2, 0, output=1, fmax_hz=30)
    b = fit_tf(frf.select(outputs=[1]), 2, 0, fmax_hz=30)
    assert b.modes[0].zeta_std == pytest.approx(a.modes[0].zeta_std, rel=1e-9)
    np.testing.assert_allclose(b.params, a.params, rtol=1e-9)


def test_select_and_to_frd():
    rng = np.random.default_rng(5)
    frf = estimate_frf(rng.standard_normal(4096), rng.standard_normal(4096), 100.0,
                       nperseg=256, fmin_hz=5, fmax_hz=20)
    assert frf.f.min() >= 5 and frf.f.max() <= 20
    np.testing.assert_allclose(frf.w, 2 * np.pi * frf.f)
    frd = frf.to_frd()
    np.testing.assert_allclose(frd.omega, frf.w)


@pytest.mark.parametrize("kw, fragment", [
    (dict(u=np.ones(100), y=np.arange(100.0)), "constant"),
    (dict(u=np.arange(100.0), y=np.arange(100.0), nperseg=256), "fewer than one segment"),
    (dict(u=np.r_[np.arange(99.0), np.nan], y=np.arange(100.0)), "NaN"),
    (dict(u=np.arange(100.0), y=np.arange(100.0), estimator="H3"), "estimator must be"),
    (dict(u=np.arange(100.0), y=np.arange(50.0)), "outputs have 50 samples"),
])
def test_bad_input(kw, fragment):
    kw.setdefault("nperseg", 32)
    with pytest.raises(ValueError, match=fragment):
        estimate_frf(kw.pop("u"), kw.pop("y"), 10.0, **kw)


@pytest.mark.parametrize("estimator", ["H1", "H2", "Hv", "LPM"])
@pytest.mark.parametrize("where", [0, 5000, 9999])  # first segment, middle, unused tail
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_sample_anywhere_is_named(estimator, where, bad):
    # Welch finds it in the spectra of its segments (no separate pass); 9999 lies after the
    # last segment (18 segments of 1024 samples at half overlap end at sample 9728)
    rng = np.random.default_rng(9)
    u, y = rng.standard_normal(10_000), rng.standard_normal((2, 10_000))
    y[1, where] = bad
    kw = {} if estimator == "LPM" else {"nperseg": 1024}
    with pytest.raises(ValueError, match="output has 1 NaN/inf samples"):
        estimate_frf(u, y, 100.0, estimator=estimator, **kw)


def test_spectra_overflow_is_named_not_returned():
    # finite samples whose squares overflow: a clear error, not inf/NaN in the FRF
    rng = np.random.default_rng(10)
    u = rng.standard_normal(8192) * 1e160
    with pytest.raises(ValueError, match="spectra overflow"):
        estimate_frf(u, u.copy(), 100.0, nperseg=1024)
