"""The real-time loop end to end on the virtual rig (short runs, 1-4 s each): timing and
log format, closed-loop damping against linear theory, every way a run stops (duration,
faults, controller crash, watchdog, Ctrl-C, SIGKILL of the loop process), refusals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from fsms.control.base import Controller
from fsms.realtime import DecayTest, NoiseExcitation, builtin_controller, read_log, run
from fsms.realtime.daq.virtual import parse_fault
from fsms.realtime.experiments import decay_damping

RATE = 1000.0


def _run(tmp_path, name="run.h5", law="strain", gain=0.3, **kw):
    kw.setdefault("duration", 2.0)
    ctrl = kw.pop("controller", None) or builtin_controller(law, gain if law != "off" else None,
                                                            1 / RATE)
    return run(rig="unitau", controller=ctrl, rate_hz=RATE, log=tmp_path / name, **kw)


def _assert_stopped_at_zero(res, log):
    assert res.outputs_at_stop["Va"] == 0.0
    assert log["Va"][-1] == 0.0 and log["state"][-1] == 2.0
    assert res.summary["plant"]["Va"] == 0.0  # what the (virtual) DAC outputs now
    assert log.stop_reason == res.stop_reason and log.attrs["status"] == "done"


# ---------------------------------------------------------------- a normal run


def linear_zeta(gain: float, rate: float = RATE, delay_samples: int = 0) -> float:
    """Damping ratio of the ~2 Hz closed-loop pole of Va = gain * gauge around the linear
    plant (fsms.linear.plant: servo + mechanism + sensors), sampled with a zero-order
    hold at ``rate`` — an independent prediction of what the real-time loop should give."""
    import control as ct

    from fsms import build_model, load_params
    from fsms.linear import plant

    P = plant(build_model(load_params("unitau")))
    ig = P.output_labels.index("gauge")
    Pd = ct.c2d(ct.ss(P.A, P.B[:, [0]], P.C[[ig], :], P.D[[ig], [0]]), 1 / rate)
    K = ct.tf([-gain], [1], 1 / rate)  # negative feedback of -gain: Va = +gain * gauge
    if delay_samples:
        K = K * ct.tf([1], [1] + [0] * delay_samples, 1 / rate)
    s = np.log(ct.feedback(Pd, K).poles().astype(complex)) * rate
    s = s[(s.imag > 0) & (np.abs(s) / (2 * np.pi) < 5)]
    return float(-s[0].real / abs(s[0]))


def test_decay_run_log_format_timing_and_damping(tmp_path):
    res = _run(tmp_path, duration=4.0, experiment=DecayTest(impulse=0.15, t_tap=0.3))
    assert res.stop_reason == "completed"
    log = read_log(tmp_path / "run.h5")
    n = int(round((4.0 + 0.2) * RATE)) + 1  # the run, the 0.2 s ramp, and the zero sample
    # the run ends on sample time, the 0.2 s ramp on measured time: deadlines skipped after
    # a stall of the machine during the ramp shorten it by one sample each
    n_skipped = int(np.sum(log["missed"]))
    assert log.t.size == res.samples and n - n_skipped <= res.samples <= n + 10
    assert np.allclose(log.t, np.arange(res.samples) / RATE)  # nominal sample times
    assert log.fs == RATE and log.units["Va"] == "V" and log.units["t"] == "s"
    for name in ("t", "t_read", "period", "lateness", "compute", "overrun", "pot", "acc",
                 "gauge", "q_r1", "qd_r1", "strain", "tip_displacement", "Va", "u_ctrl", "tap"):
        assert name in log.samples and log[name].ndim == 1
    assert np.all(np.isfinite(log["period"]))
    assert log.config["controller"]["law"] == "strain"
    assert log.config["rig"]["name"] == "unitau"
    # measured read times track the nominal ones, plus the deadlines skipped after stalls
    skipped = np.cumsum(log["missed"]) / RATE
    assert np.median(np.abs(log["t_read"] - log.t - skipped)) < 200e-6
    s = res.summary
    assert s["jitter_p99_us"] == res.jitter_p99_us and res.overruns == s["deadlines_missed"]
    if res.realtime["loop"]["policy"] == "SCHED_FIFO":  # loose: the 200 µs is a benchmark
        assert res.jitter_p99_us < 1000.0
        assert s["overrun_fraction"] < 0.1  # one 100 ms stall of the VM is 2.5 % of 4 s
    _assert_stopped_at_zero(res, log)
    # the ramp: linear in (measured) time from the last command to 0 over 0.2 s
    ramping = log["state"] == 1
    i0 = int(np.argmax(ramping))
    tr = log["t_read"][ramping]
    assert np.allclose(log["Va"][ramping], log["Va"][i0] * (1 - (tr - tr[0]) / 0.2),
                       atol=1e-3)
    assert tr[-1] - tr[0] == pytest.approx(0.2, abs=2e-3)
    # closed-loop damping of the 2 Hz mode vs linear theory (quick log-decrement of the tip
    # displacement)
    f, zeta, peaks = decay_damping(log.t, log["tip_displacement"], 0.3, RATE)
    assert f == pytest.approx(2.08, rel=0.02)
    assert zeta == pytest.approx(linear_zeta(0.3), rel=0.15), (zeta, linear_zeta(0.3))
    # identify's reader takes the log as it is
    import fsms.identify as identify
    rec = identify.read_record(tmp_path / "run.h5")
    assert rec.fs == pytest.approx(RATE) and rec.n_samples == res.samples  # the whole log


def test_noise_run_feeds_the_frf(tmp_path):
    import fsms.identify as identify
    res = _run(tmp_path, law="off", duration=5.0,
               experiment=NoiseExcitation(rms=1.0, f_lo=0.5, f_hi=60.0, seed=1))
    assert res.stop_reason == "completed"
    log = read_log(tmp_path / "run.h5")
    assert np.std(log["Va"][:5000]) == pytest.approx(1.0, rel=0.15)
    assert np.max(np.abs(log["q_r1"])) < 1.0  # centred
    frf = identify.frf_from_record(identify.read_record(tmp_path / "run.h5"), "Va",
                                   ["gauge"], nperseg=2048)
    f = np.asarray(frf.f)
    mag = np.abs(np.asarray(frf.H)).reshape(len(f), -1)[:, 0] if np.ndim(frf.H) > 1 else \
        np.abs(np.asarray(frf.H))
    band = (f > 15) & (f < 40)
    assert f[band][np.argmax(mag[band])] == pytest.approx(25.1, rel=0.03)


# ---------------------------------------------------------------- every way of stopping


@pytest.mark.parametrize("spec, reason", [
    ("dropout:gauge@0.5", "gauge delivered no data (dropout)"),
    ("stuck:pot@0.5", "pot stuck"),
    ("spike:gauge@0.5", "gauge jumped"),
    ("late@0.5=0.12", "timing: cycle started"),  # 0.1 s lateness limit < 0.2 s watchdog
])
def test_injected_faults_stop_with_outputs_at_zero(tmp_path, spec, reason):
    res = _run(tmp_path, duration=3.0, faults=[parse_fault(spec)],
               experiment=DecayTest(impulse=0.15, t_tap=0.2))
    assert reason in res.stop_reason, res.stop_reason
    log = read_log(tmp_path / "run.h5")
    _assert_stopped_at_zero(res, log)
    stop = next(e for e in log.events if e["kind"] == "stop")
    limit = 0.5 + 0.26 if "stuck" in spec else 0.5 + 0.05  # stuck needs stuck_time = 0.25 s
    if spec.startswith("late"):
        limit += 0.12  # the read that comes 0.12 s late is the one that trips the loop
    # faults act on measured run time; after skipped deadlines (a stall on a loaded
    # machine) the sample time t lags it
    assert 0.5 <= stop["t_read"] <= limit and stop["t"] <= stop["t_read"] + 1e-9
    i0 = int(np.argmax(log["state"] == 1))
    assert abs(log["Va"][i0]) > 0  # it ramped down from a live command


class _Crashing(Controller):
    def update(self, t, y):
        if t >= 0.5:
            raise RuntimeError("boom")
        return {"Va": 0.2}


class _Blocking(Controller):
    def __init__(self, dt, block):
        super().__init__(dt)
        self.block = block

    def update(self, t, y):
        if 0.5 <= t < 0.5 + 1e-9 + self.dt:
            time.sleep(self.block)
        return {"Va": 0.1}


class _Stalling(Controller):
    """Sleeps 8 ms in the cycle at 0.5 s (off the CPU) and busy-waits 8 ms at 1.0 s."""

    def update(self, t, y):
        if abs(t - 0.5) < 1e-9:
            time.sleep(0.008)
        elif abs(t - 1.0) < 1e-9:
            end = time.perf_counter() + 0.008
            while time.perf_counter() < end:
                pass
        return {"Va": 0.1}


def test_a_stall_skips_the_deadlines_it_missed_and_shows_where_the_time_went(tmp_path):
    """After an 8 ms cycle the loop skips the ~7 deadlines it missed instead of running 7
    cycles back to back; compute_cpu tells a cycle that lost the CPU (sleep) from one that
    used it (busy wait)."""
    res = _run(tmp_path, controller=_Stalling(1 / RATE), duration=1.5)
    assert res.stop_reason == "completed"
    log = read_log(tmp_path / "run.h5")
    for t_stall, busy in ((0.5, False), (1.0, True)):
        k = int(np.argmin(np.abs(log.t - t_stall)))
        comp, cpu = log["compute"][k], log["compute_cpu"][k]
        assert comp >= 0.008 and log["overrun"][k] == 1.0
        if busy:
            assert cpu >= 0.007
        else:
            assert comp - cpu >= 0.007
        # the next cycle starts ~7 periods late and skips them (catching up would be ~7
        # overruns in a row; a stall of the machine may add one or two)
        assert log["missed"][k + 1] >= 6
        assert np.sum(log["overrun"][k + 1:k + 10]) <= 3
    ok = (log["compute"] < 0.004) & (log["compute"] > 0)
    assert np.all(log["compute_cpu"][ok] <= log["compute"][ok] + 20e-6)  # CPU <= wall
    assert np.all(log["compute_cpu"] >= 0)


def test_controller_crash_stops_with_outputs_at_zero(tmp_path):
    res = _run(tmp_path, controller=_Crashing(1 / RATE))
    assert res.stop_reason == "controller error: RuntimeError: boom"
    log = read_log(tmp_path / "run.h5")
    _assert_stopped_at_zero(res, log)
    assert log["Va"][499] == pytest.approx(0.2) and log["Va"][500] == pytest.approx(0.2)


@pytest.mark.parametrize("block, reason", [
    (0.5, "watchdog: loop heartbeat stalled"),         # stops by itself after the stall
    (4.0, "watchdog: loop stalled for more than 0.2 s and was killed"),
])
def test_watchdog(tmp_path, block, reason):
    res = _run(tmp_path, controller=_Blocking(1 / RATE, block), duration=3.0)
    assert res.stop_reason == reason
    log = read_log(tmp_path / "run.h5")
    assert res.outputs_at_stop["Va"] == 0.0 and res.summary["plant"]["Va"] == 0.0
    assert any(e["kind"] == "watchdog" for e in log.events)


def test_sigkill_of_the_loop_process(tmp_path):
    """SIGKILL the loop after 2 s of a 3 s run (the 10 s version is in benchmarks/): the log
    opens with >= 98 % of the samples up to the kill, the DAC is zeroed, the reason kept."""
    killed = {}

    def on_start(info):
        def kill():
            time.sleep(2.0)
            killed["t"] = time.monotonic()
            os.kill(info["loop_pid"], signal.SIGKILL)
        threading.Thread(target=kill, daemon=True).start()

    res = _run(tmp_path, duration=3.0, on_start=on_start,
               experiment=DecayTest(impulse=0.15, t_tap=0.5))
    assert res.stop_reason == "loop process killed by signal SIGKILL"
    log = read_log(tmp_path / "run.h5")
    # the samples cover >= 98 % of the 2 s (measured time; deadlines skipped after a stall
    # of the machine are counted in 'missed' and leave no sample)
    assert log["t_read"][-1] >= 0.98 * 2.0
    assert log.t.size + np.sum(log["missed"]) >= 0.98 * 2.0 * RATE
    assert log.t.size < 2.5 * RATE
    assert res.outputs_at_stop["Va"] == 0.0 and res.summary["plant"]["Va"] == 0.0
    assert log.stop_reason == res.stop_reason


def test_ctrl_c(tmp_path):
    log = tmp_path / "c.h5"
    p = subprocess.Popen([sys.executable, "-m", "fsms.cli", "rt", "run", "--duration", "20",
                          "--log", str(log), "--law", "strain", "--gain", "0.3",
                          "--experiment", "decay", "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    t_end = time.monotonic() + 60
    while not log.exists() and time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.1)
    time.sleep(1.0)
    os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    data = json.loads(out)
    assert data["stop_reason"] == "interrupted (Ctrl-C)"
    assert data["outputs_at_stop"]["Va"] == 0.0
    rl = read_log(log)
    assert rl.stop_reason == "interrupted (Ctrl-C)" and rl["Va"][-1] == 0.0
    assert 0.8 * RATE < rl.t.size < 10 * RATE


class _SlowStart(Controller):
    """Stalls once, at its first dry-run sample, as a start-up transient would."""

    def __init__(self, dt):
        super().__init__(dt)
        self.stalled = False

    def update(self, t, y):
        if not self.stalled:
            self.stalled = True
            time.sleep(0.15)
        return {"Va": 0.0}


def test_a_start_up_stall_does_not_refuse_the_run(tmp_path):
    """One 150 ms stall leaves the first dry-run window's lateness far above half a period
    for ~150 cycles; the dry run takes a fresh window instead of refusing the rate."""
    res = _run(tmp_path, controller=_SlowStart(1 / RATE), duration=0.5)
    assert res.stop_reason == "completed", res.stop_reason
    pre = read_log(tmp_path / "run.h5").config["preflight"]
    assert pre["windows"] >= 2 and pre["lateness_p90_us"] < 500.0


def test_refusal_names_the_cause():
    from fsms.realtime.cycle import refusal

    slow = refusal(1000.0, 1e-3, 900e-6, 1e-6, 3)
    assert "cannot hold 1000 Hz" in slow and "try at most about 700 Hz" in slow
    busy = refusal(1000.0, 1e-3, 50e-6, 3e-3, 3)
    assert "kept waiting by other load" in busy and "try at most" not in busy


# ---------------------------------------------------------------- bad input: exit 2


def _main(capsys, *args):
    from fsms.cli import main

    rc = main(["rt", "run", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("args, message", [
    (["--backend", "labview"], "unknown DAQ back end 'labview'"),
    (["--rate", "50000"], "--rate must be 1..20000 Hz"),
    (["--rate", "20000"], "cannot hold 20000 Hz"),
    (["--duration", "-1"], "--duration must be > 0"),
    (["--law", "strain"], "needs a gain"),
    (["--law", "pid", "--gain", "1"], "unknown law 'pid'"),
    (["--gain", "1"], "--gain needs --law"),
    (["--experiment", "sweep"], "unknown experiment 'sweep'"),
    (["--fault", "dropout:torque@1"], "needs a channel"),
    (["--params", "nosuchrig"], "unknown preset 'nosuchrig'"),
    (["--backend", "nidaqmx"], "needs --daq-config FILE"),
    (["--realtime", "maybe"], "--realtime must be auto, on or off"),
    (["--monitor", "--monitor-host", "example.org"], "--monitor-host must be an IP"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    log = tmp_path / "bad.h5"
    rc, out, err = _main(capsys, "--duration", "1", "--log", str(log), *args)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert not log.exists()  # refused before any output was driven or file written


def test_bad_files_exit_2(tmp_path, capsys):
    ctl = tmp_path / "ctl.toml"
    ctl.write_text('[controller]\nlaw = "strain"\n')
    daq = tmp_path / "daq.toml"
    daq.write_text('[daq]\n[[daq.inputs]]\nname = "pot"\nchannel = "Dev1/ai0"\n')
    safety = tmp_path / "safety.toml"
    safety.write_text("[safety]\nmax_angel = 1.0\n")
    cases = [
        (["--controller", str(ctl)], "ctl.toml: missing key 'controller.gain'"),
        (["--backend", "nidaqmx", "--daq-config", str(daq)], "missing an input named 'gauge'"),
        (["--daq-config", str(safety)], "unknown key 'safety.max_angel'"),
        (["--log", str(tmp_path / "nodir" / "x.h5")], "does not exist"),
        (["--log", str(tmp_path / "x.csv")], "give a .h5 path"),
    ]
    for args, message in cases:
        base = ["--duration", "1"]
        if "--log" not in args:
            base += ["--log", str(tmp_path / "ok.h5")]
        rc, out, err = _main(capsys, *base, *args)
        assert rc == 2 and message in err and len(err.splitlines()) == 1, (args, err)
    assert not (tmp_path / "ok.h5").exists()


def test_unwritable_log_path(tmp_path, capsys):
    if os.geteuid() == 0:
        target = "/proc/fsms-cannot-write.h5"  # even root cannot create files in /proc
    else:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o500)
        target = str(d / "x.h5")
    rc, out, err = _main(capsys, "--duration", "1", "--log", target)
    assert rc == 2 and "cannot write" in err and len(err.splitlines()) == 1


def test_nidaqmx_without_driver_or_package(tmp_path, capsys):
    daq = tmp_path / "daq.toml"
    daq.write_text('[daq]\ndevice = "Dev1"\n'
                   '[[daq.inputs]]\nname = "pot"\nchannel = "Dev1/ai0"\n'
                   '[[daq.inputs]]\nname = "gauge"\nchannel = "Dev1/ai1"\n'
                   '[[daq.outputs]]\nname = "Va"\nchannel = "Dev1/ao0"\n')
    rc, out, err = _main(capsys, "--duration", "1", "--log", str(tmp_path / "x.h5"),
                         "--backend", "nidaqmx", "--daq-config", str(daq))
    assert rc == 2 and len(err.splitlines()) == 1
    assert "pip install 'fsms[nidaq]'" in err or "driver is not installed" in err, err


def test_replay(tmp_path, capsys):
    from fsms.cli import main

    res = _run(tmp_path, duration=1.0, experiment=DecayTest(t_tap=0.2))
    capsys.readouterr()
    assert main(["rt", "replay", str(res.log), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["samples"] == res.samples and d["stop_reason"] == "completed"
    assert os.path.getsize(d["plot"]) > 10_000
    assert [e["kind"] for e in d["events"]] == ["tap", "stop"]
    assert d["analysis"] is not None and d["experiment"]["name"] == "decay"


# ---------------------------------------------------------------- stop escalation

_SUPERVISOR = r"""
import json, sys
from fsms.control.base import Controller
from fsms.realtime import run

class Const(Controller):
    # a constant 1 V: the stop ramp is visible in the log
    def update(self, t, y):
        return {"Va": 1.0}

def on_start(info):
    with open(sys.argv[2], "w") as fh:
        json.dump(info, fh)

res = run(rig="unitau", controller=Const(1e-3), rate_hz=1000.0, duration=60.0,
          log=sys.argv[1], daq_config={"safety": {"ramp_time": 10.0}}, on_start=on_start)
print(json.dumps(res.to_json()))
"""


def _start_supervisor(tmp_path):
    info = tmp_path / "info.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.Popen([sys.executable, "-c", _SUPERVISOR, str(tmp_path / "s.h5"), str(info)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and p.poll() is None:
        if info.exists() and info.stat().st_size:
            time.sleep(0.05)
            return p, json.loads(info.read_text())
        time.sleep(0.05)
    p.kill()
    raise AssertionError(p.communicate()[1])


def _alive(pid) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return "\nState:\tZ" not in fh.read()
    except OSError:
        return False


@pytest.mark.parametrize("first, second", [(signal.SIGINT, signal.SIGINT),
                                           (signal.SIGINT, signal.SIGTERM),
                                           (signal.SIGTERM, signal.SIGTERM)])
def test_a_second_stop_signal_zeroes_the_outputs_at_once(tmp_path, first, second):
    """The longest allowed ramp (10 s) from 1 V: the first signal starts it, a second Ctrl-C
    or SIGTERM during it zeroes the output within 50 ms (the loop's own clock)."""
    p, info = _start_supervisor(tmp_path)
    try:
        time.sleep(0.5)
        os.kill(p.pid, first)
        time.sleep(0.6)
        sent = time.monotonic_ns()
        os.kill(p.pid, second)
        out, err = p.communicate(timeout=30)
        done = time.monotonic_ns()
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert (done - sent) < 8e9  # not the 9.4 s left of the ramp
    res = json.loads(out)
    assert res["stop_reason"] == ("interrupted (Ctrl-C)" if first == signal.SIGINT
                                  else "terminated (SIGTERM)")
    assert res["outputs_at_stop"]["Va"] == 0.0
    log = read_log(tmp_path / "s.h5")
    esc = [e for e in log.events if e.get("kind") == "stop" and "escalated" in e["reason"]]
    assert len(esc) == 1, log.events
    ev = esc[0]
    assert 0 <= ev["mono_ns"] - sent < 50e6, (ev["mono_ns"] - sent) / 1e6
    # mid-ramp when escalated (about 1 - 0.6/10 of 1 V), zero from that sample on
    assert 0.8 < ev["outputs_before"]["Va"] < 1.0
    after = log.t >= ev["t"] - 1e-9
    assert np.all(log["Va"][after] == 0.0) and after.sum() >= 1
    before = log["Va"][~after]
    assert before[-1] > 0.8 and np.all(np.diff(before[-500:]) <= 1e-12)  # was ramping


def test_sigterm_exits_143(tmp_path):
    log = tmp_path / "t.h5"
    p = subprocess.Popen([sys.executable, "-m", "fsms.cli", "rt", "run", "--duration", "20",
                          "--log", str(log), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t_end = time.monotonic() + 60
    while not log.exists() and time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.1)
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert json.loads(out)["stop_reason"] == "terminated (SIGTERM)"
    assert read_log(log).stop_reason == "terminated (SIGTERM)"


def test_sigkill_of_the_supervisor_zeroes_and_logs_the_stop(tmp_path):
    """The supervisor dies at 1 V with a 10 s ramp configured: the loop (parent death)
    zeroes at once, and the log ends at zero with a stop event giving the outputs."""
    p, info = _start_supervisor(tmp_path)
    pids = [info["loop_pid"], info["logger_pid"], info["plant_pid"]]
    try:
        time.sleep(0.8)
        p.kill()
        p.wait(10)
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and any(_alive(q) for q in pids[:2]):
            time.sleep(0.05)
        assert not any(_alive(q) for q in pids[:2])
    finally:
        for q in pids:
            if q and _alive(q):
                os.kill(q, signal.SIGKILL)
    log = read_log(tmp_path / "s.h5")
    assert log.stop_reason == "supervisor process died"
    stops = [e for e in log.events if e.get("kind") == "stop"]
    final = stops[-1]
    assert final["reason"] == "supervisor process died" and final["loop_zeroed"], stops
    assert final["outputs"] == {"Va": 0.0} and final["state"] == "zero"
    # zeroed at once, not ramped: from (about) 1 V straight to 0
    assert log["Va"][-1] == 0.0 and log["state"][-1] == 2
    last_on = np.flatnonzero(log["Va"] != 0.0)[-1]
    assert log["Va"][last_on] > 0.95 and last_on >= log.t.size - 3
    assert np.max(log["Va"]) == 1.0 and 0.5 * RATE < log.t.size < 3 * RATE
