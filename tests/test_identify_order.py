"""Automatic model order (``fsms identify --n-poles auto``): 2 modes on the unitau noise
record (the simulator, as in test_identify_unitau) and on the DaISy robot arm; spurious
modes of an over-ordered fit flagged, their intervals "unbounded"."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from fsms.cli import main
from fsms.identify import Record, identify_file, write_record

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_identify_unitau as bench  # noqa: E402

# the DaISy record lives in shared/ beside the repository (as in CI)
DAISY = str(Path(__file__).resolve().parents[2] / "shared" / "data"
            / "daisy-96-009-robot-arm.csv")
needs_daisy = pytest.mark.skipif(not Path(DAISY).is_file(),
                                 reason="shared/data/ (DaISy record) not beside the repo")
FS, T = 500.0, 150.0


def run(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def unitau_csv(tmp_path_factory):
    """The unitau noise record of seed 0 (VirtualPlant, 20 dB output noise) as a file."""
    va, y, _ = bench.simulate(0, FS, T)
    rng = np.random.default_rng([0, 1])  # the bench's noise, as bench.noisy_frf adds it
    y = y - y.mean()
    y = y + rng.standard_normal(y.size) * np.std(y) / 10
    path = tmp_path_factory.mktemp("order") / "unitau_noise.csv"
    write_record(Record(FS, {"Va": va, "gauge": y}), path)
    return path


def test_auto_order_unitau_noise_record(unitau_csv):
    d = identify_file(unitau_csv, "Va", "gauge", "auto", None, fmin_hz=0.3, fmax_hz=40.0,
                      discrete=True)
    order = d["order"]
    assert order["n_modes"] == 2, order
    assert (d["n_poles"], d["n_zeros"]) == (order["n_poles"], order["n_zeros"])
    good = [m for m in d["modes"] if not m["spurious"] and m["f_hz"] <= 40.0]
    tv = bench.truth()
    assert len(good) == 2
    for m, f_true, z_true in zip(good, tv[[0, 2]], tv[[1, 3]]):
        assert m["f_hz"] == pytest.approx(f_true, rel=0.005)
        assert m["zeta"] == pytest.approx(z_true, rel=0.10)
    # the record of the choice: every order tried, the physical modes of each
    cands = order["candidates"]
    assert [c["n_poles"] for c in cands][:3] == [2, 4, 6]
    assert len(cands[0]["physical_hz"]) < 2
    assert "stay" in order["reason"]


@needs_daisy
def test_auto_order_daisy(capsys):
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "auto", "--discrete", "--fs", "1", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["order"]["n_modes"] == 2 and d["n_poles"] == 4 and d["n_zeros"] == 4
    # the arm's two resonances (the 4-pole fit of the issue: 0.0583 and 0.1267 cycles/sample)
    chosen = [c for c in d["order"]["candidates"] if c["n_poles"] == 4][0]
    assert chosen["physical_hz"] == pytest.approx([0.05825, 0.12672], rel=1e-3)
    # ... and the fit of that order by the method 'auto' chose (output error: periodic input)
    f = sorted(m["f_hz"] for m in d["modes"] if not m["spurious"])
    assert f == pytest.approx([0.05825, 0.12672], rel=5e-3)
    # text: the chosen order and why
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "auto", "--discrete", "--fs", "1")
    assert code == 0, err
    assert "order (--n-poles auto): 4 poles: 2 mode(s)" in out


@needs_daisy
def test_a_record_that_shows_no_order_says_so(capsys, tmp_path):
    """The first half of the arm (512 samples, discrete): no mode stays put from 2 to 6
    poles, so `auto` cannot read the order off it: a warning says so, no claimed modes."""
    rows = Path(DAISY).read_text().splitlines()
    half = tmp_path / "half.csv"
    half.write_text("\n".join(rows[:513]) + "\n")
    code, out, err = run(capsys, "identify", half, "--input", "u", "--output", "y",
                         "--n-poles", "auto", "--discrete", "--fs", "1", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["order"]["n_modes"] == 0
    assert any("the record does not show its order" in w and "give --n-poles" in w
               for w in d["warnings"])


@needs_daisy
def test_over_ordered_fit_flags_spurious_modes(capsys):
    # the case: the frequency-domain fit of 12 poles ('auto' picks the OE fit here)
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "12", "--n-zeros", "12", "--discrete", "--fs", "1",
                         "--method", "frequency", "--json")
    assert code == 0, err
    d = json.loads(out)
    spur = [m for m in d["modes"] if m["spurious"]]
    assert spur, d["modes"]
    for m in spur:
        assert m["flags"]
        if m["zeta_ci"] == [None, None]:
            assert any("not bounded" in fl for fl in m["flags"])
    # the one at the stability bound (zeta ~1e-9 in this fit) is among them
    assert any(m["zeta"] < 1e-6 for m in spur)
    assert any("spurious" in w for w in d["warnings"])
    assert not any("record >=" in w and "spurious" not in w and
                   any(f"{m['f_hz']:.4g} Hz mode" in w for m in spur) for w in d["warnings"])
    # the two real modes are still there, not flagged
    assert len([m for m in d["modes"] if not m["spurious"] and m["f_hz"] < 0.2]) >= 2
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "12", "--n-zeros", "12", "--discrete", "--fs", "1",
                         "--method", "frequency")
    assert code == 0, err
    assert "unbounded" in out and "(spurious)" in out
    assert "e-314" not in out and "e+295" not in out


@needs_daisy
def test_auto_order_bad_input(capsys):
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "auto", "--n-zeros", "3", "--fs", "1")
    assert code == 2 and "leave out" in err and "Traceback" not in err
    code, out, err = run(capsys, "identify", DAISY, "--input", "u", "--output", "y",
                         "--n-poles", "many", "--n-zeros", "3", "--fs", "1")
    assert code == 2 and "integer or 'auto'" in err
