"""`fsms move-map` (issue 20, acceptance 4): every cell of the settling-time map is the
single `fsms move` run of its scenario; threads change nothing; the settling definition
against a closed-form decay; cells outside the validity envelope are the ones the
geometrically exact reference puts outside it (docs/bench-stiffening.md)."""

import csv
import json
import math

import numpy as np
import pytest

from fsms import build_model, load_params
from fsms.cli import main
from fsms.cli.move import run_move
from fsms.control.move import settling_time
from fsms.control.move_map import settling_map
from fsms.errors import InputError


@pytest.fixture(scope="module")
def table1():
    return build_model(load_params("table1"))


@pytest.mark.parametrize("shaper", ["none", "zvd"])
def test_cells_are_single_moves(table1, shaper):
    qs, ts = [0.0, math.pi / 2], [2.2, 2.6]  # inside the validity envelope
    m = settling_map(table1, qs, ts, shaper=shaper, tol=1e-3, settle=2.0, threads=2)
    key = "none" if shaper == "none" else "shaping"
    for i, q in enumerate(qs):
        for j, t in enumerate(ts):
            s, _ = run_move(table1, math.pi / 2, t, shaper=shaper, q0=[q], settle=2.0,
                            tolerances=(1e-3,))
            ref = s["strategies"][key]
            st = ref["settling_time_s"]["0.001"]
            got = m.settling_s[i, j]
            assert (st is None and math.isnan(got)) or got == pytest.approx(st, abs=1e-12)
            assert m.residual_m[i, j] == pytest.approx(ref["residual_end_point_m"], rel=1e-9)
            assert m.move_s[i, j] == pytest.approx(ref["move_time_s"], rel=1e-12)
    # the first locked mode of table1 over the configuration (issue 20: 1.92 -> 2.32 Hz)
    assert m.first_mode_hz == pytest.approx([1.920, 2.324], abs=2e-3)
    if shaper == "zvd":  # shaped on the exact mode, the slow moves settle (undamped rig)
        assert np.all(m.settled)
    else:  # unshaped, the undamped rig settles to 1 mm only where a slew time hits a
        # spectral zero of the quintic at that configuration's frequency
        assert not m.settled[0].any() and m.settled[1, 1]
    assert not m.outside.any()


def test_threads_do_not_change_the_map(table1):
    kw = dict(q_r=[0.3, 1.2], move_times=[0.8, 1.5, 2.5], shaper="zv", settle=1.5)
    one = settling_map(table1, threads=1, **kw)
    two = settling_map(table1, threads=2, **kw)
    np.testing.assert_array_equal(one.residual_m, two.residual_m)
    np.testing.assert_array_equal(one.settling_s, two.settling_s)
    assert one.settling_s.shape == (2, 3)


def test_settling_time_of_an_exponential_decay():
    # err = A exp(-t / tau) falls below tol at tau ln(A / tol): the first sample after it
    t = np.arange(0.0, 5.0, 1e-3)
    err = 0.02 * np.exp(-t / 0.4)
    exact = 0.4 * math.log(0.02 / 1e-3)
    assert settling_time(t, err, 1e-3, 0.5) == pytest.approx(exact, abs=1e-3)
    assert settling_time(t, err, 1.0, 0.5) == 0.0
    # still above the tolerance at the end, or below it for less than the hold: not settled
    assert settling_time(t, err, 1e-12, 0.5) is None
    assert settling_time(t, err, 0.02 * math.exp(-4.8 / 0.4), 0.5) is None


def test_envelope_marks_the_moves_the_reference_rejects(table1):
    # docs/bench-stiffening.md, joint 0: 90 deg in 0.5 s is 64 % off the exact beam (peak
    # tip slope 1.16 rad), 90 deg in 3 s within 0.01 %; the unshaped map marks the first
    m = settling_map(table1, [0.0], [0.5, 3.0], settle=1.0, threads=1)
    assert m.outside.tolist() == [[True, False]]


def test_cells_fsms_move_refuses_are_marked(table1):
    # table1, joint at pi/2, 90 deg in 1 s: 2.6 % off the exact beam (docs/bench-stiffening.md)
    m = settling_map(table1, [math.pi / 2], [1.0], settle=1.0, threads=1)
    assert m.outside.tolist() == [[True]]
    with pytest.raises(InputError, match="outside what fsms models within 1 %"):
        run_move(table1, math.pi / 2, 1.0, q0=[math.pi / 2], settle=1.0)


def test_bad_map_input(table1):
    with pytest.raises(InputError, match="shaper"):
        settling_map(table1, [0.0], [1.0], shaper="zz")
    with pytest.raises(InputError, match="move_times"):
        settling_map(table1, [0.0], [2.0, 1.0])
    with pytest.raises(InputError, match="tol"):
        settling_map(table1, [0.0], [1.0], tol=-1)
    with pytest.raises(InputError, match="threads"):
        settling_map(table1, [0.0], [1.0], threads=0)


def test_move_map_cli(capsys, tmp_path, table1):
    png, out = tmp_path / "map.png", tmp_path / "map.csv"
    code = main(["move-map", "-p", "table1", "--q-r", "0:pi/2:2", "--times", "1:2:2",
                 "--shaper", "zvd", "--settle", "2", "--json", "--plot", str(png),
                 "--out", str(out)])
    res = capsys.readouterr()
    assert code == 0, res.err
    r = json.loads(res.out)
    assert r["cells"] == 4 and r["q_r_rad"] == pytest.approx([0, math.pi / 2])
    assert png.stat().st_size > 10_000
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 4
    assert float(rows[0]["settling_time_s"]) == pytest.approx(r["settling_time_s"][0][0])
    s, _ = run_move(table1, math.pi / 2, 1.0, shaper="zvd", q0=[0.0], settle=2.0)
    assert r["settling_time_s"][0][0] == pytest.approx(
        s["strategies"]["shaping"]["settling_time_s"]["0.001"], abs=1e-12)


@pytest.mark.parametrize("args, message", [
    (["--q-r", "0:pi/2"], "--q-r"), (["--times", "3:1:4"], "--times"),
    (["--tol", "1e-3,1e-4"], "--tol"), (["--shaper", "xx"], "shaper"),
    (["--workers", "0"], "--workers"), (["--scheduler", "not an address"], "scheduler"),
])
def test_move_map_cli_bad_input(capsys, args, message):
    code = main(["move-map", "-p", "table1", "--q-r", "0", "--times", "1", *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_dask_cluster_gives_the_same_cells(table1):
    distributed = pytest.importorskip("dask.distributed")  # optional third-party extra
    kw = dict(q_r=[0.0, 1.0], move_times=[1.0, 2.0], shaper="zv", settle=1.0)
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2,
                            dashboard_address=None) as client:
        on_dask = settling_map(table1, client=client, **kw)
    local = settling_map(table1, threads=1, **kw)
    np.testing.assert_array_equal(on_dask.residual_m, local.residual_m)
    np.testing.assert_array_equal(on_dask.settling_s, local.settling_s)
    assert on_dask.workers.startswith("dask")
