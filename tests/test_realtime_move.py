"""``fsms rt run --experiment move``: a macro slew on the virtual rig, through the real-time
loop (issue 20, acceptance 5).

The run's settling time of the end point (the quick analysis: from the logged estimates,
fsms move's settling function) against ``fsms move``'s for the same scenario, and against
an offline reference on an independent path (the sampled plant given the exact slew
signal as its base motion, the true end point from the state, no loop, no estimation);
the macro command the loop sent against the closed-form profile; the macro axis's stop
ramp; bad move specs refused in one line, exit 2, before anything moves (no log).

Runs are short (3-4 s simulated at 1 kHz, the rate the loaded test machine keeps, as in
tests/test_realtime_loop.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fsms
from fsms.control.move import MoveSpec, run_move, settling_time
from fsms.realtime import read_log, run
from fsms.realtime.cycle import macro_stop_ramp
from fsms.realtime.daq.virtual import parse_fault
from fsms.realtime.experiments import MoveExperiment
from fsms.simulate import BaseMotion
from fsms.simulate.plant import VirtualPlant
from fsms.simulate.sampled import run_sampled

RATE = 1000.0
START = 0.2  # s of rest before the move (the experiment's default)


@pytest.fixture(scope="module")
def model():
    return fsms.build_model(fsms.load_params("unitau"))


def _quintic_shaped(t, slew, T, amplitudes, times):
    """The slew angle of a quintic rest-to-rest move convolved with an impulse train, in
    closed form (independent of fsms's signal code)."""
    out = np.zeros_like(t)
    for a, ti in zip(amplitudes, times):
        tau = np.clip((t - ti) / T, 0.0, 1.0)
        out += a * slew * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    return out


def _servo_held_reference(model, command, duration, tolerances, period):
    """The same slew on the sampled plant (servo at Va = 0), the slew given exactly as the
    plant's base motion: settling time (s from the move's start) of the true end point."""
    plant = VirtualPlant(model.params, model, base=BaseMotion(slew=command))
    res = run_sampled(plant, 1.0 / RATE, duration)
    zero = np.zeros(model.n)
    rigid = model.outputs(zero, zero)
    ee = [model.outputs(q, zero) for q in res.q]
    err = np.hypot([o["end_effector_x"] - rigid["end_effector_x"] for o in ee],
                   [o["end_effector_y"] - rigid["end_effector_y"] for o in ee])
    return {f"{v:g}": settling_time(res.t, err, v, period) for v in tolerances}


# ---------------------------------------------------------------- the macro axis's stop


def test_macro_stop_ramp_decelerates_to_rest_consistently():
    rate, angle, Tr = 2.0, 0.3, 0.2
    tau = np.linspace(0.0, 0.3, 3001)
    a, r, acc = np.array([macro_stop_ramp(x, angle, rate, Tr) for x in tau]).T
    assert r[0] == rate and a[0] == angle
    assert np.all(r[tau >= Tr] == 0.0) and np.all(acc[tau >= Tr] == 0.0)
    assert np.allclose(acc[tau < Tr], -rate / Tr)
    # the angle is the integral of the rate (trapezoidal rule on a fine grid)
    integral = angle + np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(tau))])
    assert np.max(np.abs(a - integral)) < 1e-6
    assert a[-1] == pytest.approx(angle + 0.5 * rate * Tr)
    assert macro_stop_ramp(0.05, angle, rate, 0.0) == (angle, 0.0, 0.0)  # no ramp: at once


# ---------------------------------------------------------------- settling vs fsms move


@pytest.mark.parametrize("shaper, gain, tol, duration", [
    ("zvd", None, 1e-3, 3.0),   # shaped: settles to 1 mm at the end of the move
    ("none", None, 0.05, 4.0),  # unshaped: 62 mm residual, 1.7 % damping: 50 mm after ~2 s
    ("none", 2.6, 0.01, 4.0),   # damped (--law coupling --gain 2.6): 10 mm after ~2 s
])
def test_move_on_the_virtual_rig_settles_like_fsms_move(tmp_path, model, shaper, gain, tol,
                                                        duration):
    from fsms.realtime import builtin_controller

    exp = MoveExperiment(slew=90.0, time=1.0, shaper=shaper, tol=(tol,))
    ctrl = builtin_controller("coupling", gain, 1.0 / RATE, model=model) if gain else None
    res = run(rig="unitau", rate_hz=RATE, duration=duration, log=tmp_path / "move.h5",
              experiment=exp, controller=ctrl, seed=3)
    assert res.stop_reason == "completed", res.stop_reason
    got = res.analysis["settling_time_s"][f"{tol:g}"]
    T = exp.move_time
    strategy = ("none" if shaper == "none" else "shaping") if gain is None else (
        "damping" if shaper == "none" else "shaping+damping")
    spec = MoveSpec(slew=math.pi / 2, move_time=1.0, shaper=shaper if shaper != "none"
                    else "zvd", strategies=(strategy,), settle=duration - START - T,
                    tolerances=(tol,), rate_hz=RATE, gain=gain,
                    zeta=None if gain else 0.1)
    ref, _ = run_move(model, spec)
    want = ref["strategies"][strategy]["settling_time_s"][f"{tol:g}"]
    assert got is not None and want is not None, (got, want)
    assert got == pytest.approx(want, rel=0.10), (got, want)
    if gain is None:
        # the offline servo-held reference (exact slew, true end point): a few samples
        held = _servo_held_reference(model, exp.command, T + spec.settle, (tol,),
                                     exp.period)
        assert got == pytest.approx(held[f"{tol:g}"], abs=0.02), (got, held)
    log = read_log(tmp_path / "move.h5")
    # the log: the macro command the loop sent, against the closed-form shaped quintic
    for name, unit in (("base_theta", "rad"), ("base_thetadot", "rad/s"),
                       ("base_thetaddot", "rad/s^2")):
        assert log.units[name] == unit
    sh = exp.config()["shaper"] or {"amplitudes": [1.0], "times": [0.0]}
    run_part = log["state"] == 0
    t = log["t_read"][run_part]  # the command is the profile at the measured time
    want_theta = _quintic_shaped(t - START, math.pi / 2, 1.0, sh["amplitudes"], sh["times"])
    # linear interpolation in the 1 ms table: |theta''| dt^2 / 8 ~ 1e-6 rad
    assert np.max(np.abs(log["base_theta"][run_part] - want_theta)) < 1e-5
    assert log["base_theta"][run_part][-1] == pytest.approx(math.pi / 2, abs=1e-12)
    rate = np.gradient(want_theta, t)
    assert np.max(np.abs(log["base_thetadot"][run_part] - rate)) < 2e-3 * np.max(rate)
    assert log.config["experiment"]["name"] == "move"
    # the residual vibration, too (the largest end-point error after the move): the
    # estimate carries the ADC's noise (1 LSB rms on the pot: 0.05 mm at the end point of
    # the 0.3 m arm), which a maximum over ~2000 samples meets at up to ~4-5 sigma
    sens = model.params.sensors
    sigma = model.params.links[0].length * 20.0 / 2**16 / sens.pot_gain
    want_res = ref["strategies"][strategy]["residual_end_point_m"]
    assert abs(res.analysis["residual_end_point_m"] - want_res) <= 0.10 * want_res + 5 * sigma


def test_compensation_in_the_loop_holds_the_end_point_like_fsms_move(tmp_path, model):
    """The shaped move with --law coupling --compensate: fsms move's MoveController in the
    loop.  The peak end-point error (2 mm instead of 47 mm) agrees with fsms move's within
    10 %.  (Its residual, ~1 mm, sits where the estimate from pot and gauge -- the beam in
    its first mode -- is no longer exact: the settling time to 1 mm is not compared.)"""
    from fsms.realtime import builtin_controller

    exp = MoveExperiment(slew=90.0, time=1.0, shaper="zvd", compensate=True, tol=(2e-3,))
    ctrl = builtin_controller("coupling", 2.6, 1.0 / RATE, model=model)
    res = run(rig="unitau", rate_hz=RATE, duration=3.0, log=tmp_path / "comp.h5",
              experiment=exp, controller=ctrl, seed=5)
    assert res.stop_reason == "completed", res.stop_reason
    spec = MoveSpec(slew=math.pi / 2, move_time=1.0, shaper="zvd", gain=2.6, zeta=None,
                    strategies=("shaping+damping+compensation",), settle=1.5,
                    tolerances=(2e-3,), rate_hz=RATE)
    ref, _ = run_move(model, spec)
    want = ref["strategies"]["shaping+damping+compensation"]["peak_end_point_error_m"]
    assert res.analysis["peak_end_point_error_m"] == pytest.approx(want, rel=0.10)
    assert read_log(tmp_path / "comp.h5").config["controller"]["compensate"] is True


def test_a_stop_during_the_move_brings_the_macro_axis_to_rest(tmp_path):
    exp = MoveExperiment(slew=90.0, time=1.0)
    res = run(rig="unitau", rate_hz=RATE, duration=3.0, log=tmp_path / "stop.h5",
              experiment=exp, faults=[parse_fault("dropout:gauge@0.6")], seed=4)
    assert "gauge delivered no data" in res.stop_reason
    log = read_log(tmp_path / "stop.h5")
    ramp = log["state"] >= 1
    i0 = int(np.argmax(ramp))
    rate0 = log["base_thetadot"][i0 - 1]
    assert rate0 > 1.0  # stopped mid-move, at speed
    # then a constant deceleration to rest over the ramp time (0.2 s, on measured time)
    assert np.allclose(log["base_thetaddot"][ramp & (log["base_thetadot"] > 0)],
                       -rate0 / 0.2, rtol=0.05)
    assert log["base_thetadot"][-1] == 0.0 and log["base_thetaddot"][-1] == 0.0
    assert np.all(np.diff(log["base_theta"][ramp]) >= 0)  # no jump back
    assert log["Va"][-1] == 0.0


# ---------------------------------------------------------------- refusals


def _main(capsys, *args):
    from fsms.cli import main

    rc = main(["rt", "run", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _ni_config(path, macro: str = ""):
    path.write_text('[daq]\ndevice = "Dev1"\n'
                    '[[daq.inputs]]\nname = "pot"\nchannel = "Dev1/ai0"\n'
                    '[[daq.inputs]]\nname = "gauge"\nchannel = "Dev1/ai1"\n'
                    '[[daq.outputs]]\nname = "Va"\nchannel = "Dev1/ao0"\n' + macro)
    return str(path)


@pytest.mark.parametrize("args, message", [
    (["--time", "0.5", "--vmax", "100"], "experiment.vmax: the quintic slew of 90 deg in "
                                         "0.5 s peaks at 337.5 deg/s, above 100 deg/s"),
    (["--time", "0.5", "--amax", "1000"], "peaks at 2078 deg/s^2, above 1000 deg/s^2"),
    (["--profile", "trapezoidal", "--time", "1", "--vmax", "90"],
     "peaks at 135 deg/s, above 90 deg/s"),
    (["--shaper", "zzz"], "experiment.shaper must be one of none, zv, zvd, zvdd, ei"),
    (["--time", "2.5"], "do not fit in --duration 3 s"),
    (["--params", "paper"], "needs a rig with macro motion (formulation 'full')"),
    (["--tol", "-1"], "experiment.tol must be a positive number"),
    (["--q0", "0.1,0.2"], "experiment.q0: expected 1 joint angle(s), rad (got 2)"),
])
def test_bad_move_specs_exit_2_with_one_line(tmp_path, capsys, args, message):
    log = tmp_path / "bad.h5"
    rc, out, err = _main(capsys, "--experiment", "move", "--duration", "3", "--log",
                         str(log), *args)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert not log.exists()


@pytest.mark.parametrize("args, message", [
    # at q_r = 1.5 rad the 0.3 m arm points nearly along the deflection: 0.2992 m + 26 mm
    (["--q0", "1.5", "--law", "coupling", "--gain", "2.6"],
     "the micro arm (0.3 m at q_r = 1.5 rad) cannot reach that far across the beam"),
    (["--law", "strain", "--gain", "0.3"], "experiment.compensate needs --law coupling"),
    ([], "experiment.compensate needs --law coupling"),
])
def test_unreachable_or_impossible_compensation_exits_2(tmp_path, capsys, args, message):
    log = tmp_path / "bad.h5"
    rc, out, err = _main(capsys, "--experiment", "move", "--shaper", "zvd", "--compensate",
                         "--duration", "3", "--log", str(log), *args)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not log.exists()


def test_check_reach_against_the_geometry():
    """l sin(q + w') = l sin(q0) - w: reachable iff |l sin q0| + w <= l, and then the joint
    angle asin((l sin q0 + w) / l) + w' must stay within the limit."""
    from fsms.errors import InputError
    from fsms.realtime.experiments import check_reach

    check_reach(0.3, 0.0, 0.05, 0.1, math.pi / 2)  # asin(1/6) + 0.1 = 0.267 rad
    with pytest.raises(InputError, match="cannot reach"):
        check_reach(0.3, math.asin(0.9), 0.031, 0.0, math.pi / 2)  # 0.27 + 0.031 > 0.3
    check_reach(0.3, math.asin(0.9), 0.029, 0.0, math.pi / 2)
    with pytest.raises(InputError, match="needs the joint at up to 15.19 deg"):
        check_reach(0.3, 0.0, 0.05, math.radians(5.6), math.radians(15.0))


def test_move_options_need_the_move_experiment(tmp_path, capsys):
    rc, out, err = _main(capsys, "--duration", "3", "--log", str(tmp_path / "x.h5"),
                         "--experiment", "decay", "--slew", "45")
    assert rc == 2 and "--slew is an option of --experiment move" in err
    assert len(err.strip().splitlines()) == 1


def test_hardware_without_a_macro_output_is_refused(tmp_path, capsys):
    """Checked before the driver: the missing key is named; an output whose range and gain
    cannot command the move's peak rate is refused too; with a fitting one the run gets as
    far as the driver (not installed here)."""
    base = ["--experiment", "move", "--duration", "3", "--log", str(tmp_path / "x.h5"),
            "--backend", "nidaqmx", "--daq-config"]
    rc, _, err = _main(capsys, *base, _ni_config(tmp_path / "a.toml"))
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "add an output named 'base_thetadot'" in err and "[[daq.outputs]]" in err
    # 10 V at 5 V per rad/s: 2 rad/s (114.6 deg/s) < the quintic's 2.95 rad/s (168.75 deg/s)
    weak = '[[daq.outputs]]\nname = "base_thetadot"\nchannel = "Dev1/ao1"\ngain = 5.0\n'
    rc, _, err = _main(capsys, *base, _ni_config(tmp_path / "b.toml", weak))
    assert rc == 2 and "peaks at 168.7 deg/s" in err and "(114.6 deg/s" in err, err
    ok = '[[daq.outputs]]\nname = "base_thetadot"\nchannel = "Dev1/ao1"\ngain = 2.0\n'
    rc, _, err = _main(capsys, *base, _ni_config(tmp_path / "c.toml", ok))
    assert rc == 2 and ("pip install 'fsms[nidaq]'" in err
                        or "driver is not installed" in err), err
    assert not (tmp_path / "x.h5").exists()
