"""Result files (CSV, HDF5), input CSVs, plots and the ``fsms simulate`` command."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from fsms import build_model, load_params
from fsms.cli import main
from fsms.io import read_signal_csv
from fsms.simulate import SimulationResult, simulate, sweep, tip_deflection


@cache
def result():
    m = build_model(load_params("table1").with_model(n_modes=2))
    return simulate(m, 0.3, x0=tip_deflection(m, 0.01), torque=sweep(0.01, 1, 5, 0.3),
                    dt=1e-2, label="io test")


@pytest.mark.parametrize("suffix", [".csv", ".h5"])
def test_result_round_trip(tmp_path, suffix):
    res = result()
    path = res.save(tmp_path / f"run{suffix}")
    back = SimulationResult.read(path)
    for name in ("t", "q", "qd", "qdd", "u", "base", "energy", "coupling_momentum"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.outputs.keys() == res.outputs.keys()
    for k in res.outputs:
        np.testing.assert_array_equal(back.outputs[k], res.outputs[k])
    assert back.dofs == res.dofs and back.status == res.status
    md = back.metadata
    assert md["fsms_version"] and md["params"]["name"] == "table1"
    assert md["model"] == {"formulation": "full", "n_links": 1, "n_modes": 2,
                           "basis": "polynomial", "dofs": ["q_r1", "q_f1", "q_f2"]}
    assert md["label"] == "io test" and "sweep" in md["inputs"]["torque_1"]
    assert not back.t.flags.writeable


def test_csv_has_the_documented_columns(tmp_path):
    path = result().to_csv(tmp_path / "run.csv")
    header = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][0]
    cols = header.split(",")
    for c in ("t", "q_r1", "q_f1", "q_f2", "tip_displacement", "strain", "tip_acceleration",
              "energy", "joint_angle_1", "torque_1", "coupling_momentum_1"):
        assert c in cols
    assert cols[0] == "t"


def test_unknown_extension_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="use .csv, .h5 or .hdf5"):
        result().save(tmp_path / "run.txt")


def test_plot_writes_a_png(tmp_path):
    path = tmp_path / "fig.png"
    result().plot(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_read_signal_csv(tmp_path):
    p = tmp_path / "u.csv"
    p.write_text("# torques\nt,u_1,u_2\n0,1,10\n0.5,2,20\n1.0,3,30\n")
    names, sigs = read_signal_csv(p)
    assert names == ["u_1", "u_2"]
    np.testing.assert_array_equal(sigs[1](np.array([0.2, 0.5, 0.7, 5.0])), [10, 20, 20, 30])


@pytest.mark.parametrize("text, message", [
    ("t,u\n0,1\n0.1,\n", "line 3: missing value in column 'u'"),
    ("t,u\n0,1\n0.1,nan\n", "line 3: missing value in column 'u'"),
    ("t,u\n0,1\n0.2,2\n0.1,3\n", "line 4: time 0.1 s is not after the previous 0.2 s"),
    ("t,u\n0,1\n0,2\n", "line 3: time 0 s is not after"),
    ("t,u\n0,1\n0.1,abc\n", "line 3: column 'u' is not a number"),
    ("0,1\n0.1,2\n", "expected a header row"),
    ("t,u\n0,1,2\n", "line 2: 3 values, header has 2 columns"),
    ("t\n0\n", "need a time column and at least one signal column"),
])
def test_read_signal_csv_errors(tmp_path, text, message):
    p = tmp_path / "u.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_signal_csv(p)


# ------------------------------------------------------------------ CLI


def test_cli_simulate_csv_json_and_plot(tmp_path, capsys):
    out, fig = tmp_path / "run.csv", tmp_path / "run.png"
    rc = main(["simulate", "--params", "table1", "--modes", "2", "--duration", "0.5",
               "--tip-impulse", "1e-3", "--joint", "locked", "--out", str(out),
               "--plot", str(fig), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples"] == 501 and summary["status"] == "success"
    assert summary["energy_drift"] < 1e-6 and summary["wall_time_s"] > 0
    back = SimulationResult.read(out)
    assert back.t.size == 501 and back.metadata["joints"] == ["locked"]
    assert fig.stat().st_size > 0


def test_cli_simulate_excitations_to_hdf5(tmp_path, capsys):
    out = tmp_path / "run.h5"
    rc = main(["simulate", "-p", "table1", "-n", "2", "-T", "1", "--excite", "random",
               "--amplitude", "0.02", "--band", "1,30", "--base-slew", "10",
               "--slew-time", "0.5", "--out", str(out)])
    assert rc == 0
    assert "saved" in capsys.readouterr().out
    back = SimulationResult.read(out)
    assert back.metadata["joints"] == ["torque"]
    assert np.std(back.u[:, 0]) > 0.01 and np.max(back.base[:, 3]) > 0


def _bad_csv(tmp_path, kind):
    p = tmp_path / f"{kind}.csv"
    p.write_text({"missing": "t,u_1\n0,0.1\n0.1,\n0.2,0.3\n",
                  "unsorted": "t,u_1\n0,0.1\n0.2,0.2\n0.1,0.3\n"}[kind])
    return str(p)


@pytest.mark.parametrize("args, message", [
    (["--q0", "nan"], "--q0"),
    (["--tip-deflection", "nan"], "deflection must be finite"),
    (["--joint", "welded"], "unknown joint condition 'welded'"),
    (["--duration", "-1"], "duration must be > 0"),
    (["--torque", "missing"], "line 3: missing value in column 'u_1'"),
    (["--torque", "unsorted"], "line 4: time 0.1 s is not after"),
    (["--excite", "noise"], "--excite: expected random or sweep"),
    (["--out", "run.txt"], "--out: use a .csv, .h5 or .hdf5"),
    (["--method", "euler"], "unknown method 'euler'"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    args = [_bad_csv(tmp_path, a) if a in ("missing", "unsorted") else a for a in args]
    base = ["simulate", "-p", "table1", "-n", "2", "-T", "0.1", "--out",
            str(tmp_path / "x.csv")]
    rc = main(base + args)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert message in err


def test_cli_failed_run_saves_the_partial_result(tmp_path, capsys):
    out = tmp_path / "fail.csv"
    rc = main(["simulate", "-p", "table1", "-T", "1", "--tip-impulse", "1e-3",
               "--method", "rk4", "--dt", "2e-3", "--substeps", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.count("\n") == 1 and "integration stopped at t =" in err
    assert "partial result saved to" in err
    back = SimulationResult.read(out)
    assert back.status == "failed" and 1 < back.t.size < 501
    assert back.message in err
