"""fsms frf / identify / damping: JSON outputs and one-line errors with exit code 2."""

import json
from pathlib import Path

import numpy as np
import pytest

from fsms.cli import main

# the DaISy record lives in shared/ beside the repository (as in CI)
DAISY = str(Path(__file__).resolve().parents[2] / "shared" / "data"
            / "daisy-96-009-robot-arm.csv")
needs_daisy = pytest.mark.skipif(not Path(DAISY).is_file(),
                                 reason="shared/data/ (DaISy record) not beside the repo")


def run(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@needs_daisy
def test_identify_daisy_json(capsys, tmp_path):
    png = tmp_path / "fit.png"
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "4", "--n-zeros", "4", "--fs", "1", "--json", "--plot", png)
    assert code == 0, err
    d = json.loads(out)
    assert len(d["modes"]) == 2 and d["fit_percent"] >= 90
    for m in d["modes"]:
        assert set(m) >= {"f_hz", "zeta", "f_ci", "zeta_ci"}
        assert m["f_ci"][0] < m["f_hz"] < m["f_ci"][1]
    assert len(d["den"]) == 5 and d["den"][0] == 1.0
    assert png.read_bytes()[:4] == b"\x89PNG"


@needs_daisy
def test_frf_json_and_uff_out(capsys, tmp_path):
    out_uff = tmp_path / "frf.uff"
    code, out, err = run(capsys, "frf", DAISY, "--input", "u", "--output", "y", "--fs", "1",
                         "--periodic", "--json", "--out", out_uff)
    assert code == 0, err
    d = json.loads(out)
    assert d["method"] == "periodic" and d["info"]["period_samples"] == 1024
    assert out_uff.stat().st_size > 1000
    # a given period overrides the detection (blocks of 256 samples, 4 of them)
    code, out, err = run(capsys, "frf", DAISY, "--input", "u", "--output", "y", "--fs", "1",
                         "--period", "256", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["info"]["period_samples"] == 256 and d["info"]["n_periods"] == 4


def test_damping_json(capsys, tmp_path):
    fs, z = 200.0, 0.038
    t = np.arange(4000) / fs
    x = np.exp(-z * 4 * np.pi * t) * np.sin(4 * np.pi * np.sqrt(1 - z * z) * t)
    x += np.random.default_rng(0).standard_normal(t.size) * np.sqrt(np.mean(x**2)) / 10
    p = tmp_path / "decay.csv"
    np.savetxt(p, np.column_stack([t, x]), delimiter=",", header="t,q_f", comments="")
    png = tmp_path / "decay.png"
    code, out, err = run(capsys, "damping", p, "--signal", "q_f", "--method", "logdec",
                         "--json", "--plot", png)
    assert code == 0, err
    assert png.stat().st_size > 5000 and png.read_bytes()[:4] == b"\x89PNG"
    (m,) = json.loads(out)["modes"]
    assert m["zeta"] == pytest.approx(z, rel=0.05)
    assert m["zeta_ci"][0] < m["zeta"] < m["zeta_ci"][1]


def _ok(tmp_path):
    rng = np.random.default_rng(0)
    rows = "\n".join(f"{a:.6f},{b:.6f}" for a, b in rng.standard_normal((300, 2)))
    return _csv(tmp_path, "ok.csv", "u,y\n" + rows + "\n")


def _csv(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("make, args, fragment", [
    (lambda d: _csv(d, "nan.csv", "u,y\n1,2\nnan,3\n" + "1,2\n" * 40),
     ["frf", "--input", "u", "--output", "y", "--fs", "1", "--nperseg", "8"], "NaN"),
    (lambda d: _csv(d, "t.csv", "t,u,y\n0,1,2\n0.1,2,3\n0.3,3,4\n0.4,1,1\n"),
     ["frf", "--input", "u", "--output", "y"], "not uniformly sampled"),
    (lambda d: _csv(d, "c.csv", "u,y\n" + "1,2\n1,3\n" * 40),
     ["frf", "--input", "u", "--output", "y", "--fs", "1", "--nperseg", "8"], "is constant"),
    (lambda d: _csv(d, "s.csv", "u,y\n" + "1,2\n2,3\n" * 20),
     ["frf", "--input", "u", "--output", "y", "--fs", "1", "--nperseg", "256"],
     "fewer than one segment"),
    (_ok, ["frf", "--input", "u", "--output", "acc", "--fs", "1"],
     "column 'acc' not found"),
    (lambda d: _csv(d, "bad.uff", "    -1\n    58\nthis is not a uff file\n"),
     ["frf", "--input", "u", "--output", "y"], "UFF"),
    (_ok, ["identify", "--input", "u", "--output", "y", "--n-poles", "2",
                       "--n-zeros", "5", "--fs", "1"], "n_zeros must be between"),
    (_ok, ["damping", "--signal", "y", "--fs", "1", "--method", "prony"],
     "method must be one of"),
    (_ok, ["frf", "--input", "u", "--output", "y", "--fs", "1",
                       "--estimator", "H5"], "estimator must be one of"),
])
def test_bad_input_exit_2_one_line(capsys, tmp_path, make, args, fragment):
    path = make(tmp_path)
    code, out, err = run(capsys, args[0], path, *args[1:])
    assert code == 2, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert fragment in err


def test_identify_random_excitation_csv(capsys, tmp_path):
    # Welch path: white noise through 1/(s^2 + 2 zeta w s + w^2), 5 Hz, zeta 0.05
    import scipy.signal as sg

    fs, wn, z = 100.0, 2 * np.pi * 5.0, 0.05
    t = np.arange(40_000) / fs
    rng = np.random.default_rng(7)
    u = rng.standard_normal(t.size)
    y = sg.lsim(([wn**2], [1, 2 * z * wn, wn**2]), u, t)[1]
    y += rng.standard_normal(t.size) * np.std(y) / 10
    p = tmp_path / "rand.csv"
    np.savetxt(p, np.column_stack([t, u, y]), delimiter=",", header="t,v_a,eps", comments="")
    code, out, err = run(capsys, "identify", p, "--input", "v_a", "--output", "eps",
                         "--n-poles", "2", "--n-zeros", "0", "--fmax", "20", "--json")
    assert code == 0, err
    d = json.loads(out)
    (m,) = d["modes"]
    assert not d["periodic"]
    assert m["f_hz"] == pytest.approx(5.0, rel=0.005) and m["zeta"] == pytest.approx(z, rel=0.1)
    # lsim of the model from rest vs the noisy output: the noise alone caps the fit at
    # 100 (1 - 0.1 / sqrt(1.01)) = 90.05 % for 20 dB SNR
    assert d["fit_percent"] == pytest.approx(100 * (1 - 0.1 / np.sqrt(1.01)), abs=0.5)
