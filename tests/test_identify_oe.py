"""Output-error identification (fsms.identify.oe) and ``fsms identify --method/--validate``.

Checks against exact simulated systems (the truth is the simulated system's poles), a
seeded coverage study of the intervals, and the DaISy robot-arm acceptance numbers.
"""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sg

from fsms.cli import main
from fsms.identify import choose_method, fit_oe, nrmse_percent, validate_model

DAISY = Path(__file__).resolve().parents[2] / "shared" / "data" / "daisy-96-009-robot-arm.csv"
needs_daisy = pytest.mark.skipif(not DAISY.is_file(),
                                 reason="shared/data/ (DaISy record) not beside the repo")

FS = 50.0
# two lightly damped modes (continuous truth), rad/s and damping ratio
TRUE = [(2 * math.pi * 3.0, 0.02), (2 * math.pi * 8.0, 0.03)]


def _ct_system():
    den = np.polymul([1, 2 * TRUE[0][1] * TRUE[0][0], TRUE[0][0] ** 2],
                     [1, 2 * TRUE[1][1] * TRUE[1][0], TRUE[1][0] ** 2])
    num = np.array([30.0, 4e3])  # one zero, gain ~ 4e3 / (w1 w2)^2 scale
    return num, den


def _record(n, noise, seed, *, transient=0, clean=False):
    """ZOH-exact output of the continuous system (so the sampled truth is known), started
    ``transient`` samples before the record (not at rest), plus white output noise."""
    rng = np.random.default_rng(seed)
    num, den = _ct_system()
    bd, ad, _ = sg.cont2discrete((num, den), 1 / FS, method="zoh")
    u = rng.standard_normal(n + transient)
    y = sg.lfilter(np.ravel(bd), np.ravel(ad), u)[transient:]
    u = u[transient:]
    yn = y + noise * np.std(y) * rng.standard_normal(n)
    return (u, yn, y) if clean else (u, yn)


@pytest.mark.parametrize("discrete", [False, True])
def test_exact_system_recovered_from_a_record_not_at_rest(discrete):
    u, y = _record(1500, 0.0, 1, transient=500)
    fit = fit_oe(u, y, FS, 4, 1 if not discrete else 4, discrete=discrete)
    assert fit.method == "oe" and fit.converged and len(fit.modes) == 2
    for m, (w, z) in zip(fit.modes, sorted(TRUE)):
        assert m.omega == pytest.approx(w, rel=1e-7)
        assert m.zeta == pytest.approx(z, rel=1e-6)
    assert fit.fit_percent > 99.9999
    if not discrete:  # the numerator too: N(s) in physical units
        num, den = _ct_system()
        assert fit.num == pytest.approx(num / den[0], rel=1e-6)
    # from rest the same record cannot be explained: the initial state matters
    rest = fit_oe(u, y, FS, 4, 1 if not discrete else 4, discrete=discrete,
                  initial_state="zero")
    assert rest.fit_percent < fit.fit_percent - 1e-3


def test_noisy_fit_close_and_intervals_cover_in_a_seeded_study():
    # 40 seeds x 4 parameters; 20 dB SNR white output noise, 90 % intervals
    inside = []
    for seed in range(40):
        u, y = _record(1000, 0.1, 100 + seed, transient=200)
        fit = fit_oe(u, y, FS, 4, 1)
        assert len(fit.modes) == 2
        for m, (w, z) in zip(fit.modes, sorted(TRUE)):
            assert m.omega == pytest.approx(w, rel=5e-3)
            assert m.zeta == pytest.approx(z, rel=0.3)
            lo, hi = m.omega_ci
            zlo, zhi = m.zeta_ci
            inside += [lo <= w <= hi, zlo <= z <= zhi]
    cover = np.mean(inside)
    # 160 intervals: a calibrated 90 % one covers 82-97 % with probability > 0.999
    assert 0.82 <= cover <= 0.97, cover


def test_intervals_cover_with_coloured_output_noise():
    # AR(0.8) output noise (independent of the input), 20 dB: the residual-autocovariance
    # sandwich keeps the intervals calibrated where the white-noise formula runs narrow
    inside = []
    for seed in range(40):
        u, _, y0 = _record(1000, 0.0, 500 + seed, transient=200, clean=True)
        v = sg.lfilter([1.0], [1.0, -0.8],
                       np.random.default_rng(10_000 + seed).standard_normal(u.size))
        fit = fit_oe(u, y0 + 0.1 * np.std(y0) / np.std(v) * v, FS, 4, 1)
        for m, (w, z) in zip(fit.modes, sorted(TRUE)):
            inside += [m.omega_ci[0] <= w <= m.omega_ci[1], m.zeta_ci[0] <= z <= m.zeta_ci[1]]
    assert 0.82 <= np.mean(inside) <= 0.97, np.mean(inside)


def test_start_from_a_frequency_fit_is_used():
    from fsms.identify import Record, fit_tf, frf_from_record

    u, y = _record(4000, 0.05, 3, transient=100)
    rec = Record(FS, {"u": u, "y": y})
    tf = fit_tf(frf_from_record(rec, "u", ["y"], estimator="LPM"), 4, 1)
    fit = fit_oe(u, y, FS, 4, 1, start=tf)
    assert "frequency" in fit.info["starts"]
    for m, (w, _z) in zip(fit.modes, sorted(TRUE)):
        assert m.omega == pytest.approx(w, rel=2e-3)


def test_validation_on_held_out_data_of_the_exact_model():
    u, y, y0 = _record(3000, 0.1, 5, transient=300, clean=True)
    fit = fit_oe(u[:1500], y[:1500], FS, 4, 1)
    v = validate_model(fit, u[1500:], y[1500:], FS)
    # the true system's own fit on the held-out half (the noise alone caps it near 90 %)
    cap = nrmse_percent(y[1500:], y0[1500:])
    assert 85 < cap < 92
    assert v.fit_percent == pytest.approx(cap, abs=0.3)
    assert v.whiteness["white"] and v.cross_correlation["independent"]
    assert "initial state estimated" in v.metric


def test_auto_choice_by_record_properties():
    rng = np.random.default_rng(0)
    white = rng.standard_normal(20_000)
    assert choose_method(white, FS)[0] == "frequency"
    assert choose_method(white[:2000], FS) == ("oe", "short record (2000 < 8192 samples)")
    coloured = sg.lfilter(*sg.butter(4, 0.05), white)
    m, why = choose_method(coloured, FS)
    assert m == "oe" and "coloured" in why
    assert choose_method(white[:2000], FS, band=True)[0] == "frequency"
    assert choose_method(white, FS, "oe") == ("oe", "asked for")


def run(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def _halves(tmp_path):
    lines = DAISY.read_text().splitlines()
    head, rows = lines[0], lines[1:]
    h = len(rows) // 2
    fit, val = tmp_path / "fit.csv", tmp_path / "val.csv"
    fit.write_text("\n".join([head] + rows[:h]) + "\n")
    val.write_text("\n".join([head] + rows[h:]) + "\n")
    return fit, val


ORDER4 = ["--input", "u", "--output", "y", "--n-poles", "4", "--n-zeros", "4", "--fs", "1"]


@needs_daisy
@pytest.mark.parametrize("discrete", [True, False])
def test_daisy_acceptance_through_the_cli(capsys, tmp_path, discrete):
    # issue 17 acceptance 1: first half fit, second half validation, order 4: >= 85 %
    fit, val = _halves(tmp_path)
    extra = ["--discrete"] if discrete else []
    code, out, err = run(capsys, "identify", fit, *ORDER4, *extra, "--validate", val, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["identification"]["method"] == "oe" and d["identification"]["chosen_by"] == "auto"
    v = d["validation"]
    assert v["fit_percent"] >= 85, v
    assert v["metric"] == "NRMSE fit of the simulated output, initial state estimated"
    assert [round(m["f_hz"], 3) for m in d["modes"]] == [0.058, 0.127]
    # --split 0.5 of the whole record is the same experiment
    code, out, err = run(capsys, "identify", DAISY, *ORDER4, *extra, "--split", "0.5",
                         "--json")
    assert code == 0, err
    assert json.loads(out)["validation"]["fit_percent"] == pytest.approx(v["fit_percent"],
                                                                         abs=1e-6)
    # the whole record: one period of the sweep, steady-state fit >= 95 %
    code, out, err = run(capsys, "identify", DAISY, *ORDER4, *extra)
    assert code == 0, err
    assert "method: oe (the input is periodic (1024 samples))" in out
    ss = [ln for ln in out.splitlines() if "periodic steady-state" in ln]
    assert len(ss) == 1 and float(ss[0].split()[1]) >= 95, out


@needs_daisy
def test_daisy_text_output_names_every_metric(capsys, tmp_path):
    fit, val = _halves(tmp_path)
    code, out, err = run(capsys, "identify", fit, *ORDER4, "--discrete", "--validate", val)
    assert code == 0, err
    fits = [ln for ln in out.splitlines() if re.search(r"\d\.\d %", ln)]
    assert len(fits) == 2  # the in-sample fit and the validation fit
    for line in fits:
        assert "NRMSE" in line, line
    assert "residual whiteness:" in out and "input-residual cross-correlation:" in out


def _csv(path, cols, n=300, seed=0):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, len(cols)))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="")
    return path


@pytest.mark.parametrize("args, fragment", [
    (["--validate", "{d}/other.csv"], "column 'u' not found"),
    (["--split", "1.5"], "split must be a fraction"),
    (["--split", "0.5", "--validate", "{d}/ok2.csv"], "not both"),
    (["--method", "arx"], "method must be one of"),
    (["--validate", "{d}/fast.csv"], "fast.csv: --fs 1.0 Hz disagrees"),
])
def test_bad_input_exit_2_one_line(capsys, tmp_path, args, fragment):
    ok = _csv(tmp_path / "ok.csv", ["u", "y"])
    _csv(tmp_path / "ok2.csv", ["u", "y"], seed=1)
    _csv(tmp_path / "other.csv", ["a", "b"])
    t = np.arange(300) / 2.0
    np.savetxt(tmp_path / "fast.csv", np.column_stack([t, t, t]), delimiter=",",
               header="t,u,y", comments="")
    code, out, err = run(capsys, "identify", ok, "--input", "u", "--output", "y",
                         "--n-poles", "2", "--n-zeros", "1", "--fs", "1",
                         *[a.format(d=tmp_path) for a in args])
    assert code == 2, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert fragment in err


def test_oe_with_a_band_says_the_band_is_not_applied(tmp_path):
    from fsms.identify import identify_file

    u, y = _record(1200, 0.01, 8, transient=100)
    p = tmp_path / "r.csv"
    np.savetxt(p, np.column_stack([u, y]), delimiter=",", header="u,y", comments="")
    d = identify_file(p, "u", "y", 4, 1, fs=FS, method="oe", fmax_hz=20)
    assert any("not applied with method 'oe'" in w for w in d["warnings"])
    assert d["identification"] == {"method": "oe", "chosen_by": "user", "reason": "asked for"}
