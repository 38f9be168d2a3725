"""Servo + mechanism + sensor transfer functions (paper eqs. 11-14) and the unitau rig."""

import dataclasses as dc

import numpy as np
import pytest
import sympy as sp

from fsms import build_model, load_params, modes
from fsms.actuators import servo_derivatives, servo_linear
from fsms.cli import main
from fsms.linear import transfer_function
from fsms.model.transfer import SYM, numeric_symbols, s, servo_transfer
from fsms.params import ParamsError, params_from_dict, replace_beam, to_dict

W = 2 * np.pi * np.logspace(-1, 2.5, 60)  # 0.1 .. 316 Hz


@pytest.fixture(scope="module")
def symbolic():
    return servo_transfer()


def rig(**servo):
    p = load_params("unitau").with_model(n_modes=1)
    return dc.replace(p, servo=dc.replace(p.servo, **servo))


@pytest.mark.parametrize("formulation", ["full", "paper"])
@pytest.mark.parametrize("q0", [0.0, 0.7])
@pytest.mark.parametrize("servo", [{}, {"inductance": 0.0}, {"integral_gain": 20.0}])
def test_symbolic_eq13_14_equal_numeric_linearization(symbolic, formulation, q0, servo):
    # acceptance: the symbolic coefficients evaluated numerically equal the numeric plant
    p = rig(**servo).with_model(formulation=formulation)
    m = build_model(p)
    vals = {SYM[k]: v for k, v in numeric_symbols(m, q0).items()}
    strain = sp.lambdify(s, (symbolic.modal * SYM["K_form"]).xreplace(vals))
    rate = sp.lambdify(s, symbolic.joint_rate.xreplace(vals))
    h_strain = transfer_function(m, "Va", "strain", [q0])
    h_q = transfer_function(m, "Va", "q_r1", [q0])
    assert np.max(np.abs(strain(1j * W) / h_strain(1j * W) - 1)) < 1e-10
    assert np.max(np.abs(rate(1j * W) / (1j * W * h_q(1j * W)) - 1)) < 1e-10


def test_paper_form_coefficients(symbolic):
    # the eq. 13-14 structure with a2..b0 reproduces the full solution for L_a = K_i = 0
    m = build_model(rig(inductance=0.0))
    v = numeric_symbols(m, 0.0)
    c = {k: float(e.xreplace({SYM[n]: x for n, x in v.items()}))
         for k, e in symbolic.coefficients.items()}
    x = 1j * W
    den = (x * (c["a2"] * x**2 + c["a1"] * x + c["a0"])
           + v["c_r"] * (v["M_ff"] * x**2 + v["c_f"] * x + v["K_ff"])
           + c["G_w"] * (c["b2"] * x**2 + c["b1"] * x + c["b0"]))
    h = transfer_function(m, "Va", "strain")
    assert np.max(np.abs(c["G_v"] * (c["f1"] * x + c["f0"]) / den * v["K_form"] / h(x) - 1)) \
        < 1e-10
    # paper's structure: a2 is the determinant of the mass matrix
    assert c["a2"] == pytest.approx(v["M_rr"] * v["M_ff"] - v["M_rf"] ** 2)


def test_stiff_servo_locks_and_zero_gain_frees_the_joint():
    p = load_params("unitau")
    m0 = build_model(p)
    locked = modes(m0, [0.0], "locked").frequencies_hz[:3]
    stiff = build_model(dc.replace(p, servo=dc.replace(p.servo, velocity_gain=1e6)))
    f = [md["f_hz"] for md in transfer_function(stiff, "Va", "strain").modes()][:3]
    assert f == pytest.approx(locked, rel=1e-3)
    # no velocity feedback, no back-emf, no rotor: the joint is free
    free_servo = dc.replace(p.servo, velocity_gain=1e-12, back_emf=0.0, rotor_inertia=0.0,
                            friction=0.0)
    mf = build_model(dc.replace(replace_beam(p, damping_ratio=0.0), servo=free_servo))
    free = modes(mf, [0.0], "free").frequencies_hz[:3]
    f = [md["f_hz"] for md in transfer_function(mf, "Va", "strain").modes()][:3]
    assert f == pytest.approx(free, rel=1e-6)


def test_rigid_beam_gives_dc_motor_velocity_loop():
    # Independent: with a (nearly) rigid beam the joint is an inertia J driven by the servo:
    # w / V_a = G_v / (J s + c + G_w), with J = m c^2 + J_link + eta^2 J_m (exact closed form).
    p = replace_beam(load_params("unitau").with_model(n_modes=2), E=7.1e16, damping_ratio=0.0)
    p = dc.replace(p, servo=dc.replace(p.servo, inductance=0.0))
    sv, link = p.servo, p.links[0]
    m = build_model(p)
    h = transfer_function(m, "Va", "q_r1")
    J = link.mass * link.com**2 + link.inertia + sv.gear_ratio**2 * sv.rotor_inertia
    kt = sv.gear_ratio * sv.efficiency * sv.torque_constant
    Gv = kt * sv.velocity_gain / sv.resistance
    Gw = kt * (sv.velocity_gain * sv.tach_gain + sv.back_emf * sv.gear_ratio) / sv.resistance
    w = 2 * np.pi * np.array([0.5, 2.0, 10.0, 30.0])  # well below the stiffened beam modes
    expect = Gv / (J * 1j * w + sv.gear_ratio**2 * sv.friction + Gw) / (1j * w)
    assert h(1j * w) == pytest.approx(expect, rel=1e-5)


def test_servo_nonlinear_matches_linear_below_saturation():
    for kw in ({}, {"inductance": 0.0}, {"integral_gain": 5.0}, {"mode": "current"}):
        sv = rig(**kw).servo
        lin = servo_linear(sv)
        rng = np.random.default_rng(0)
        xs = rng.normal(size=len(lin.names)) * 0.01
        va, qd = 0.01, 0.003
        tau, dxs, _ = servo_derivatives(sv, xs, va, qd)
        assert tau == pytest.approx(lin.cs @ xs + lin.dv * va + lin.dw * qd, rel=1e-12)
        assert dxs == pytest.approx(lin.As @ xs + lin.bv * va + lin.bw * qd, rel=1e-12)
    # saturation limits the amplifier voltage
    sv = rig(inductance=0.0).servo
    _, _, e = servo_derivatives(sv, np.zeros(0), 100.0, 0.0)
    assert e == sv.voltage_limit


def test_accelerometer_chain():
    p = load_params("unitau")
    m = build_model(p)
    tip = transfer_function(m, "Va", "tip_displacement")
    acc = transfer_function(m, "Va", "acc")
    f = np.array([20.0, 50.0])  # far above the 0.5 Hz high-pass: displacement-proportional
    x = 2j * np.pi * f
    wc = 2 * np.pi * p.sensors.acc_highpass_hz
    expect = p.sensors.acc_gain * tip(x) * x**2 / (x + wc) ** 2
    assert acc(x) == pytest.approx(expect, rel=1e-9)
    assert abs(acc(x) / tip(x)) == pytest.approx(p.sensors.acc_gain, rel=2e-3)
    pa = dc.replace(p, sensors=dc.replace(p.sensors, acc_output="acceleration", acc_gain=0.1))
    acc2 = transfer_function(build_model(pa), "Va", "acc")
    assert acc2(x) == pytest.approx(0.1 * x / (x + wc) * x**2 * tip(x), rel=1e-9)


def test_unitau_strain_modes(capsys):
    # acceptance: fsms tf --params unitau --input Va --output strain --json
    import json

    assert main(["tf", "--params", "unitau", "--input", "Va", "--output", "strain",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    f = [md["f_hz"] for md in data["modes"]]
    z = [md["zeta"] for md in data["modes"]]
    assert abs(f[0] - 2.0) <= 0.1 and abs(z[0] - 0.018) <= 0.003
    assert any(abs(x - 26.0) <= 1.5 for x in f)
    # H(s) = k prod(s - z) / prod(s - p) reproduces the response
    m = build_model(load_params("unitau"))
    h = transfer_function(m, "Va", "strain")
    poles = np.array([complex(*p) for p in data["poles"]])
    zeros = np.array([complex(*q) for q in data["zeros"]])
    x = 2j * np.pi * 3.0
    assert data["gain"] * np.prod(x - zeros) / np.prod(x - poles) == pytest.approx(h(x))


@pytest.mark.parametrize("args, fragment", [
    (["tf", "--output", "laser"], "unknown output 'laser'"),
    (["tf", "--input", "force"], "unknown input 'force'"),
    (["tf", "--params", "table1"], "needs a [servo] section"),
])
def test_tf_bad_input(capsys, args, fragment):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err


@pytest.mark.parametrize("section, key, value, fragment", [
    ("servo", "resistance", 0.0, "servo.resistance must be > 0 (got 0)"),
    ("servo", "velocity_gain", -5.0, "servo.velocity_gain must be > 0 (got -5)"),
    ("servo", "gear_ratio", 0.0, "servo.gear_ratio must be > 0"),
    ("servo", "efficiency", 1.5, "servo.efficiency must be <= 1"),
    ("servo", "mode", "position", "servo.mode must be one of"),
    ("beam", "gauge_position", 0.9, "gauge_position must lie on the beam"),
    ("sensors", "acc_output", "velocity", "sensors.acc_output must be one of"),
    ("sensors", "adc_bits", 64, "sensors.adc_bits must be an integer 0..32"),
])
def test_servo_sensor_validation(tmp_path, capsys, section, key, value, fragment):
    data = to_dict(load_params("unitau"))
    data[section][key] = value
    with pytest.raises(ParamsError, match=fragment.replace("[", r"\[").replace("(", r"\(")
                       .replace(")", r"\)")):
        params_from_dict(data)
    # and through the CLI: one line, exit 2, naming the value
    import re

    from fsms.params import _toml_value, to_toml

    text = to_toml(load_params("unitau"))
    text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {_toml_value(value)}", text, count=1)
    f = tmp_path / "rig.toml"
    f.write_text(text)
    assert main(["tf", "--params", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment.split(" (")[0] in err


def test_bode_and_pzmap(tmp_path, capsys):
    b, z = tmp_path / "b.png", tmp_path / "z.png"
    assert main(["tf", "--output", "gauge", "--bode", str(b), "--pzmap", str(z)]) == 0
    assert b.read_bytes()[:4] == b"\x89PNG" and z.read_bytes()[:4] == b"\x89PNG"
