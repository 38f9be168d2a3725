"""The sampled-plant runner (fsms.simulate.sampled.run_sampled) against independent
references: the servo + mechanism + sensor ODE integrated by scipy with the input held over
each sample, the linear plant (fsms.linear.plant) discretized by zero-order hold at small
amplitude, and the same laws written in Python; plus the rig's converters (fsms.rig)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

import fsms
from fsms.control.base import Controller
from fsms.control.design import lqr_feedback
from fsms.control.run import closed_loop, linear_law
from fsms.rig.adc import adc, lsb, quantize
from fsms.simulate.plant import VirtualPlant
from fsms.simulate.sampled import Excitation, LinearLaw, run_sampled

ROOT = Path(__file__).resolve().parent.parent
DT = 1e-3


@pytest.fixture(scope="module")
def rig():
    return fsms.load_params("unitau")


@pytest.fixture(scope="module")
def model(rig):
    return fsms.build_model(rig)


def _reference_rhs(model, rig):
    """dx/dt of the servoed rig, written here from the documented equations (not with
    fsms.rig): velocity servo without inductance or integral action, amplifier saturation,
    rotor inertia and friction reflected to the joint, accelerometer chain
    acc_gain / (s + w_c)^2 on the tip acceleration."""
    sv, sen = rig.servo, rig.sensors
    assert sv.mode == "velocity" and sv.inductance == 0 and sv.integral_gain == 0
    assert sen.acc_output == "displacement"
    n = model.n
    eta = sv.gear_ratio
    j_add, b_add = eta**2 * sv.rotor_inertia, eta**2 * sv.friction
    wc = 2 * math.pi * sen.acc_highpass_hz
    K, D, B = np.asarray(model.K), np.asarray(model.D), np.asarray(model.B)[:, 0]

    def servo(va, qd1):
        e = min(max(sv.velocity_gain * (va - sv.tach_gain * qd1), -sv.voltage_limit),
                sv.voltage_limit)
        i = (e - sv.back_emf * eta * qd1) / sv.resistance
        return eta * sv.efficiency * sv.torque_constant * i, e

    def f(t, x, va):
        q, qd, xa = x[:n], x[n:2 * n], x[2 * n:]
        tau, _ = servo(va, qd[0])
        M = model.mass_matrix(q)
        M[0, 0] += j_add
        rhs = -model.velocity_terms(q, qd) - D @ qd - K @ q + B * tau
        rhs[0] -= b_add * qd[0]
        qdd = np.linalg.solve(M, rhs)
        a = model.outputs(q, qd, qdd)["tip_acceleration"]
        return np.concatenate([qd, qdd, [-wc * xa[0] + a, xa[0] - wc * xa[1]]])

    def sensors(x):
        q = x[:n]
        strain = model.outputs(q, x[n:2 * n])["strain"]
        return np.array([sen.pot_gain * q[0] + sen.pot_offset, sen.acc_gain * x[2 * n + 1],
                         sen.gauge_gain * strain])

    return f, sensors, servo


def test_servo_run_matches_the_ode_integrated_by_scipy(rig, model):
    """0.3 s of random V_a with a step into saturation (K_v = 100: 3 V asks 300 V of a 24 V
    amplifier; 0.3 V rms already saturates it at most sample steps), each value held for
    one sample: the recorded state, sensors, servo torque and amplifier voltage against
    DOP853 (rtol 1e-11) on the same held input.  The plant's RK4 converges to it: at the
    default 10 kHz within 3e-3 of each signal's peak (the saturation's kinks cost RK4 its
    order), at 160 kHz within 2e-5."""
    f, sensors, servo = _reference_rhs(model, rig)
    m = 301
    rng = np.random.default_rng(3)
    va = 0.3 * rng.standard_normal(m)
    va[100:140] += 3.0
    n = model.n
    x = np.zeros(2 * n + 2)
    X = []
    for k in range(m):
        X.append(x.copy())
        sol = solve_ivp(f, (k * DT, (k + 1) * DT), x, args=(va[k],), method="DOP853",
                        rtol=1e-11, atol=1e-14)
        x = sol.y[:, -1]
    X = np.array(X)
    Y = np.array([sensors(x) for x in X])
    TE = np.array([servo(va[k], X[k, n]) for k in range(m)])
    errors = {}
    for hz, tol in ((10000.0, 3e-3), (160000.0, 2e-5)):
        res = run_sampled(VirtualPlant(rig, model, substep_hz=hz), DT, 0.3,
                          experiment=Excitation(va=va))
        assert res.t.size == m and np.allclose(res.t, DT * np.arange(m), rtol=0, atol=1e-15)
        pairs = [(res.q[:, i], X[:, i]) for i in range(n)]
        pairs += [(res.qd[:, i], X[:, n + i]) for i in range(n)]
        pairs += [(res.outputs[s], Y[:, i]) for i, s in enumerate(("pot", "acc", "gauge"))]
        pairs += [(res.u[:, 0], TE[:, 0]), (res.outputs["servo_voltage"], TE[:, 1])]
        err = [np.max(np.abs(got - ref)) / np.max(np.abs(ref)) for got, ref in pairs]
        assert max(err) <= tol, (hz, err)
        errors[hz] = max(err)
        np.testing.assert_array_equal(res.outputs["Va"], va)
    assert np.max(np.abs(TE[:, 1])) == pytest.approx(rig.servo.voltage_limit)  # saturated
    assert errors[160000.0] < errors[10000.0] / 30


def test_small_amplitude_matches_the_linear_plant_with_zero_order_hold(rig, model):
    """1 mV rms of V_a (no saturation, the nonlinearity below 1e-7): the sensor records
    against fsms.linear.plant discretized exactly (scipy cont2discrete, ZOH) and stepped
    sample by sample.  RK4 converges to it at fourth order: within 5e-5 of each signal's
    peak at the default 10 kHz, 5e-7 at 40 kHz."""
    from fsms.linear import plant

    m = 2001
    rng = np.random.default_rng(5)
    va = 1e-3 * rng.standard_normal(m)
    sys_ = plant(model)
    A, B, C, D = (np.asarray(a) for a in (sys_.A, sys_.B, sys_.C, sys_.D))
    rows = [list(sys_.output_labels).index(s) for s in ("pot", "acc", "gauge")]
    Ad, Bd, *_ = cont2discrete((A, B[:, [0]], C, D[:, [0]]), DT, method="zoh")
    x = np.zeros(A.shape[0])
    u_held = 0.0
    Y = np.zeros((m, 3))
    for k in range(m):
        # read at t_k with the command held until then, as a DAQ board reads
        Y[k] = C[rows] @ x + D[rows, 0] * u_held
        x = Ad @ x + Bd[:, 0] * va[k]
        u_held = va[k]
    for hz, tol in ((10000.0, 5e-5), (40000.0, 5e-7)):
        res = run_sampled(VirtualPlant(rig, model, substep_hz=hz), DT, 2.0,
                          experiment=Excitation(va=va))
        for i, s in enumerate(("pot", "acc", "gauge")):
            scale = np.max(np.abs(Y[:, i]))
            assert scale > 0
            assert np.max(np.abs(res.outputs[s] - Y[:, i])) <= tol * scale, (hz, s)


@pytest.mark.parametrize("acc_output", ["displacement", "acceleration"])
def test_whole_run_and_sample_by_sample_are_one_plant(rig, model, acc_output):
    """The per-sample API of the plant (the virtual DAQ's) and a whole run: the same
    numbers, half-sine and ideal taps included (in acceleration mode the accelerometer
    reads the tip acceleration itself)."""
    from dataclasses import replace

    rig = replace(rig, sensors=replace(rig.sensors, acc_output=acc_output))
    m = 400
    rng = np.random.default_rng(0)
    va = rng.normal(0.0, 0.5, m)
    vp = VirtualPlant(rig, model)
    ys = [vp.sample()[:3]]
    for k in range(m - 1):
        if k == 50:
            vp.tap(0.05)  # half-sine, 8 ms
        if k == 200:
            vp.tap(0.02, duration=0.0)
        vp.advance(DT, va[k])
        ys.append(vp.sample()[:3])
    ys = np.array(ys)
    run = run_sampled(VirtualPlant(rig, model), DT, (m - 1) * DT, experiment=Excitation(
        va=va, taps=((0.05, 0.05, None), (0.2, 0.02, 0.0))))
    got = np.column_stack([run.outputs[s] for s in ("pot", "acc", "gauge")])
    # sample 200's ideal tap comes before its reading in the run, after it step by step;
    # the half-sine's force is held in 1 ms pieces from 50 to 58 ms, so each of those
    # samples falls on a jump of the force, and which side is read is rounding (the run
    # counts k dt, step by step sums the steps): seen only by an accelerometer in
    # acceleration mode, which reads the tip acceleration itself
    edges = list(range(50, 59)) if acc_output == "acceleration" else []
    rows = np.setdiff1d(np.arange(m), [200] + edges)
    np.testing.assert_allclose(got[rows], ys[rows], rtol=1e-9, atol=1e-12 * np.max(np.abs(ys)))
    bad = np.flatnonzero(~np.isclose(got, ys, rtol=1e-9, atol=1e-12 * np.max(np.abs(ys)))
                         .all(axis=1))
    assert set(bad) <= {200, *edges}, bad
    np.testing.assert_allclose(run.q[-1], vp.x[:model.n], rtol=1e-9, atol=1e-15)


class _Python(Controller):
    """A law seen only through the Controller interface (runs in Python per sample)."""

    def __init__(self, inner):
        super().__init__(inner.dt)
        self.inner, self.outputs = inner, inner.outputs

    def reset(self):
        super().reset()
        self.inner.reset()

    def update(self, t, y):
        return self.inner.update(t, y)


@pytest.mark.parametrize("estimator", ["kalman", "ideal"])
def test_compiled_state_feedback_equals_the_python_law(model, estimator):
    """An LQR law on V_a compiled into the loop (closed_loop) and the same controller
    object called from Python every sample."""
    ctl = lqr_feedback(model, DT, 1e3, 1.0, command="Va", estimator=estimator)
    assert isinstance(linear_law(ctl, model), LinearLaw)
    fast = closed_loop(model, ctl, 1.5, tip_impulse=0.005)
    slow = closed_loop(model, _Python(ctl), 1.5, tip_impulse=0.005)
    assert "Python controller" in slow.sim.metadata["method"]
    assert "Python controller" not in fast.sim.metadata["method"]
    cmd = slow.commands["Va"]
    assert np.max(np.abs(cmd)) > 0.1  # the law acted
    np.testing.assert_allclose(fast.commands["Va"], cmd, rtol=0, atol=1e-9 * np.max(np.abs(cmd)))
    np.testing.assert_allclose(fast.sim.q, slow.sim.q, rtol=0,
                               atol=1e-9 * np.max(np.abs(slow.sim.q)))


def test_centering_and_converters(rig, model):
    """The experiment's centering on the pot, the ADC on the readings and the DAC on the
    command, against the same written as a Python controller and as array conversions."""
    m = 501
    rng = np.random.default_rng(1)
    va = 0.5 * rng.standard_normal(m)
    kc = 0.4
    s = rig.sensors

    class Centering(Controller):
        def update(self, t, y):
            return {"Va": -kc * (y["pot"] - s.pot_offset) / s.pot_gain}

    a = run_sampled(VirtualPlant(rig, model), DT, 0.5, experiment=Excitation(va=va,
                                                                           centering=kc))
    b = run_sampled(VirtualPlant(rig, model), DT, 0.5, Centering(DT),
                    experiment=Excitation(va=va))
    np.testing.assert_allclose(a.outputs["Va"], b.outputs["Va"], rtol=0, atol=1e-12)
    assert np.max(np.abs(a.outputs["Va"] - va)) > 1e-3  # the centering acted
    # open loop: the ADC changes the readings, not the motion
    plain = run_sampled(VirtualPlant(rig, model), DT, 0.5, experiment=Excitation(va=va))
    read = run_sampled(VirtualPlant(rig, model), DT, 0.5, experiment=Excitation(va=va),
                       adc=True)
    step = lsb(s.adc_range, s.adc_bits)
    for ch in ("pot", "acc", "gauge"):
        # (a value within an ulp of half a step may round either way)
        np.testing.assert_allclose(read.outputs[ch], adc(plain.outputs[ch], s), rtol=0,
                                   atol=1.01 * step)
        assert np.mean(read.outputs[ch] == adc(plain.outputs[ch], s)) > 0.99
        assert np.allclose(read.outputs[ch] / step, np.round(read.outputs[ch] / step))
    dac = run_sampled(VirtualPlant(rig, model), DT, 0.5, experiment=Excitation(va=va),
                      dac=(1.0, 8))
    np.testing.assert_array_equal(dac.outputs["Va"], quantize(va, 1.0, lsb(1.0, 8)))


@pytest.mark.parametrize("x, full, step, expected", [
    (0.3, 1.0, 0.25, 0.25), (0.375, 1.0, 0.25, 0.5), (0.125, 1.0, 0.25, 0.0),  # half: even
    (-7.0, 1.0, 0.25, -1.0), (7.0, 0.0, 0.25, 7.0), (0.3, 1.0, 0.0, 0.3),
])
def test_quantize_scalar_and_array(x, full, step, expected):
    assert quantize(x, full, step) == expected
    assert quantize(np.array([x, x]), full, step).tolist() == [expected, expected]


def test_lsb_and_adc_of_a_rig(rig):
    assert lsb(10.0, 16) == 20.0 / 65536 and lsb(0.0, 16) == 0.0 and lsb(10.0, 0) == 0.0
    v = np.array([-20.0, 0.0001, 3.3, 11.0])
    got = adc(v, rig.sensors)
    q = 20.0 / 65536
    np.testing.assert_array_equal(got, [-10.0, np.round(0.0001 / q) * q,
                                        np.round(3.3 / q) * q, 10.0])


def test_python_controller_non_finite_command_is_zero(rig, model):
    class Bad(Controller):
        def update(self, t, y):
            return {"Va": math.nan if t > 0.0095 else 0.1}

    res = run_sampled(VirtualPlant(rig, model), DT, 0.02, Bad(DT))
    assert res.metadata["non_finite_commands"] == 11
    assert np.all(res.outputs["Va"][10:] == 0.0) and np.all(res.outputs["Va"][:10] == 0.1)


def test_bad_arguments(rig, model):
    vp = VirtualPlant(rig, model)
    with pytest.raises(ValueError, match="dt must be > 0"):
        run_sampled(vp, 0.0, 1.0)
    with pytest.raises(ValueError, match="duration must be > 0"):
        run_sampled(vp, DT, -1.0)
    with pytest.raises(ValueError, match="excitation has 3 samples"):
        run_sampled(vp, DT, 0.01, experiment=Excitation(va=np.zeros(3)))
    with pytest.raises(ValueError, match="tap"):
        Excitation(taps=((-1.0, 0.1, None),))
    with pytest.raises(ValueError, match="sel"):
        run_sampled(vp, DT, 0.01, LinearLaw(sel=[99]))


def test_without_numba_the_same_numbers(rig, model, tmp_path):
    """FSMS_JIT=0: the plant kernels run as plain Python with the same results."""
    code = (
        "import numpy as np, fsms\n"
        "from fsms.simulate.plant import VirtualPlant\n"
        "from fsms.simulate.sampled import Excitation, run_sampled\n"
        "rig = fsms.load_params('unitau')\n"
        "va = 0.5 * np.sin(np.arange(21) * 0.3)\n"
        "r = run_sampled(VirtualPlant(rig), 1e-3, 0.02, experiment=Excitation(va=va,"
        " taps=((0.005, 0.01, 0.004),)))\n"
        "print(r.metadata['backend']); print(repr(r.outputs['gauge'].tolist()))\n")
    env = {**os.environ, "FSMS_JIT": "0",
           "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    backend, gauge = out.stdout.splitlines()[:2]
    assert backend == "python"
    va = 0.5 * np.sin(np.arange(21) * 0.3)
    ref = run_sampled(VirtualPlant(rig, model), DT, 0.02,
                      experiment=Excitation(va=va, taps=((0.005, 0.01, 0.004),)))
    np.testing.assert_allclose(eval(gauge), ref.outputs["gauge"], rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(ref.outputs["gauge"])))
