"""Pieces of the real-time package that need no running loop: the virtual plant against
independent implementations, faults, safety, ring buffer, timing statistics, laws,
experiments, the run-log writer and reader."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fsms import build_model, load_params
from fsms.actuators import joint_additions, servo_derivatives, servo_state_names
from fsms.realtime.conditioning import Estimator
from fsms.realtime.daq import DAQConfigError
from fsms.realtime.daq.virtual import Fault, VirtualDAQ, parse_fault
from fsms.realtime.experiments import NoiseExcitation, decay_damping, make_experiment
from fsms.realtime.laws import (
    StrainFeedback,
    StrainRateFeedback,
    builtin_controller,
    check_controller,
    controller_from_config,
)
from fsms.realtime.log import SampleRing, logger_main, read_log, repair_log, timing_summary
from fsms.realtime.safety import Limits, Ramp, SafetyMonitor, limits_from_dict
from fsms.sensors import acc_filter
from fsms.simulate.plant import VirtualPlant


@pytest.fixture(scope="module")
def rig():
    return load_params("unitau")


@pytest.fixture(scope="module")
def plant(rig):
    return VirtualPlant(rig)


# ---------------------------------------------------------------- the virtual plant


def test_plant_matches_the_python_model_and_servo(rig, plant):
    """RK4 kernel (numba) vs DOP853 on NumericModel.accelerations' terms plus the Python
    servo (fsms.actuators) and accelerometer filter (fsms.sensors)."""
    m = plant.model
    n = m.n
    A, B, C, _ = acc_filter(rig.sensors)
    ja, ba = joint_additions(rig.servo)
    ns, na = len(servo_state_names(rig.servo)), A.shape[0]

    def va_of(t):  # a step into saturation (K_v = 100) on a sine
        return 2.0 * math.sin(2 * math.pi * 3 * t) + (3.0 if 0.2 <= t < 0.25 else 0.0)

    def f(t, x):
        q, qd, xs, xa = x[:n], x[n:2 * n], x[2 * n:2 * n + ns], x[2 * n + ns:]
        tau, dxs, _ = servo_derivatives(rig.servo, xs, va_of(t), qd[0])
        M = m.mass_matrix(q)
        M[0, 0] += ja
        rhs = -m.velocity_terms(q, qd) - m.D @ qd - m.K @ q + m.B[:, 0] * tau
        rhs[0] -= ba * qd[0]
        qdd = np.linalg.solve(M, rhs)
        return np.concatenate([qd, qdd, dxs, A @ xa + B[:, 0] * m.outputs(q, qd, qdd)[
            "tip_acceleration"]])

    ts = np.arange(0, 0.4 + 1e-12, 1e-3)
    sol = solve_ivp(f, (0, 0.4), np.zeros(2 * n + ns + na), t_eval=ts, rtol=1e-9, atol=1e-12,
                    method="DOP853")
    plant.reset()
    xs = []
    for k in range(1, ts.size):
        for j in range(10):  # Va held over 0.1 ms pieces, sampled at their midpoints
            plant.advance(1e-4, va_of(ts[k - 1] + (j + 0.5) * 1e-4))
        xs.append(plant.x.copy())
    xs, ref = np.array(xs), sol.y.T[1:]
    assert np.max(np.abs(ref[:, n])) > 1.5  # the joint moved fast (servo saturated)
    for i in list(range(n)) + list(range(2 * n, 2 * n + ns + na)):  # q, servo, acc chain
        scale = np.max(np.abs(ref[:, i]))
        assert np.max(np.abs(xs[:, i] - ref[:, i])) <= 1e-3 * scale, i
    # sensor voltages from the same state, by the documented formulas
    y = plant.sample()
    q = plant.x[:n]
    assert y[0] == pytest.approx(rig.sensors.pot_gain * q[0] + rig.sensors.pot_offset)
    assert y[2] == pytest.approx(rig.sensors.gauge_gain * m.outputs(q, plant.x[n:2 * n])[
        "strain"], rel=1e-12)
    assert y[1] == pytest.approx(float((C @ plant.x[-na:])[0]), rel=1e-12)


def test_ideal_tap_matches_fsms_simulate_tip_impulse(rig):
    """The generalized impulse of a tap is also computed by the simulation package (its own
    tip gradient and solve); with no motor inertia reflected to the joint they agree."""
    from dataclasses import replace

    import fsms.simulate as simulate
    bare = replace(rig, servo=replace(rig.servo, rotor_inertia=0.0))
    plant = VirtualPlant(bare)
    plant.tap(0.1, duration=0.0)
    x0 = simulate.tip_impulse(plant.model, 0.1, joints="free")
    assert np.allclose(plant.x[:2 * plant.n], x0, rtol=1e-6, atol=1e-12)
    assert np.abs(x0[plant.n + 1]) > 0.1


def test_half_sine_tap_delivers_the_impulse(plant):
    """A short half-sine pulse and an ideal impulse leave the slow mode in the same state."""
    plant.reset()
    plant.tap(0.1, duration=0.002)
    for _ in range(40):
        plant.advance(1e-3, 0.0)
    a = plant.truth()["tip_displacement"]
    plant.reset()
    plant.advance(0.001, 0.0)  # the pulse's centre of impulse is 1 ms after its start
    plant.tap(0.1, duration=0.0)
    for _ in range(39):
        plant.advance(1e-3, 0.0)
    b = plant.truth()["tip_displacement"]
    assert a == pytest.approx(b, rel=0.03)


def test_plant_step_interface_and_no_servo(rig, plant):
    plant.reset()
    out = plant.step(0.01, 1.0)
    assert set(out) == {"pot", "acc", "gauge"} and out["pot"] > 0  # the joint moves
    assert plant.t == pytest.approx(0.01)
    with pytest.raises(ValueError, match="no \\[servo\\]"):
        VirtualPlant(load_params("table1"))
    with pytest.raises(DAQConfigError, match="no \\[servo\\]"):  # the board says so too
        VirtualDAQ(load_params("table1")).prepare()


def test_virtual_daq_accessors_name_the_plant_and_its_process(rig):
    """The public accessors the supervisor reads (no private attributes across modules)."""
    daq = VirtualDAQ(rig)
    assert daq.model is None and daq.helper_pid is None  # nothing built before prepare()
    daq.prepare()
    try:
        assert daq.model is not None and daq.model.n == build_model(rig).n
        assert daq.helper_pid > 0 and daq.helper_pid != os.getpid()
        os.kill(daq.helper_pid, 0)  # the plant process is alive
    finally:
        daq.shutdown()


def test_rtos_is_a_leaf():
    """The OS helpers import nothing from fsms but its errors (the DAQ back ends and the
    loop both need them: the former import cycle daq <-> loop)."""
    import ast
    from pathlib import Path

    import fsms.realtime.rtos as rtos

    tree = ast.parse(Path(rtos.__file__).read_text(encoding="utf-8"))
    relative = {("." * n.level) + (n.module or "") for n in ast.walk(tree)
                if isinstance(n, ast.ImportFrom) and n.level}
    absolute = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    absolute |= {n.module for n in ast.walk(tree)
                 if isinstance(n, ast.ImportFrom) and not n.level}
    assert relative == {"..errors"}
    assert not any(m.startswith("fsms") for m in absolute)


# ---------------------------------------------------------------- faults, safety


@pytest.mark.parametrize("text, expected", [
    ("dropout:gauge@1.5", Fault("dropout", 1.5, "gauge")),
    ("stuck:pot@0.5+0.2", Fault("stuck", 0.5, "pot", 0.2)),
    ("spike:acc@2=5", Fault("spike", 2.0, "acc", None, 5.0)),
    ("late@1+0.1=0.004", Fault("late", 1.0, None, 0.1, 0.004)),
])
def test_fault_specs(text, expected):
    assert parse_fault(text) == expected
    assert parse_fault(expected.spec()) == expected


@pytest.mark.parametrize("text, message", [
    ("explode:gauge@1", "unknown fault kind"),
    ("dropout@1", "needs a channel"),
    ("dropout:torque@1", "needs a channel"),
    ("stuck:pot", "cannot read"),
    ("dropout:pot@-1", "cannot read"),
    ({"kind": "late"}, "missing key 't'"),
    ({"kind": "late", "t": 1, "when": 2}, "unknown key 'when'"),
])
def test_bad_fault_specs(text, message):
    with pytest.raises(DAQConfigError, match=message):
        parse_fault(text)


def test_safety_detects_each_input_fault():
    lim = Limits(stuck_time=0.01, max_slew=1000.0)
    sm = SafetyMonitor(lim, 1000.0, ("pot", "gauge"))
    est = {"q_r1": 0.0, "qd_r1": 0.0, "strain": 0.0}
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert sm.check({"pot": rng.normal(0, 1e-3), "gauge": rng.normal(0, 1e-3)}, est) is None
    assert "dropout" in sm.check({"pot": 0.0, "gauge": math.nan}, est)
    sm.reset()
    for _ in range(12):
        why = sm.check({"pot": 0.25, "gauge": rng.normal(0, 1e-3)}, est)
    assert why is not None and "pot stuck" in why
    sm.reset()
    sm.check({"pot": 0.0, "gauge": 0.0}, est)
    assert "spike" in sm.check({"pot": 0.0, "gauge": 1.5}, est)
    sm.reset()
    sm.check({"pot": 0.0, "gauge": 0.0}, est)
    assert sm.check({"pot": 0.0, "gauge": 1.5}, est, elapsed=0.002) is None  # late, not a spike


@pytest.mark.parametrize("est, message", [
    ({"q_r1": 1.6}, "joint angle"), ({"q_r1": -1.6}, "joint angle"),
    ({"qd_r1": 9.0}, "joint rate"), ({"strain": -2.5e-3}, "strain"),
])
def test_safety_limits(est, message):
    sm = SafetyMonitor(Limits(), 1000.0, ())
    assert message in sm.check({}, est)


def test_safety_timing_and_command():
    sm = SafetyMonitor(Limits(max_lateness=0.005, max_overruns=3), 1000.0, ())
    assert "late" in sm.check_timing(0.006, False)
    assert sm.check_timing(0.001, True) is None and sm.check_timing(0.001, True) is None
    assert "3 consecutive overruns" in sm.check_timing(0.001, True)
    assert sm.clamp(7.0) == (5.0, None)
    assert sm.clamp(math.inf)[1] == "controller: non-finite command"
    strict = SafetyMonitor(Limits(command_trip=True), 1000.0, ())
    assert "command" in strict.clamp(-6.0)[1] and strict.clamp(-6.0)[0] == -5.0


@pytest.mark.parametrize("table, message", [
    ({"max_angle": -1}, "safety.max_angle must be a number >= 0"),
    ({"max_command": 0}, "max_command must be > 0"),
    ({"watchdg": 1}, "unknown key 'safety.watchdg'"),
    ({"command_trip": "yes"}, "command_trip must be true or false"),
])
def test_bad_limits(table, message):
    with pytest.raises(ValueError, match=message):
        limits_from_dict(table)


def test_ramp_is_linear_to_zero():
    r = Ramp({"Va": 2.0}, 1.0, 0.2)
    assert r.at(1.0) == ({"Va": 2.0}, False)
    assert r.at(1.1)[0]["Va"] == pytest.approx(1.0)
    assert r.at(1.2) == ({"Va": 0.0}, True)


# ---------------------------------------------------------------- ring, timing


def test_ring_wraps_and_counts_losses():
    ring = SampleRing(("a", "b"), 8)
    try:
        for k in range(5):
            ring.push([k, -k])
        rows, cur, lost = ring.read_since(0)
        assert rows[:, 0].tolist() == [0, 1, 2, 3, 4] and cur == 5 and lost == 0
        for k in range(5, 20):
            ring.push([k, -k])
        rows, cur, lost = ring.read_since(cur)
        assert rows[:, 0].tolist() == list(range(12, 20)) and lost == 7 and cur == 20
        last, end = ring.latest(3)
        assert last[:, 1].tolist() == [-17, -18, -19] and end == 20
    finally:
        ring.close()


def test_timing_summary_by_hand():
    T = 1e-3
    period = np.array([np.nan, 1.0e-3, 1.1e-3, 0.9e-3, 1.0e-3, 1.5e-3])
    s = timing_summary(period, np.full(6, 2e-4), np.array([0, 0, 1e-4, 0, 0, 5e-4]),
                       np.array([0, 0, 0, 0, 0, 1]), 1 / T)
    assert s["overruns"] == 1 and s["cycles"] == 6 and s["deadlines_missed"] == 1
    assert s["jitter_max_us"] == pytest.approx(500.0)
    assert s["jitter_p50_us"] == pytest.approx(100.0)
    assert s["compute_p99_us"] == pytest.approx(200.0)


# ---------------------------------------------------------------- laws, estimator


def test_strain_rate_law_differentiates_a_ramp():
    c = StrainRateFeedback(1e-3, gain=0.5, cutoff_hz=100.0)
    c.reset()
    for k in range(200):
        u = c.update(k * 1e-3, {"gauge": 3.0 * k * 1e-3})["Va"]
    assert u == pytest.approx(-0.5 * 3.0, rel=1e-6)  # d(gauge)/dt = 3 V/s
    assert StrainFeedback(1e-3, 0.3).update(0.0, {"gauge": 2.0}) == {"Va": pytest.approx(0.6)}


@pytest.mark.parametrize("table, message", [
    ({}, "missing key 'controller.law'"),
    ({"law": "strain"}, "missing key 'controller.gain'"),
    ({"law": "strain", "gain": "big"}, "gain must be a number"),
    ({"law": "pid", "gain": 1}, "law must be one of"),
    ({"law": "off", "class": "x:y"}, "not both"),
    ({"law": "strain", "gain": 1, "gian": 2}, "unknown key 'controller.gian'"),
    ({"law": "coupling"}, "'controller.zeta'"),
    ({"class": "nomodule"}, "module:ClassName"),
    ({"class": "math:pi"}, "cannot build|not an fsms"),
    ({"class": "fsms.control.base:ZeroController", "options": {"gain": 1}}, "cannot build"),
])
def test_bad_controller_tables(table, message):
    with pytest.raises(ValueError, match=message):
        controller_from_config(table, 1e-3)


def test_controller_class_and_rate_check():
    c = controller_from_config({"class": "fsms.control.base:ZeroController"}, 1e-3)
    check_controller(c, 1000.0)
    with pytest.raises(ValueError, match="does not match the loop period"):
        check_controller(builtin_controller("strain", 1.0, 2e-3), 1000.0)


def test_estimator(rig):
    est = Estimator(rig.sensors, 1000.0, tip_ratio=20.0, rate_cutoff_hz=50.0)
    for k in range(400):
        q = 0.5 * k * 1e-3
        e = est.update({"pot": rig.sensors.pot_gain * q + rig.sensors.pot_offset,
                        "gauge": rig.sensors.gauge_gain * 1e-4})
    assert e["q_r1"] == pytest.approx(0.5 * 0.399)
    assert e["qd_r1"] == pytest.approx(0.5, rel=1e-6)
    assert e["strain"] == pytest.approx(1e-4) and e["tip_displacement"] == pytest.approx(2e-3)
    # a 50 ms stall: the next sample comes late, the rate estimate stays 0.5 rad/s
    q += 0.5 * 0.05
    e = est.update({"pot": rig.sensors.pot_gain * q + rig.sensors.pot_offset,
                    "gauge": 0.0}, elapsed=0.05)
    assert e["qd_r1"] == pytest.approx(0.5, rel=1e-6)


# ---------------------------------------------------------------- experiments


def test_noise_excitation_is_band_limited(rig):
    from scipy import signal as sg

    exp = NoiseExcitation(rms=0.7, f_lo=1.0, f_hi=40.0, centering=0.0, seed=3)
    exp.prepare(1000.0, 30.0, rig)
    u = np.array([exp.at(k, k * 1e-3, {})[0] for k in range(30000)])
    assert np.std(u) == pytest.approx(0.7, rel=0.02)
    f, p = sg.welch(u, 1000.0, nperseg=4096)
    inside = p[(f > 2) & (f < 35)].mean()
    assert p[f > 100].mean() < 1e-3 * inside and p[f < 0.3].mean() < 0.05 * inside


def test_decay_damping_of_an_exact_decay():
    fs, f0, z = 1000.0, 2.0, 0.03
    t = np.arange(0, 12, 1 / fs)
    wn = 2 * np.pi * f0
    x = np.where(t > 1.0, np.exp(-z * wn * (t - 1)) * np.sin(wn * np.sqrt(1 - z**2)
                                                           * (t - 1)), 0.0)
    x = x + 0.3 * np.where(t > 1, np.exp(-0.02 * 160 * (t - 1)) * np.sin(160 * (t - 1)), 0)
    f, zeta, n = decay_damping(t, x, 1.0, fs)
    assert f == pytest.approx(f0, rel=2e-3) and zeta == pytest.approx(z, rel=0.03) and n > 8


@pytest.mark.parametrize("name, options, message", [
    ("sweep", {}, "unknown experiment"),
    ("noise", {"rms": -1}, "rms must be > 0"),
    ("noise", {"amplitude": 1}, "unknown option"),
    ("decay", {"impulse": 0}, "non-zero"),
    ("none", {"rms": 1}, "takes no options"),
])
def test_bad_experiments(name, options, message):
    with pytest.raises(ValueError, match=message):
        make_experiment(name, options)


# ---------------------------------------------------------------- the log


_META = {"t": {"unit": "s"}, "a": {"unit": "V"}, "period": {"unit": "s"},
         "compute": {"unit": "s"}, "lateness": {"unit": "s"}, "overrun": {"unit": "-"}}


def _feed(ring, n0, n, rate):
    for k in range(n0, n0 + n):
        ring.push([k / rate, math.sin(k / 50), 1 / rate, 1e-4, 1e-6, 0.0])


def test_log_round_trip_and_identify_reader(tmp_path):
    names = ("t", "a", "period", "compute", "lateness", "overrun")
    ring = SampleRing(names, 4096)
    a, b = mp.Pipe()
    path = tmp_path / "r.h5"
    ctx = mp.get_context("fork")
    p = ctx.Process(target=logger_main, args=(str(path), ring, _META, 1000.0,
                                              {"x": [1, 2], "y": math.nan}, b, 0.02))
    p.start()
    _feed(ring, 0, 1500, 1000.0)
    time.sleep(0.1)
    a.send(("event", {"t": 0.5, "kind": "tap"}))
    _feed(ring, 1500, 500, 1000.0)
    a.send(("finish", "completed", {"extra": 1}))
    assert a.poll(10)
    kind, summary = a.recv()
    p.join(5)
    ring.close()
    assert kind == "done" and summary["samples"] == 2000 and summary["extra"] == 1
    log = read_log(path)
    assert log.fs == 1000.0 and log.stop_reason == "completed" and log.t.size == 2000
    assert log.units["a"] == "V" and log.config == {"x": [1, 2], "y": None}
    assert log.events == ({"t": 0.5, "kind": "tap"},)
    import fsms.identify as identify
    rec = identify.read_record(path)
    assert rec.fs == pytest.approx(1000.0) and rec.n_samples == 2000 and "a" in rec.channels


def test_log_survives_sigkill_of_its_writer(tmp_path):
    """A writer killed at a random moment leaves a file that opens, with every sample up to
    the last flush (<= 100 ms before the kill)."""
    names = ("t", "a", "period", "compute", "lateness", "overrun")
    ctx = mp.get_context("fork")
    rate = 2000.0
    for trial in range(3):
        ring = SampleRing(names, 1 << 16)
        a, b = mp.Pipe()
        path = tmp_path / f"k{trial}.h5"
        p = ctx.Process(target=logger_main, args=(str(path), ring, _META, rate, {}, b, 0.05))
        p.start()
        n = 0
        t_end = time.monotonic() + 0.6 + 0.17 * trial
        while time.monotonic() < t_end:
            _feed(ring, n, 20, rate)
            n += 20
            time.sleep(0.01)
        os.kill(p.pid, signal.SIGKILL)
        p.join(5)
        ring.close()
        log = read_log(path)
        assert log.attrs["status"] == "running"
        assert log.t.size >= n - 0.1 * rate - 40  # 100 ms plus one batch
        assert np.array_equal(log.t, np.arange(log.t.size) / rate)
        kept = repair_log(path, "writer killed")
        assert kept == log.t.size and read_log(path).stop_reason == "writer killed"


def test_ramp_time_is_bounded():
    from fsms.errors import InputError
    from fsms.realtime.safety import MAX_RAMP_TIME, limits_from_dict

    assert limits_from_dict({"ramp_time": MAX_RAMP_TIME}).ramp_time == MAX_RAMP_TIME
    for bad in (30, 1e9, float("inf"), -1, "abc"):
        with pytest.raises(InputError) as ei:
            limits_from_dict({"ramp_time": bad})
        assert "safety.ramp_time" in str(ei.value) and "\n" not in str(ei.value)
    with pytest.raises(InputError, match=r"at most 10 s \(got 30\)"):
        limits_from_dict({"ramp_time": 30})
