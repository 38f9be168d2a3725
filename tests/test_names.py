"""One vocabulary (issue 15, acceptance 5): the signal-name registry, and the same signal
under the same name in a simulation CSV, its HDF5, a real-time log and a controller's
inputs, every name registered with a unit; the deprecated spellings still read."""

from __future__ import annotations

import json
import warnings

import h5py
import numpy as np
import pytest

from fsms import build_model, load_params
from fsms import names as sn
from fsms.control.base import Controller
from fsms.errors import InputError
from fsms.realtime import read_log, run
from fsms.simulate import SimulationResult, VirtualPlant, run_sampled

# the signals every one of the four places carries
SHARED = ("q_r1", "qd_r1", "pot", "acc", "gauge")
# ... and those the result files and the log carry (the controller gets them in real time)
SHARED_FILES = SHARED + ("strain", "tip_displacement", "Va")


# ---------------------------------------------------------------- the registry


def test_registry_units_and_kinds():
    assert sn.unit("q_r1") == "rad" and sn.lookup("q_r1").kind == "joint angle"
    assert sn.unit("qd_r2") == "rad/s" and sn.unit("qdd_r3") == "rad/s^2"
    assert sn.unit("q_f1") == "m" and sn.lookup("q_f4").kind == "modal coordinate"
    assert sn.unit("tip_displacement") == "m"
    assert sn.lookup("tip_displacement").kind == "displacement"
    assert sn.unit("tip_acceleration") == "m/s^2" and sn.unit("strain") == "-"
    for v in ("pot", "acc", "gauge", "Va"):
        assert sn.unit(v) == "V" and sn.lookup(v).kind == "voltage"
    assert sn.unit("torque_2") == "N m" and sn.unit("coupling_momentum_1") == "kg m/s"
    assert all(sn.lookup(n).kind in sn.KINDS
               for n in ("t", "energy", "tap", "base_rdot", "q_f2", "enc", "state"))
    assert sn.rate_name("q_f2") == "qd_f2" and sn.accel_name("q_r1") == "qdd_r1"
    assert sn.lookup("q_r1").to_dict()["unit"] == "rad"


def test_unknown_and_deprecated_names():
    with pytest.raises(InputError, match="unknown signal name 'bogus'"):
        sn.lookup("bogus")
    with pytest.raises(InputError, match="renamed 'qd_r1'"):
        sn.lookup("dq_r1")
    assert not sn.is_known("dq_r1") and not sn.is_known("q_f")  # aliases, not names
    with pytest.warns(DeprecationWarning, match="'dq_r1' is deprecated; use 'qd_r1'"):
        assert sn.canonical("dq_r1") == "qd_r1"
    with pytest.warns(DeprecationWarning):
        assert sn.canonical("q_f") == "tip_displacement"
    with pytest.warns(DeprecationWarning):
        assert sn.canonical("torque2") == "torque_2"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert sn.canonical("qd_r1") == "qd_r1" and sn.canonical("whatever") == "whatever"
        assert sn.canonical("q_f1") == "q_f1"  # a modal coordinate stays one


def test_signals_dict_answers_old_keys():
    y = sn.Signals({"qd_r1": 0.5, "tip_displacement": 2e-3})
    with pytest.warns(DeprecationWarning):
        assert y["dq_r1"] == 0.5
    with pytest.warns(DeprecationWarning):
        assert y.get("q_f") == 2e-3
    assert "dq_r1" in y and "dq_r2" not in y and y.get("nothing", 7) == 7
    with pytest.raises(KeyError):
        y["dq_r2"]


# ---------------------------------------------------------------- acceptance 5


class _Recorder(Controller):
    """Open loop (Va = 0) that records the names of the measurements it is given."""

    def __init__(self, dt):
        super().__init__(dt)
        self.seen: set[str] = set()

    def update(self, t, y):
        self.seen.update(y)
        return {"Va": 0.0}


class _Demand(Controller):
    """In the real-time loop: fails the run (controller error) unless its inputs carry the
    shared names, and never gets an old spelling."""

    def update(self, t, y):
        missing = [n for n in SHARED + ("strain", "tip_displacement") if n not in dict(y)]
        old = [n for n in dict(y) if not sn.is_known(n)]
        if missing or old:
            raise KeyError(f"inputs missing {missing}, unregistered {old}")
        return {"Va": 0.0}


@pytest.fixture(scope="module")
def sim_run():
    rig = load_params("unitau")
    model = build_model(rig)
    plant = VirtualPlant(rig, model)
    plant.reset(np.r_[0.0, 1e-3, np.zeros(model.n - 2)])
    ctrl = _Recorder(1e-3)
    res = run_sampled(plant, 1e-3, 0.05, ctrl)
    return res, ctrl


def _csv_columns(path):
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            return line.split(",")
    raise AssertionError("no header")


def test_same_names_in_csv_hdf5_log_and_controller(tmp_path, sim_run):
    res, ctrl = sim_run
    csv_cols = _csv_columns(res.to_csv(tmp_path / "sim.csv"))
    with h5py.File(res.to_hdf5(tmp_path / "sim.h5"), "r") as f:
        h5_cols = list(f["samples"])
        h5_units = {k: f["samples"][k].attrs["unit"] for k in h5_cols}
    assert csv_cols == h5_cols == list(res.columns())  # same names, same order

    rt = run(rig="unitau", controller=_Demand(1e-3), rate_hz=1000.0,
             log=tmp_path / "rt.h5", duration=0.2)
    assert rt.stop_reason == "completed"  # _Demand found every name it needs
    log = read_log(tmp_path / "rt.h5")

    for name in SHARED:
        assert name in csv_cols and name in h5_cols and name in log.samples, name
        assert name in ctrl.seen, name
    for name in SHARED_FILES:
        assert name in csv_cols and name in log.samples, name
        assert h5_units[name] == log.units[name] == sn.unit(name), name
    # a modal coordinate in the simulation; no tip displacement named like one in the log
    assert "q_f1" in csv_cols and sn.lookup("q_f1").kind == "modal coordinate"
    assert not [n for n in log.samples if n.startswith("q_f")]

    # every name used anywhere is registered, with a unit
    used = set(csv_cols) | set(h5_cols) | set(log.samples) | ctrl.seen
    assert all(sn.is_known(n) for n in used), sorted(n for n in used if not sn.is_known(n))
    for n in used:
        assert sn.unit(n), n
    for n in log.samples:
        assert log.units[n] == sn.unit(n), n
    for n in h5_cols:
        assert h5_units[n] == sn.unit(n), n


# ---------------------------------------------------------------- old files still read


def test_old_hdf5_layout_and_old_csv_names_read(tmp_path, sim_run):
    res = sim_run[0]
    # format 1 HDF5: 2-D datasets whose columns were numbered (q/0, q/1, ...)
    p = tmp_path / "old.h5"
    info = json.loads(json.dumps({"format": 1, "dofs": list(res.dofs),
                                  "outputs": list(res.outputs), "n_links": res.n_links,
                                  "n_modes": res.n_modes, "status": res.status,
                                  "message": res.message, "events": []}))
    with h5py.File(p, "w") as f:
        for name in ("t", "q", "qd", "qdd", "u", "base", "energy", "coupling_momentum"):
            f.create_dataset(name, data=getattr(res, name))
        g = f.create_group("outputs")
        for k, v in res.outputs.items():
            g.create_dataset(k, data=v)
        f.attrs["fsms_format"] = 1
        f.attrs["metadata"] = json.dumps({"label": "old"})
        f.attrs["result"] = json.dumps(info)
    old = SimulationResult.read(p)
    for name in ("t", "q", "qd", "qdd", "u", "energy"):
        np.testing.assert_array_equal(getattr(old, name), getattr(res, name))
    assert old.columns().keys() == res.columns().keys()

    # a CSV with the old joint-rate spelling dq_r1 (and dq_f1)
    new = res.to_csv(tmp_path / "new.csv")
    text = new.read_text().splitlines()
    i = next(k for k, line in enumerate(text) if not line.startswith("#"))
    text[i] = ",".join("dq_" + c[3:] if c.startswith("qd_") else c for c in text[i].split(","))
    assert "dq_r1" in text[i]
    (tmp_path / "old.csv").write_text("\n".join(text) + "\n")
    with pytest.warns(DeprecationWarning, match="dq_r1"):
        back = SimulationResult.read(tmp_path / "old.csv")
    np.testing.assert_array_equal(back.qd, res.qd)
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(res["dq_r1"], res["qd_r1"])


def test_version1_log_reads_q_f_as_tip_displacement(tmp_path):
    p = tmp_path / "v1.h5"
    with h5py.File(p, "w") as f:
        f.attrs.update({"format": "fsms-rt-run", "version": 1, "fs": 100.0,
                        "rate_hz": 100.0, "status": "done", "n_samples": 3})
        g = f.create_group("samples")
        g.create_dataset("t", data=[0.0, 0.01, 0.02]).attrs["unit"] = "s"
        g.create_dataset("q_f", data=[1e-3, 2e-3, 3e-3]).attrs["unit"] = "m"
        f.create_dataset("config", data="{}")
    log = read_log(p)
    assert "tip_displacement" in log.samples and "q_f" not in log.samples
    assert log.units["tip_displacement"] == "m"
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(log["q_f"], [1e-3, 2e-3, 3e-3])
    assert log.to_dict()["samples"]["tip_displacement"] == [1e-3, 2e-3, 3e-3]


# ---------------------------------------------------------------- API vocabulary


@pytest.fixture(scope="module")
def table1():
    return build_model(load_params("table1").with_model(n_modes=2))


def test_renamed_api_names_warn_and_delegate(table1):
    import fsms.identify
    import fsms.simulate
    from fsms.control import design
    from fsms.control.laws import CouplingDamping
    from fsms.identify import estimate_frf, simulate_tf
    from fsms.identify import fit as idfit

    # python-control's names are not reused for designs that return a controller
    for old, new in (("lqr", "lqr_feedback"), ("place", "place_feedback")):
        assert getattr(design, old) is not getattr(design, new)
    with pytest.warns(DeprecationWarning, match="lqr is deprecated.*lqr_feedback"):
        with pytest.raises(InputError, match="LQR weights"):
            design.lqr(table1, 1e-3, q=-1.0)
    with pytest.warns(DeprecationWarning, match="place_feedback"):
        with pytest.raises(InputError, match="at least one pole"):
            design.place(table1, 1e-3, [])
    # identify.simulate clashed with fsms.simulate
    assert "simulate" not in fsms.identify.__all__ and "simulate_tf" in fsms.identify.__all__
    with pytest.warns(DeprecationWarning, match="simulate_tf"):
        with pytest.raises(InputError):
            fsms.identify.simulate(None, [0.0, 1.0], -1.0)
    assert idfit.simulate_tf is simulate_tf
    # joint conditions, not joint "modes"
    with pytest.warns(DeprecationWarning, match="JOINT_CONDITIONS"):
        assert fsms.simulate.JOINT_MODES == fsms.simulate.JOINT_CONDITIONS
    # n_modes for counts
    with pytest.warns(DeprecationWarning, match="n_modes"):
        old = CouplingDamping(table1, 1e-3, zeta=0.1, n_modes=None, modes=2,
                              estimator="ideal")
    new = CouplingDamping(table1, 1e-3, zeta=0.1, n_modes=2, estimator="ideal")
    np.testing.assert_array_equal(old.g, new.g)
    assert new.phi_d.shape[1] == 2
    with pytest.raises(TypeError, match="unexpected keyword argument 'mode'"):
        CouplingDamping(table1, 1e-3, zeta=0.1, mode=2)
    p = load_params("table1")
    with pytest.warns(DeprecationWarning, match="with_model"):
        assert p.with_model(modes=3).model.modes == 3
    with pytest.raises(InputError, match="give n_modes= only"):
        p.with_model(modes=3, n_modes=2)
    # Hz arguments say so
    rng = np.random.default_rng(1)
    u = rng.normal(size=4096)
    y = np.convolve(u, [0.5, 0.3, 0.1])[:u.size]
    new = estimate_frf(u, y, 100.0, nperseg=256, fmin_hz=2.0, fmax_hz=20.0)
    with pytest.warns(DeprecationWarning, match="fm(in|ax)_hz"):
        old = estimate_frf(u, y, 100.0, nperseg=256, fmin=2.0, fmax=20.0)
    np.testing.assert_array_equal(old.f, new.f)
    np.testing.assert_array_equal(old.H, new.H)
    assert new.f.min() >= 2.0 and new.f.max() <= 20.0
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(new.select(fmax=10.0).f, new.select(fmax_hz=10.0).f)


def test_to_dict_and_to_control(table1):
    import control

    from fsms.linear import linearize, modes, transfer_function

    lin = linearize(table1, None, "locked")
    sys = lin.to_control()
    assert isinstance(sys, control.StateSpace)
    assert lin.dofs == ("q_f1", "q_f2")  # the locked joint is not a coordinate
    assert sys.state_labels == ["q_f1", "q_f2", "qd_f1", "qd_f2"]
    A, _ = lin.state_space()
    np.testing.assert_allclose(np.sort_complex(sys.poles()),
                               np.sort_complex(np.linalg.eigvals(A)))
    md = modes(table1, joints="locked")
    d = md.to_dict()
    np.testing.assert_allclose(d["f_hz"], md.frequencies_hz)
    h = transfer_function(table1, "torque", "tip_displacement")
    z = h.to_dict()
    assert len(z["poles"]) == len(h.poles) and z["modes"] == h.modes()
    for obj in (lin, md, h):
        json.dumps(obj.to_dict())  # plain data


def test_signals_page_lists_the_registry():
    from pathlib import Path

    page = (Path(__file__).parents[1] / "docs" / "signals.md").read_text(encoding="utf-8")
    rows = {line.split("|")[1].strip(): line.split("|")[2].strip()
            for line in page.splitlines() if line.startswith("| `")}
    for s in sn._FIXED:
        assert rows.get(f"`{s.name}`") == s.unit, s.name
    for pattern, unit, _, _ in sn._FAMILIES:
        name = "`" + pattern.replace(r"(\d+)", "<i>") + "`"
        assert rows.get(name) == unit, name
        assert sn.unit(pattern.replace(r"(\d+)", "3")) == unit


def test_sensor_and_plant_names_are_registered():
    from fsms.lti.statespace import _OUTPUT_UNITS, PLANT_INPUTS, PLANT_OUTPUTS
    from fsms.realtime.conditioning import Estimator
    from fsms.realtime.log import signal_schema
    from fsms.rig.sensors import SENSOR_NAMES

    assert all(sn.lookup(n).kind == "voltage" for n in SENSOR_NAMES)
    assert all(sn.is_known(n) for n in PLANT_INPUTS + PLANT_OUTPUTS)
    assert _OUTPUT_UNITS["tip_displacement"] == "m" and "tip" not in PLANT_OUTPUTS
    assert Estimator.units == {n: sn.unit(n) for n in Estimator.names}
    names, meta = signal_schema(("pot", "acc", "gauge"), {"pot": "V"})
    assert len(set(names)) == len(names)
    assert all(meta[n]["unit"] == sn.unit(n) for n in names)
