"""Local polynomial method (LPM) FRFs, their error covariance, the FIR-extended discrete fit,
log-scale damping intervals and period detection on coloured random input."""

import json
import re

import numpy as np
import pytest
import scipy.signal as sg

from fsms.identify import Mode, detect_period, estimate_frf, fit_tf
from fsms.identify.uncertainty import lpm_covariance as _lpm_covariance

FS = 100.0
# a lightly damped resonance (0.03 cycles/sample = 3 Hz, r = 0.995) and a real pole
A_DEN = np.real(np.poly([0.995 * np.exp(2j * np.pi * 0.03), 0.995 * np.exp(-2j * np.pi * 0.03),
                         0.5]))
B_NUM = np.array([0.02, 0.01, 0.005])


def _record(seed: int, n: int = 16_384, noise: float = 0.0):
    """Random input through B/A from a nonzero initial state (large transient)."""
    rng = np.random.default_rng([seed, 0])
    u = rng.standard_normal(n)
    zi = 20 * rng.standard_normal(A_DEN.size - 1)
    y = sg.lfilter(B_NUM, A_DEN, u, zi=zi)[0]
    return u, y + noise * np.random.default_rng([seed, 1]).standard_normal(n)


def _exact(f):
    return sg.freqz(B_NUM, A_DEN, worN=2 * np.pi * f / FS)[1]


def test_lpm_removes_leakage_and_transient_welch_does_not():
    u, y = _record(0)
    lpm = estimate_frf(u, y, FS, estimator="LPM", fmin_hz=0.5, fmax_hz=40)
    welch = estimate_frf(u, y, FS, nperseg=1024, fmin_hz=0.5, fmax_hz=40)
    e_lpm = np.abs(lpm.H[0] - _exact(lpm.f)) / np.abs(_exact(lpm.f))
    e_welch = np.abs(welch.H[0] - _exact(welch.f)) / np.abs(_exact(welch.f))
    assert lpm.method == "lpm" and lpm.estimator == "LPM"
    assert lpm.f[1] - lpm.f[0] == pytest.approx(FS / u.size)  # resolution 1/T
    assert np.median(e_lpm) < 1e-6 and e_lpm.max() < 1e-2  # noise-free: (almost) exact
    assert np.median(e_welch) > 100 * np.median(e_lpm)
    assert e_welch.max() > 30 * e_lpm.max()


def test_lpm_noise_variance_and_frf_variance_are_calibrated():
    sn = 0.05
    ratios, s2 = [], []
    for seed in range(4):
        u, y = _record(seed, noise=sn)
        frf = estimate_frf(u, y, FS, estimator="lpm", fmin_hz=0.5, fmax_hz=45)
        lp = frf.info["lpm"]
        s2.append(np.median(lp["noise_var"][0]) / (u.size * sn**2))  # DFT noise variance
        ratios.append(np.mean(np.abs(frf.H[0] - _exact(frf.f)) ** 2)
                      / np.mean(frf.variance[0]))
    assert np.mean(s2) == pytest.approx(1.0, abs=0.03)
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.06)  # 4 seeds x ~7000 lines


def test_lpm_error_covariance_propagates_to_linear_functionals():
    # the fit's covariance for an LPM FRF: e_k = w_k . V; check Var(Re sum conj(a_k) e_k /
    # s_k^2) against Monte Carlo over the noise with the input fixed (200 draws, one pass)
    u, y0 = _record(1, n=8192)
    sn, draws = 0.05, 200
    V = sn * np.random.default_rng(5).standard_normal((draws, u.size))
    frf = estimate_frf(u, np.vstack([y0, y0 + V]), FS, estimator="lpm", fmin_hz=0.5, fmax_hz=45)
    lp = dict(frf.info["lpm"])
    lp["noise_var"] = np.full((1, frf.f.size), u.size * sn**2)
    sig = np.sqrt(lp["noise_var"][0] * np.sum(np.abs(lp["weights"]) ** 2, axis=1))
    G = _exact(frf.f)
    a = np.vstack([G / (1 - (frf.f / 3.0) ** 2 + 0.05j * frf.f / 3.0), np.ones(frf.f.size),
                   1j * frf.f * G])
    pred = np.diag(_lpm_covariance(lp, frf.f, 0, a, sig))
    E = frf.H[1:] - frf.H[0]
    out = (np.conj(a) @ (E / sig**2).T).real  # (3, draws)
    np.testing.assert_allclose(np.var(out, axis=1) / pred, 1.0, atol=0.25)


def test_lpm_multi_output_select_and_frd():
    u, y = _record(2, noise=0.01)
    Y = np.vstack([y, 2 * y])
    frf = estimate_frf(u, Y, FS, estimator="lpm", output_names=["a", "b"], fmin_hz=1, fmax_hz=20)
    np.testing.assert_allclose(frf.H[1], 2 * frf.H[0], rtol=1e-12)
    sub = frf.select(2.0, 10.0, outputs=["b"])
    assert sub.n_outputs == 1 and sub.info["lpm"]["noise_var"].shape[0] == 1
    fit = fit_tf(sub, 3, 3, discrete=True)  # lpm covariance on a selected output
    assert fit.modes[0].f_hz == pytest.approx(3.0013, rel=1e-3)
    frd = frf.to_frd("a")
    np.testing.assert_allclose(frd.omega, 2 * np.pi * frf.f)


@pytest.mark.parametrize("kw, fragment", [
    ({"periodic": True}, "non-periodic"),
    ({"lpm_order": 2, "lpm_half_width": 2}, "lpm_half_width must be at least 3"),
    ({"lpm_order": -1}, "lpm_order must be >= 0"),
])
def test_lpm_bad_arguments(kw, fragment):
    u, y = _record(0, n=2048)
    with pytest.raises(ValueError, match=fragment):
        estimate_frf(u, y, FS, estimator="lpm", **kw)


def test_discrete_fir_extension_fits_out_of_band_dynamics():
    # a 3 Hz mode fitted on 0.5-12 Hz while a 25 Hz mode shapes the band: 2 poles and 2
    # zeros leave a 2 % damping bias; numerator degree 5 (B(z) / (z^3 A(z))) does not
    from fsms.identify import FRF

    dt = 1 / FS
    p1, p2 = (np.exp(dt * 2 * np.pi * f * (-0.02 + 1j)) for f in (3.0, 25.0))
    a1, a2 = np.real(np.poly([p1, p1.conjugate()])), np.real(np.poly([p2, p2.conjugate()]))
    num = np.polyadd(np.polymul([0, a1.sum()], a2), np.polymul([0, a2.sum()], a1))
    f = np.linspace(0.5, 12, 800)
    H = sg.freqz(num, np.polymul(a1, a2), worN=2 * np.pi * f / FS)[1]
    frf = FRF(f, H, np.ones(f.size), np.full(f.size, 1e-8), FS, 1.0)
    z_true = 0.02 / np.sqrt(1 + 0.02**2)
    plain = fit_tf(frf, 2, 2, discrete=True)
    ext = fit_tf(frf, 2, 5, discrete=True)
    assert abs(plain.modes[0].zeta / z_true - 1) > 1e-2
    assert abs(ext.modes[0].zeta / z_true - 1) < 1e-3
    assert ext.den.size == 6 and ext.num.size <= 6  # z^3 A(z): proper, causal
    assert ext.tf().dt == dt
    # num/den (with the z^3) reproduce the fitted model
    np.testing.assert_allclose(ext.response(2 * np.pi * f) - H, ext.residuals, atol=1e-12)
    with pytest.raises(ValueError, match="only discrete fits may have more"):
        fit_tf(frf, 2, 3)


def test_zeta_interval_stays_positive():
    m = Mode(2 * np.pi * 2.0, 0.01, 1.0, 0.02)
    lo, hi = m.zeta_ci
    assert 0 < lo < 0.01 < hi
    assert np.log(hi / 0.01) == pytest.approx(np.log(0.01 / lo))  # symmetric in log(zeta)
    narrow = Mode(1.0, 0.02, 0.0, 1e-5).zeta_ci
    assert narrow[0] == pytest.approx(0.02 - 1.645 * 1e-5, rel=1e-6)


@pytest.mark.parametrize("b, a", [sg.butter(4, 0.1), sg.butter(4, [0.002, 0.24], "bandpass")])
def test_coloured_random_input_is_not_periodic(b, a):
    u = sg.lfilter(b, a, np.random.default_rng(0).standard_normal(20_000))
    with pytest.raises(ValueError, match="no periodicity"):
        detect_period(u)


def test_identify_cli_random_record_lpm(capsys, tmp_path):
    from fsms.cli import main

    u, y = _record(3, n=20_000, noise=0.002)
    u = sg.lfilter(*sg.butter(4, 0.3), u)  # coloured excitation: still not periodic
    y = sg.lfilter(B_NUM, A_DEN, u) + 0.002 * np.random.default_rng(9).standard_normal(u.size)
    t = np.arange(u.size) / FS
    p = tmp_path / "rand.csv"
    np.savetxt(p, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="")
    code = main(["identify", str(p), "--input", "u", "--output", "y", "--n-poles", "3",
                 "--n-zeros", "2", "--discrete", "--estimator", "lpm", "--fmin", "0.5",
                 "--fmax", "12", "--json"])
    out = capsys.readouterr().out
    assert code in (0, None)
    d = json.loads(out)
    assert not d["periodic"] and d["estimator"] == "LPM"
    (m,) = d["modes"]
    assert m["f_hz"] == pytest.approx(3.0, rel=1e-3)
    assert 0 < m["zeta_ci"][0] < m["zeta"] < m["zeta_ci"][1]


def test_identify_picks_lpm_for_random_and_periods_for_periodic(tmp_path):
    from fsms.identify import identify_file

    u, y = _record(4, n=20_000, noise=0.002)
    t = np.arange(u.size) / FS
    p = tmp_path / "rand.csv"
    np.savetxt(p, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="")
    d = identify_file(p, "u", "y", 3, 2, discrete=True, fmin_hz=0.5, fmax_hz=12)
    assert d["estimator"] == "LPM" and not d["periodic"]
    assert d["modes"][0]["f_hz"] == pytest.approx(3.0, rel=1e-3)
    welch = identify_file(p, "u", "y", 3, 2, discrete=True, fmin_hz=0.5, fmax_hz=12, nperseg=2048)
    assert welch["estimator"] == "H1" and welch["frf_method"] == "welch"
    # 8 whole periods of a random-phase multisine: whole-period DFTs, not the LPM
    P = 1000
    k = np.arange(1, 300)
    x = np.sum(np.cos(2 * np.pi * np.outer(np.arange(P), k) / P
                      + np.random.default_rng(1).uniform(0, 2 * np.pi, k.size)), axis=1)
    up = np.tile(x, 8)
    yp = sg.lfilter(B_NUM, A_DEN, up)
    q = tmp_path / "per.csv"
    np.savetxt(q, np.column_stack([np.arange(up.size) / FS, up, yp]), delimiter=",",
               header="t,u,y", comments="")
    per = identify_file(q, "u", "y", 3, 2, discrete=True, fmin_hz=0.5, fmax_hz=12)
    assert per["periodic"] and per["frf_method"] != "lpm"
    with pytest.raises(ValueError, match="estimator must be"):
        identify_file(p, "u", "y", 3, 2, estimator="H3")


def test_noise_free_record_gets_the_noise_floor():
    # exactly noise-free data (the tutorial's gauge): the LPM residuals are its own
    # approximation error, tiny between resonances; the noise variance is floored at -80 dB
    # of the output's line power so that the weights do not discard the resonances (the
    # tutorial's record gave 2.29 Hz for its 1.98 Hz mode without the floor, 1.9819 with it)
    import control

    import fsms
    from fsms.identify.frf import LPM_NOISE_FLOOR
    from fsms.linear import plant, transfer_function

    m = fsms.build_model(fsms.load_params("unitau"))
    fs = 500.0
    t = np.arange(int(60 * fs)) / fs
    va = 0.5 * np.random.default_rng(1).standard_normal(t.size)
    y = np.atleast_2d(control.forced_response(plant(m)[["gauge"], "Va"], T=t, U=va).outputs)[0]
    frf = estimate_frf(va, y, fs, estimator="LPM")
    Y = np.fft.rfft(y - y.mean())[frf.info["lpm"]["k"]]
    floor = LPM_NOISE_FLOOR * np.mean(np.abs(Y[frf.info["lpm"]["valid"]]) ** 2)
    assert np.min(frf.info["lpm"]["noise_var"]) >= floor * (1 - 1e-9)
    truth = transfer_function(m, "Va", "gauge").modes()[0]
    md = fit_tf(frf, 6, 4, fmax_hz=40).modes[0]
    assert md.f_hz == pytest.approx(truth["f_hz"], rel=1e-4)
    assert md.zeta == pytest.approx(truth["zeta"], rel=0.01)


def test_lpm_warns_when_a_mode_spans_too_few_lines():
    # the 3 Hz mode's half-power bandwidth is 2 zeta f = 0.16 Hz: 3.3 lines of a 20 s
    # record, 33 of a 200 s one; from a large initial state the short record's transient
    # biases the damping high even through the LPM kernel
    s = np.log(0.995 * np.exp(2j * np.pi * 0.03)) * FS
    zeta = -s.real / abs(s)
    fits = {}
    for n in (2_000, 20_000):
        u, y = _record(5, n=n, noise=0.002)
        fits[n] = fit_tf(estimate_frf(u, y, FS, estimator="LPM"), 3, 2, discrete=True,
                         fmin_hz=0.5, fmax_hz=12)
    (short,) = fits[2_000].info["warnings"]
    assert re.search(r"the 2\.99\d* Hz mode .* spans 3\.\d lines of the 20 s record", short)
    assert "transient" in short and "record >= 24" in short  # 4 lines: 4 / 0.165 Hz
    m = fits[2_000].modes[0]
    assert m.zeta_ci[0] > zeta  # the bias it warns of: the interval misses the truth
    assert fits[20_000].info["warnings"] == ()
    assert fits[20_000].modes[0].zeta == pytest.approx(zeta, rel=0.03)
    # Welch FRFs are fitted through their leakage kernel: no warning
    u, y = _record(5, n=2_000, noise=0.002)
    # (the only warning there: the 50 s segments' fit puts its damping at the stability
    # bound, and says so -- that mode is spurious)
    ws = fit_tf(estimate_frf(u, y, FS, nperseg=1000), 3, 2, discrete=True, fmin_hz=0.5,
                fmax_hz=12).info["warnings"]
    assert not any("spans" in w for w in ws) and all("spurious" in w for w in ws)


def test_lpm_kernel_removes_the_flattening_of_a_sharp_mode():
    # r = 0.999: 2 zeta f = 0.032 Hz, 3.2 lines of a 100 s record from rest, 20 dB noise.
    # Fitted to the LPM estimates directly the damping comes out ~5 % high (and warned at
    # 8 lines); through the LPM's own kernel (the default) the flattening is modelled
    p = 0.999 * np.exp(2j * np.pi * 0.03)
    a = np.real(np.poly([p, np.conj(p), 0.5]))
    zeta = -np.log(p).real / abs(np.log(p))
    ratio = {False: [], "auto": []}
    warned = {False: 0, "auto": 0}
    for seed in range(6):
        u = np.random.default_rng([seed, 0]).standard_normal(10_000)
        y = sg.lfilter(B_NUM * 0.2, a, u)
        y = y + 0.1 * np.std(y) * np.random.default_rng([seed, 1]).standard_normal(y.size)
        frf = estimate_frf(u, y, FS, estimator="LPM")
        for leak in ratio:
            fit = fit_tf(frf, 3, 2, discrete=True, fmin_hz=0.5, fmax_hz=12, leakage=leak)
            ratio[leak].append(fit.modes[0].zeta / zeta)
            warned[leak] += len(fit.info["warnings"])
    assert np.mean(ratio[False]) > 1.025
    assert np.mean(ratio["auto"]) == pytest.approx(1.0, abs=0.015)
    assert warned == {False: 6, "auto": 6}  # 3.2 lines: under both limits
    # leakage=True asks for the kernel: the LPM's, not an error for want of a window
    assert fit_tf(frf, 3, 2, discrete=True, fmin_hz=0.5, fmax_hz=12, leakage=True).modes[0].zeta \
        == pytest.approx(ratio["auto"][-1] * zeta, rel=1e-9)


def test_identify_cli_prints_the_resolution_warning(capsys, tmp_path):
    from fsms.cli import main

    u, y = _record(6, n=2_000, noise=0.002)
    p = tmp_path / "short.csv"
    np.savetxt(p, np.column_stack([np.arange(u.size) / FS, u, y]), delimiter=",",
               header="t,u,y", comments="")
    args = ["identify", str(p), "--input", "u", "--output", "y", "--n-poles", "3", "--n-zeros",
            "2", "--discrete", "--fmin", "0.5", "--fmax", "12"]
    assert main(args) in (0, None)
    out = capsys.readouterr().out
    assert re.search(r"^warning: the 2\.99\d* Hz mode .* record >= 2\d", out, re.M)
    assert main(args + ["--json"]) in (0, None)
    (w,) = json.loads(capsys.readouterr().out)["warnings"]
    assert "spans 3." in w
