"""Spin and base-motion profiles from the API and the command line; the validity-envelope
warnings (docs/model.md); the model.stiffening option."""

from __future__ import annotations

import json
import math
from functools import cache

import numpy as np
import pytest

from fsms import build_model, load_params
from fsms.cli import main
from fsms.linear import linearize, modes, steady_state, transfer_function
from fsms.params import ParamsError, params_from_dict, to_dict, to_toml
from fsms.simulate import BaseMotion, rest_to_rest, spin_up
from fsms.simulate.scenarios import base_motion_warning, deflection_warning, spin_warning


@cache
def table1(stiffening: bool = True):
    return build_model(load_params("table1").with_model(stiffening=stiffening))


def run(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_spin_up_profile():
    """Constant acceleration rate / T to the rate, then the rate (closed form)."""
    s = spin_up(6.0, 2.0, 5.0)
    t = np.array([0.0, 0.5, 1.999, 2.0, 3.0, 4.5])
    th, w, a = s.derivatives(t)
    expected = np.where(t <= 2.0, 1.5 * t**2, 6.0 + 6.0 * (t - 2.0))
    assert np.allclose(th, expected, rtol=0, atol=1e-12)
    assert np.allclose(w, np.minimum(3.0 * t, 6.0), rtol=0, atol=1e-12)
    assert np.allclose(a, np.where(t < 2.0, 3.0, 0.0), rtol=0, atol=1e-12)
    assert set(s.breakpoints()) == {0.0, 2.0, 5.0}
    with pytest.raises(ValueError, match="ramp_time must be > 0"):
        spin_up(1.0, 0.0, 1.0)


def test_steady_state_balances_the_centrifugal_load():
    """K q_f = f_base at the steady state; the holding torque balances the joint row."""
    m = table1()
    q, u0 = steady_state(m, [math.pi / 2], 5.0)
    base = np.array([0.0, 0.0, 0.0, 5.0, 0.0])
    r = m.base_forcing(q, np.zeros(m.n), base) - m.K @ q
    assert np.max(np.abs(r[1:])) < 1e-9 * np.max(np.abs(m.K @ q))
    assert u0[0] == pytest.approx(-r[0], rel=1e-12)
    # the joint at 0: no sideways load, the beam stays straight
    q0, _ = steady_state(m, [0.0], 5.0)
    assert np.max(np.abs(q0[1:])) < 1e-12


def test_linearize_at_zero_spin_is_the_rest_model():
    m = table1()
    a, b = linearize(m, [0.4], "free"), linearize(m, [0.4], "free", spin=0.0)
    for name in ("M", "D", "K", "B", "q0"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


def test_transfer_function_about_a_spin_has_the_spinning_modes():
    m = table1()
    f_modes = modes(m, [0.0], "free", spin=8.0).frequencies_hz
    h = transfer_function(m, "torque", "tip_displacement", [0.0], spin=8.0)
    f_poles = np.array([md["f_hz"] for md in h.modes()])
    for f in f_modes[:3]:
        assert np.min(np.abs(f_poles - f)) < 1e-6 * f
    hb = transfer_function(m, "base_slew", "tip_displacement", [0.0], spin=8.0)
    assert hb.gain != 0


def test_stiffening_option_in_rig_files():
    p = load_params("table1")
    assert p.model.stiffening is True
    assert "stiffening = true" in to_toml(p)
    data = to_dict(p)
    data["model"]["stiffening"] = "no"
    with pytest.raises(ParamsError, match="model.stiffening must be true or false"):
        params_from_dict(data)
    data["model"]["stiffening"] = False
    assert params_from_dict(data).model.stiffening is False


def test_envelope_warnings():
    on, off = table1(), table1(False)
    slow = BaseMotion(slew=rest_to_rest(math.pi / 2, 3.0))  # peak 0.98 rad/s
    assert base_motion_warning(on, slow, 5.0) is None
    assert "model.stiffening is off" in base_motion_warning(off, slow, 5.0)
    fast = BaseMotion(slew=spin_up(20.0, 1.0, 3.0))
    assert "slew rate 20 rad/s" in base_motion_warning(on, fast, 3.0)
    radial = BaseMotion(radial=rest_to_rest(0.3, 0.3))  # peak 19 m/s^2
    assert base_motion_warning(on, radial, 1.0) is None
    assert "buckling load" in base_motion_warning(off, radial, 1.0)
    assert deflection_warning(on, [0.1, -0.15], [0.0]) is None  # aligned: 0.2 rad
    assert "0.15 rad" in deflection_warning(on, [0.1, -0.15], [math.pi / 2])
    assert spin_warning(on, [0.0], 10.0) is None
    assert spin_warning(on, [math.pi / 2], 5.0) is None  # steady slope 0.026 rad
    assert "tip slope" in spin_warning(on, [math.pi / 2], 10.0)  # 0.095 rad


def test_cli_modes_spin(capsys):
    code, out, err = run(capsys, "modes", "-p", "table1", "--joint", "locked", "--spin", "10",
                         "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    expected = modes(table1(), [0.0], "locked", spin=10.0).frequencies_hz
    assert data["spin"] == 10.0
    assert np.allclose(data["frequencies_hz"], expected, rtol=1e-12)
    code, out, err = run(capsys, "modes", "-p", "table1", "--joint", "locked", "--spin", "10",
                         "--q0", "pi/2", "--json")
    assert code == 0 and err.count("\n") == 1 and err.startswith("warning: ")
    code, _, err = run(capsys, "modes", "--params", "paper", "--spin", "2")
    assert code == 2 and "spin needs formulation 'full'" in err and err.count("\n") == 1


def test_cli_tf_spin(capsys):
    code, out, err = run(capsys, "tf", "-p", "table1", "-i", "torque", "--output",
                         "tip_displacement",
                         "--spin", "5", "--json")
    assert code == 0, err
    data = json.loads(out)
    h = transfer_function(table1(), "torque", "tip_displacement", spin=5.0)
    f = [md["f_hz"] for md in h.modes()]
    assert np.allclose([md["f_hz"] for md in data["modes"]], f, rtol=1e-12)


SIM = ("simulate", "-p", "table1")  # the rig these cases were written for


def test_cli_simulate_profiles(capsys, tmp_path):
    out = tmp_path / "run.csv"
    code, _, err = run(capsys, *SIM, "-T", "1.5", "--joint", "locked", "--spin-up", "4",
                       "--spin-time", "1", "--radial", "0.1", "--radial-time", "0.5",
                       "-o", str(out))
    assert code == 0, err
    assert "warning" not in err
    # the default slew (90 deg in 1 s) stays inside; in 0.6 s the beam bends too far
    code, _, err = run(capsys, *SIM, "-T", "1", "--joint", "locked", "--base-slew",
                       "90", "--slew-time", "0.6", "-o", str(out))
    assert code == 0 and "tip slope reached" in err and err.count("warning") == 1
    code, _, err = run(capsys, *SIM, "-T", "1", "--base-slew", "90", "--spin-up", "2",
                       "-o", str(out))
    assert code == 2 and err.count("\n") == 1
    code, _, err = run(capsys, *SIM, "-T", "1", "--radial", "0.1", "--radial-time",
                       "-1", "-o", str(out))
    assert code == 2 and "duration must be > 0" in err
