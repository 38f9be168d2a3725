"""FRF files in (issue 17, acceptance 4 and 6): fsms HDF5 with its typed error model, UFF 58
function type 4 from another writer (pyuff), text tables of f + gain/phase or re/im, raw
text records; `fsms identify`/`greybox` on them; bad files -> one line, exit 2.

References: the analytic FRFs are evaluated here from their poles (numpy), written by
pyuff's own writer or numpy's text writer; a noise-free fit of the right orders must return
the poles they were made from.  The round trips compare a fit of the file with the fit of
the FRF in memory (the contract: nothing the fit uses is lost in the file).
"""

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.signal as sg

from fsms.cli import main
from fsms.identify import (
    LPMErrorModel,
    PeriodicErrorModel,
    WelchErrorModel,
    estimate_frf,
    fit_tf,
    frf_from_record,
    read_frf,
    read_measurement,
    read_record,
    write_frf,
)
from fsms.identify.fit import fit_weights

FS, F0, Z0 = 100.0, 5.0, 0.05
# the analytic system of the UFF/text tests: two modes, a numerator of degree 2
MODES = ((3.0, 0.02), (11.0, 0.05))


def run(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """White noise through 1/(s^2 + 2 zeta w s + w^2) (5 Hz, zeta 0.05), 20 dB output noise."""
    wn = 2 * np.pi * F0
    t = np.arange(40_000) / FS
    rng = np.random.default_rng(7)
    u = rng.standard_normal(t.size)
    y = sg.lsim(([wn**2], [1, 2 * Z0 * wn, wn**2]), u, t)[1]
    y += rng.standard_normal(t.size) * np.std(y) / 10
    p = tmp_path_factory.mktemp("frfin") / "rand.csv"
    np.savetxt(p, np.column_stack([t, u, y]), delimiter=",", header="t,v_a,eps", comments="")
    return p, t, u, y


def _modes(d):
    return [(m["f_hz"], m["zeta"], *m["f_ci"], *m["zeta_ci"]) for m in d["modes"]]


def _mem_modes(fit):
    return [(m.f_hz, m.zeta, *m.f_ci, *m.zeta_ci) for m in fit.modes]


# ---------------------------------------------------------------- fsms HDF5 round trip


@pytest.mark.parametrize("estimator, covariance", [("H1", "jackknife"), ("LPM", "lpm")])
def test_frf_out_h5_then_identify_gives_the_in_memory_modes_and_intervals(
        record, tmp_path, capsys, estimator, covariance):
    p, *_ = record
    h5 = tmp_path / "F.h5"
    code, _, err = run(capsys, "frf", p, "--input", "v_a", "--output", "eps", "--estimator",
                       estimator, "--out", h5)
    assert code == 0, err
    code, out, err = run(capsys, "identify", h5, "--n-poles", "2", "--n-zeros", "0",
                         "--fmax", "20", "--json")
    assert code == 0, err
    d = json.loads(out)
    mem = fit_tf(frf_from_record(read_record(p), "v_a", ["eps"], estimator=estimator), 2, 0,
                 fmax_hz=20)
    np.testing.assert_allclose(_modes(d), _mem_modes(mem), rtol=1e-12)
    assert d["covariance"] == mem.info["covariance"] == covariance and d["notes"] == []
    assert d["input"] == "v_a" and d["output"] == "eps" and d["fit_percent"] is None
    # and the fit is right (independent: the simulated system's own mode)
    (m,) = d["modes"]
    assert m["f_hz"] == pytest.approx(F0, rel=0.01) and m["zeta"] == pytest.approx(Z0, rel=0.1)
    assert m["zeta_ci"][0] < m["zeta"] < m["zeta_ci"][1]


@pytest.mark.parametrize("kw", [{"nperseg": 1024}, {"estimator": "LPM", "fmax_hz": 30},
                                {"period": 400}])
def test_error_model_persists_and_weights_are_equal(record, tmp_path, kw):
    _, _, u, y = record
    frf = estimate_frf(u, y, FS, **kw)
    back = read_frf(write_frf(frf, tmp_path / "e.h5"))
    kind = {"nperseg": WelchErrorModel, "estimator": LPMErrorModel, "period": PeriodicErrorModel}
    assert isinstance(back.error_model, kind[next(iter(kw))])
    assert type(back.error_model) is type(frf.error_model)
    a, b = frf.error_model.to_info(), back.error_model.to_info()
    assert set(a) == set(b)
    for k in a:
        if isinstance(a[k], dict):
            for kk in a[k]:
                np.testing.assert_array_equal(a[k][kk], b[k][kk])
        else:
            np.testing.assert_array_equal(a[k], b[k])
    keep = np.isfinite(frf.H[0]) & (frf.f > 0)
    for mode in ("auto", "coherence"):
        for x, z in zip(fit_weights(frf, 0, mode, keep, 31), fit_weights(back, 0, mode, keep, 31)):
            np.testing.assert_array_equal(x, z)
    np.testing.assert_array_equal(back.H, frf.H)
    assert back.fs == frf.fs and back.line_correlation == frf.line_correlation


def test_info_is_a_deprecated_read_only_view(record):
    _, _, u, y = record
    frf = estimate_frf(u, y, FS, estimator="LPM", fmax_hz=30)
    with pytest.warns(DeprecationWarning, match="FRF.error_model"):
        info = frf.info
    assert info["lpm"]["dof"] == frf.error_model.dof == 3
    with pytest.raises(TypeError):
        info["lpm"] = {}


def test_old_format_file_reads_and_its_fit_says_it_has_no_error_model(record, tmp_path,
                                                                       capsys):
    # an fsms HDF5 FRF as written before error models were stored (no format_version, no
    # error_model group): it reads, and the fit says what it lacks instead of guessing
    _, _, u, y = record
    frf = estimate_frf(u, y, FS, nperseg=1024, input_name="v_a", output_names=["eps"])
    old = tmp_path / "old.h5"
    with h5py.File(old, "w") as fh:
        fh.attrs["format"] = "fsms-frf"
        for key in ("fs", "n_averages", "estimator", "input_name", "input_unit", "method"):
            fh.attrs[key] = getattr(frf, key)
        fh.attrs["output_names"] = list(frf.output_names)
        fh.attrs["output_units"] = list(frf.output_units)
        fh.attrs["line_correlation"] = list(frf.line_correlation)
        for key in ("f", "H", "coherence", "variance", "Gxx"):
            fh[key] = np.asarray(getattr(frf, key))
    back = read_frf(old)
    assert back.error_model is None and back.method == "welch"
    np.testing.assert_array_equal(back.H, frf.H)
    fit = fit_tf(back, 2, 0, fmax_hz=20)
    assert fit.info["covariance"] == "sandwich"
    (note,) = fit.info["notes"]
    assert "no error model" in note and "stored variances" in note
    code, out, err = run(capsys, "identify", old, "--n-poles", "2", "--n-zeros", "0",
                         "--fmax", "20")
    assert code == 0, err
    assert "note: the FRF (welch) carries no error model" in out


# ---------------------------------------------------------------- UFF 58


def _analytic(f):
    s = 2j * np.pi * f
    den = np.ones_like(s)
    for fn, z in MODES:
        w = 2 * np.pi * fn
        den = den * (s * s + 2 * z * w * s + w * w)
    return (3e3 * s * s + 2e5 * s + 4e6) / den


def _check_modes(modes, rtol=1e-6):
    assert len(modes) == 2
    for m, (fn, z) in zip(modes, MODES):
        assert m["f_hz"] == pytest.approx(fn, rel=rtol)
        assert m["zeta"] == pytest.approx(z, rel=rtol)


def _pyuff_frf(path, func_type=4, f=None):
    import pyuff

    f = np.linspace(0.5, 30, 400) if f is None else f
    data = _analytic(f) if func_type == 4 else np.abs(_analytic(f)) ** 2  # 9: a PSD
    d = pyuff.prepare_58(
        binary=1, func_type=func_type, id1="acc/force", rsp_node=7, rsp_dir=3, ref_node=1,
        ref_dir=3, data=data, x=f, abscissa_spec_data_type=18,
        ordinate_spec_data_type=12, orddenom_spec_data_type=13,
        abscissa_axis_units_lab="Hz", ordinate_axis_units_lab="m/s^2",
        orddenom_axis_units_lab="N", return_full_dict=True)
    for k, v in d.items():  # pyuff's writer needs every field
        if v is None:
            d[k] = "NONE" if k.startswith("id") or k.endswith(("_name", "_lab")) else 0
    uff = pyuff.UFF(str(path))  # a new file ("overwrite" writes only the closing -1)
    uff.write_sets(d, mode="add")
    return path


def test_pyuff_written_analytic_uff58_frf_is_fitted_to_1e6(tmp_path, capsys):
    p = _pyuff_frf(tmp_path / "analytic.uff")
    frf = read_frf(p)
    assert frf.output_names == ("acc",) and frf.input_name == "force"
    assert frf.error_model is None and math.isnan(frf.fs)
    code, out, err = run(capsys, "identify", p, "--n-poles", "4", "--n-zeros", "2", "--json")
    assert code == 0, err
    d = json.loads(out)
    _check_modes(d["modes"])
    assert d["input"] == "force" and d["fs"] is None
    assert any("no error model" in n and "equal weights" in n for n in d["notes"])
    # named channels are checked
    code, _, err = run(capsys, "identify", p, "--input", "force", "--output", "acc",
                       "--n-poles", "4", "--n-zeros", "2")
    assert code == 0, err


def test_uff_round_trip_gives_the_in_memory_fit_of_what_uff_keeps(record, tmp_path, capsys):
    # UFF 58 has no place for an error model: the reloaded FRF is the in-memory one without
    # it (no variances), and its fit equals that FRF's fit exactly
    _, _, u, y = record
    frf = estimate_frf(u, y, FS, nperseg=1024, input_name="v_a", output_names=["eps"])
    p = write_frf(frf, tmp_path / "F.uff")
    back = read_frf(p)
    np.testing.assert_array_equal(back.H, frf.H)
    np.testing.assert_array_equal(back.f, frf.f)
    assert back.fs == FS and back.input_name == "v_a"  # fsms writes its rate in id3
    bare = replace(frf, error_model=None, variance=np.full(frf.H.shape, np.nan), method="uff",
                   line_correlation=(), n_averages=math.nan)
    mem = fit_tf(bare, 2, 0, fmax_hz=20)
    code, out, err = run(capsys, "identify", p, "--n-poles", "2", "--n-zeros", "0",
                         "--fmax", "20", "--json")
    assert code == 0, err
    np.testing.assert_allclose(_modes(json.loads(out)), _mem_modes(mem), rtol=1e-12)


# ---------------------------------------------------------------- text tables


def _table(path, header, cols, delimiter=","):
    np.savetxt(path, np.column_stack(cols), delimiter=delimiter, header=header, comments="",
               fmt="%.17g")
    return path


@pytest.mark.parametrize("name, header, make, extra", [
    ("db.csv", "f [Hz],gain [dB],phase [deg]",
     lambda f, H: [f, 20 * np.log10(np.abs(H)), np.rad2deg(np.angle(H))], []),
    ("lin.csv", "freq,mag,phase_rad", lambda f, H: [f, np.abs(H), np.angle(H)], []),
    ("plain.csv", "f,gain,phase", lambda f, H: [f, np.abs(H), np.angle(H)],
     ["--phase-unit", "rad"]),
    ("reim.csv", "f,re,im", lambda f, H: [f, H.real, H.imag], []),
    ("omega.csv", "w [rad/s],re,im", lambda f, H: [2 * np.pi * f, H.real, H.imag], []),
])
def test_text_frf_gain_phase_and_re_im_fitted_to_1e6(tmp_path, capsys, name, header, make,
                                                     extra):
    f = np.linspace(0.5, 30, 400)
    p = _table(tmp_path / name, header, make(f, _analytic(f)))
    code, out, err = run(capsys, "identify", p, "--n-poles", "4", "--n-zeros", "2", "--json",
                         *extra)
    assert code == 0, err
    _check_modes(json.loads(out)["modes"])


def test_text_frf_whitespace_comment_header_and_several_outputs(tmp_path, capsys):
    f = np.linspace(0.5, 30, 400)
    H = _analytic(f)
    p = tmp_path / "two.dat"
    np.savetxt(p, np.column_stack([f, H.real, H.imag, 2 * H.real, 2 * H.imag]), fmt="%.17g",
               header="f a_re a_im b_re b_im")  # numpy writes "# f a_re ..."
    frf = read_measurement(p)
    assert frf.output_names == ("a", "b")
    np.testing.assert_allclose(frf.H[1], 2 * H, rtol=1e-15)
    code, out, err = run(capsys, "identify", p, "--output", "b", "--n-poles", "4",
                         "--n-zeros", "2", "--json")
    assert code == 0, err
    _check_modes(json.loads(out)["modes"])
    code, _, err = run(capsys, "identify", p, "--n-poles", "4", "--n-zeros", "2")
    assert code == 2 and "the FRF has outputs a, b: give --output" in err


# ---------------------------------------------------------------- raw text records


def test_raw_text_records_read_like_the_csv(record, tmp_path, capsys):
    p, t, u, y = record
    ref = read_record(p)
    data = np.column_stack([t, u, y])
    ws = tmp_path / "rec.dat"
    np.savetxt(ws, data, fmt="%.17g", header="t [s]  v_a [V]  eps")  # '# t [s] ...' line
    bare = tmp_path / "bare.txt"
    np.savetxt(bare, data, fmt="%.17g", delimiter="\t")
    for path, kw in ((ws, {}), (bare, {"columns": "t,v_a,eps"})):
        rec = read_record(path, **kw)
        assert rec.names == ("v_a", "eps") and rec.fs == pytest.approx(ref.fs, rel=1e-12)
        np.testing.assert_array_equal(rec.signal("eps"), ref.signal("eps"))
    assert read_record(ws).units["v_a"] == "V"
    code, out, err = run(capsys, "frf", bare, "--columns", "t,v_a,eps", "--input", "v_a",
                         "--output", "eps", "--json")
    assert code == 0, err
    d = json.loads(out)
    mem = frf_from_record(ref, "v_a", ["eps"])
    np.testing.assert_allclose(d["outputs"][0]["re"], mem.H[0].real, rtol=1e-12)


def test_a_record_with_a_force_column_f_stays_a_record(tmp_path):
    p = _table(tmp_path / "force.csv", "t,f,y", [np.arange(8) / 10, np.ones(8), np.zeros(8)])
    rec = read_measurement(p)
    assert rec.names == ("f", "y") and rec.fs == pytest.approx(10.0)


def test_frf_fmin_fmax_keeps_the_band(record, capsys):
    p, *_ = record
    code, out, err = run(capsys, "frf", p, "--input", "v_a", "--output", "eps", "--fmin", "2",
                         "--fmax", "8.5", "--json")
    assert code == 0, err
    f = np.array(json.loads(out)["f_hz"])
    full = frf_from_record(read_record(p), "v_a", ["eps"])
    np.testing.assert_array_equal(f, full.f[(full.f >= 2) & (full.f <= 8.5)])


def test_python_api_with_auto_gives_what_fsms_identify_gives(record, capsys):
    # the how-to's Python path and the CLI on the same file: one rule, the same numbers
    p, *_ = record
    code, out, err = run(capsys, "identify", p, "--input", "v_a", "--output", "eps",
                         "--n-poles", "2", "--n-zeros", "0", "--fmax", "20", "--json")
    assert code == 0, err
    d = json.loads(out)
    frf = frf_from_record(read_record(p), "v_a", ["eps"], estimator="auto")
    assert frf.method == d["frf_method"] == "lpm"
    np.testing.assert_allclose(_modes(d), _mem_modes(fit_tf(frf, 2, 0, fmax_hz=20)),
                               rtol=1e-12)


# ---------------------------------------------------------------- bad input: one line, exit 2


def _bad_files(tmp_path):
    f = np.linspace(0.5, 30, 50)
    H = _analytic(f)
    files = {}
    files["psd.uff"] = (_pyuff_frf(tmp_path / "psd.uff", func_type=9),
                        "found function type 9 (power spectral density)")
    files["nof.csv"] = (_table(tmp_path / "nof.csv", "gain [dB],phase [deg]",
                               [np.abs(H), np.angle(H)]), "FRF without frequencies")
    files["nophaseunit.csv"] = (_table(tmp_path / "nophaseunit.csv", "f,gain,phase",
                                       [f, np.abs(H), np.angle(H)]),
                                "has no unit: name it 'phase [deg]'")
    files["down.csv"] = (_table(tmp_path / "down.csv", "f,re,im", [f[::-1], H.real, H.imag]),
                         "FRF frequencies must increase")
    files["half.csv"] = (_table(tmp_path / "half.csv", "f,re", [f, H.real]),
                         "give re and im, or gain and phase")
    p = tmp_path / "nof.h5"
    with h5py.File(p, "w") as fh:
        fh.attrs["format"] = "fsms-frf"
        fh["H"] = H[None]
    files["nof.h5"] = (p, "FRF without frequencies")
    p = tmp_path / "new.h5"
    with h5py.File(p, "w") as fh:
        fh.attrs["format"] = "fsms-frf"
        fh.attrs["format_version"] = 99
    files["new.h5"] = (p, "FRF file format 99 is newer")
    p = tmp_path / "bare.txt"
    np.savetxt(p, np.column_stack([f, H.real]))
    files["bare.txt"] = (p, "first line must be a header")
    p = tmp_path / "word.dat"
    p.write_text("t u y\n0 1 2\n0.1 1 x2\n")
    files["word.dat"] = (p, "line 3, column 3 ('y'): cannot read 'x2' as a number")
    return files


@pytest.mark.parametrize("name", ["psd.uff", "nof.csv", "nophaseunit.csv", "down.csv",
                                  "half.csv", "nof.h5", "new.h5", "bare.txt", "word.dat"])
def test_bad_frf_and_text_files_one_line_exit_2(tmp_path, capsys, name):
    path, fragment = _bad_files(tmp_path)[name]
    args = ["--n-poles", "2", "--n-zeros", "0"]
    if name in ("bare.txt", "word.dat"):
        args += ["--input", "u", "--output", "y"]
    code, out, err = run(capsys, "identify", path, *args)
    assert code == 2, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert fragment in err, err


@pytest.mark.parametrize("args, fragment", [
    (["--estimator", "LPM"], "holds an FRF (welch), not a time record"),
    (["--output", "zz"], "output 'zz' not in this FRF; its outputs: eps"),
    (["--input", "Va"], "the FRF's input is 'v_a', not 'Va'"),
])
def test_identify_frf_file_bad_options_one_line_exit_2(record, tmp_path, capsys, args,
                                                       fragment):
    _, _, u, y = record
    p = write_frf(estimate_frf(u, y, FS, nperseg=256, input_name="v_a", output_names=["eps"]),
                  tmp_path / "F.h5")
    code, _, err = run(capsys, "identify", p, "--n-poles", "2", "--n-zeros", "0", *args)
    assert code == 2 and err.count("\n") == 1 and fragment in err, err


def test_frf_file_where_a_record_is_needed_and_record_without_channels(record, tmp_path,
                                                                      capsys):
    p, _, u, y = record
    h5 = write_frf(estimate_frf(u, y, FS, nperseg=256), tmp_path / "F.h5")
    code, _, err = run(capsys, "frf", h5, "--input", "u", "--output", "y")
    assert code == 2 and "holds an FRF, not a time record" in err and err.count("\n") == 1
    code, _, err = run(capsys, "identify", p, "--n-poles", "2", "--n-zeros", "0")
    assert code == 2 and err.count("\n") == 1
    assert "is a time record: give --input and --output (its channels: v_a, eps)" in err


def test_discrete_fit_of_an_frf_without_rate_asks_for_fs(tmp_path, capsys):
    p = _pyuff_frf(tmp_path / "a.uff")
    code, _, err = run(capsys, "identify", p, "--n-poles", "4", "--n-zeros", "2", "--discrete")
    assert code == 2 and "give dt (--fs HZ)" in err and err.count("\n") == 1, err
    code, out, err = run(capsys, "identify", p, "--n-poles", "4", "--n-zeros", "4",
                         "--discrete", "--fs", "200", "--json")
    assert code == 0, err
    assert json.loads(out)["fs"] == 200.0


# ---------------------------------------------------------------- greybox on an FRF file


def test_greybox_zoh_on_an_frf_without_rate_asks_for_fs(tmp_path, capsys):
    p = _pyuff_frf(tmp_path / "a.uff")
    code, _, err = run(capsys, "greybox", p, "--input", "force=Va", "--output", "acc",
                       "--free", "beam.EI")
    assert code == 2 and err.count("\n") == 1
    assert "--sampling zoh needs the sampling rate" in err and "give --fs HZ" in err

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def test_greybox_on_frf_file_equals_greybox_on_the_record(tmp_path, capsys):
    import bench_identify_greybox as bench

    from fsms.identify import Record, write_record

    rig, _ = bench.truth()
    va, y = bench.simulate_zoh(rig, 1, 500.0, 60.0)
    rec = write_record(Record(500.0, {"Va": va, "pot": y[0], "strain_v": y[2]}),
                       tmp_path / "rec.h5")
    h5 = tmp_path / "F.h5"
    code, _, err = run(capsys, "frf", rec, "--input", "Va", "--output", "pot,strain_v",
                       "--nperseg", "7500", "--out", h5)
    assert code == 0, err
    common = ["--output", "pot", "--output", "strain_v=gauge", "--free", "beam.EI",
              "--free", "servo.tach_gain=0.5:2", "--fmin", "0.3", "--fmax", "40", "--json"]
    code, out, err = run(capsys, "greybox", rec, "--nperseg", "7500", *common)
    assert code == 0, err
    a = json.loads(out)
    code, out, err = run(capsys, "greybox", h5, *common)
    assert code == 0, err
    b = json.loads(out)
    assert a["covariance"] == b["covariance"] == "jackknife"
    for k, v in a["parameters"].items():
        assert b["parameters"][k]["value"] == pytest.approx(v["value"], rel=1e-10)
        np.testing.assert_allclose(b["parameters"][k]["ci"], v["ci"], rtol=1e-8)
    assert a["notes"] == b["notes"] == []
    code, _, err = run(capsys, "greybox", h5, "--nperseg", "100", *common)
    assert code == 2 and "holds an FRF" in err and err.count("\n") == 1
