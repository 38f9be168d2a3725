"""Measured-data readers/writers: round trips through each format and one-line errors."""

from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.io import savemat

from fsms.identify import DataError, Record, read_frf, read_record, write_frf, write_record
from fsms.identify.frf import estimate_frf

# the DaISy record lives in shared/ beside the repository (as in CI)
DAISY = str(Path(__file__).resolve().parents[2] / "shared" / "data"
            / "daisy-96-009-robot-arm.csv")
needs_daisy = pytest.mark.skipif(not Path(DAISY).is_file(),
                                 reason="shared/data/ (DaISy record) not beside the repo")


def _rec():
    rng = np.random.default_rng(0)
    return Record(250.0, {"u": rng.standard_normal(500), "acc": rng.standard_normal(500)},
                  units={"u": "V", "acc": "m/s^2"}, gains={"acc": 2.5})


@needs_daisy
def test_daisy_csv_reads_with_fs():
    rec = read_record(DAISY, fs=1.0)
    assert rec.names == ("u", "y") and rec.n_samples == 1024 and rec.fs == 1.0
    assert rec.signal("u")[0] == pytest.approx(0.22183165, rel=1e-12)
    with pytest.raises(DataError, match="no time column and no sampling rate"):
        read_record(DAISY)


@pytest.mark.parametrize("ext", [".csv", ".h5", ".mat", ".uff"])
def test_round_trip(tmp_path, ext):
    rec = _rec()
    path = write_record(rec, tmp_path / f"r{ext}")
    back = read_record(path)
    assert back.fs == pytest.approx(250.0, rel=1e-9)
    for n in rec.names:  # calibrated values survive every format (exact in text at %.17g)
        np.testing.assert_allclose(back.signal(n), rec.signal(n), rtol=1e-6, atol=1e-9)
    if ext in (".h5",):
        assert back.gains["acc"] == 2.5 and back.units["acc"] == "m/s^2"
    if ext == ".csv":
        assert back.units["acc"] == "m/s^2"


def test_mat_v73_via_h5py(tmp_path):
    # MATLAB v7.3 files are HDF5 with column-major arrays; write one the way MATLAB does
    p = tmp_path / "v73.mat"
    x = np.arange(64.0)
    with h5py.File(p, "w") as fh:
        fh["u"] = x[None, :]  # MATLAB stores a 64x1 column as a (1, 64) dataset
        fh["y"] = 2 * x[None, :]
        fh["fs"] = np.array([[100.0]])
    rec = read_record(p)
    assert rec.fs == 100.0 and set(rec.names) == {"u", "y"}
    np.testing.assert_array_equal(rec.signal("y"), 2 * x)


def test_mat_v5_matrix_and_dt(tmp_path):
    p = tmp_path / "v5.mat"
    savemat(p, {"X": np.column_stack([np.ones(10), np.arange(10.0)]), "dt": 0.01})
    rec = read_record(p)
    assert rec.fs == pytest.approx(100.0) and rec.names == ("X_1", "X_2")


def test_frf_uff_and_h5_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    u = rng.standard_normal(4096)
    Y = np.vstack([np.convolve(u, [1, 0.5])[:4096], np.convolve(u, [0.2, -1])[:4096]])
    frf = estimate_frf(u, Y, 100.0, nperseg=256, output_names=["a", "b"])
    for name in ("f.uff", "f.h5"):
        write_frf(frf, tmp_path / name)
        back = read_frf(tmp_path / name)
        assert back.output_names == ("a", "b")
        np.testing.assert_allclose(back.f, frf.f, rtol=1e-12)
        np.testing.assert_allclose(back.H, frf.H, rtol=1e-10)
        np.testing.assert_allclose(np.nan_to_num(back.coherence), np.nan_to_num(frf.coherence),
                                   rtol=1e-10, atol=1e-12)


def test_time_column_and_units(tmp_path):
    p = tmp_path / "t.csv"
    t = np.arange(100) / 50.0
    np.savetxt(p, np.column_stack([t, np.sin(t), np.cos(t)]), delimiter=",",
               header="time [s],v_a [V],eps", comments="")
    rec = read_record(p, gains={"eps": 1e-6})
    assert rec.fs == pytest.approx(50.0) and rec.units["v_a"] == "V"
    assert rec.signal("eps")[0] == pytest.approx(1e-6)


@pytest.mark.parametrize("header", ["x", "gauge [V]", "tip_acc"])
def test_single_column_csv(tmp_path, header):
    # one column has no delimiter for the sniffer to find (a decay for `fsms damping`)
    p = tmp_path / "one.csv"
    p.write_text(header + "\n" + "".join(f"{v:.17g}\n" for v in np.linspace(-1, 1, 50)))
    rec = read_record(p, fs=10.0)
    assert len(rec.names) == 1 and rec.signal(rec.names[0]).size == 50
    assert rec.signal(rec.names[0])[0] == -1.0


@pytest.mark.parametrize("content, fs, fragment", [
    ("u,y\n1,2\nnan,3\n4,5\n", 1.0, "channel 'u' has 1 NaN/inf samples (first at sample 1)"),
    ("t,u\n0,1\n0.1,2\n0.25,3\n0.3,4\n", None, "not uniformly sampled"),
    ("u,y\n1,2\n3\n", 1.0, "line 3 has 1 fields"),
    ("1,2\n3,4\n", 1.0, "first line must be a header"),
    ("u,y\n", 1.0, "no data rows"),
    ("u,y\n1,2\n", -3, "fs must be positive"),
])
def test_bad_csv(tmp_path, content, fs, fragment):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(ValueError) as e:
        read_record(p, fs=fs)
    assert fragment in str(e.value) and "\n" not in str(e.value)


def test_missing_column_and_corrupted_uff(tmp_path):
    with pytest.raises(DataError, match="column 'z' not found; available: u, acc"):
        _rec().signal("z")
    p = tmp_path / "bad.uff"
    write_record(_rec(), p)
    raw = p.read_bytes()
    # cut inside the first dataset, and inside the second (pyuff alone then returns the
    # first channel only, as if the file had one)
    for frac in (0.1, 1 / 3, 0.6, 0.9, 0.999):
        p.write_bytes(raw[: int(len(raw) * frac)])
        with pytest.raises(DataError, match="cannot read UFF file|no UFF 58") as e:
            read_record(p)
        assert "\n" not in str(e.value)
    with pytest.raises(DataError, match="unknown data format"):
        read_record(tmp_path / "x.xlsx")


def test_generic_hdf5_run_file(tmp_path):
    # a run/simulation file written by another tool: time dataset, units as attributes
    p = tmp_path / "run.h5"
    t = np.arange(200) / 400.0
    with h5py.File(p, "w") as fh:
        g = fh.create_group("signals")
        g["t"] = t
        g["V_a"] = np.sin(2 * np.pi * 5 * t)
        g["V_a"].attrs["unit"] = "V"
        g["strain"] = np.cos(2 * np.pi * 5 * t)
        g["strain"].attrs["gain"] = 1e-3
        fh["meta/notes"] = np.arange(3.0)  # other lengths are ignored
    rec = read_record(p)
    assert rec.fs == pytest.approx(400.0) and set(rec.names) == {"V_a", "strain"}
    assert rec.units["V_a"] == "V" and rec.signal("strain")[0] == pytest.approx(1e-3)
