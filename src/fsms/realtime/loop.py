"""The fixed-rate real-time loop, in its own process, and the supervisor that runs it.

Processes of one run (``ps -o pid,comm`` names)::

    supervisor (the caller of run(), e.g. `fsms rt run`): validation, Ctrl-C, watchdog,
    |                                    live monitor, final zeroing of the outputs
    +-- fsms-rt-loop   read -> estimate -> safety -> controller/experiment -> write -> ring
    +-- fsms-rt-log    ring -> HDF5, flushed every 50 ms
    +-- fsms-rt-plant  the virtual rig (virtual back end only)

Timing.  Cycle k is due at ``t0 + k T`` on ``CLOCK_MONOTONIC``.  The loop sleeps until
``spin`` µs before the deadline and spins for the rest (hybrid sleep/spin); it never skips
a cycle — a late cycle runs at once and the loop catches up — so sample k always has the
nominal time ``t = k T`` (``t_read`` is the measured one).  Per cycle it records the
period (start-to-start), lateness (start - deadline), computation time (start to the end
of the write) and whether it overran (finished after the next deadline).

Real-time settings (``RealtimeSettings``, mode ``auto``): ``SCHED_FIFO`` priority 80 for
the loop and 70 for the virtual plant, the loop pinned to the last CPU and the plant to the
first, ``mlockall``, 1 ns timer slack, garbage collector frozen and disabled.  Where the OS
refuses (no ``CAP_SYS_NICE``/rtprio limit, one CPU, not Linux) the loop runs at normal
priority with a longer spin (``fallback``, recorded in the log); mode ``on`` makes that an
error, ``off`` skips it.

Before any output is driven the loop runs a dry run (``preflight`` s, outputs held at
zero) at the requested rate; when the machine cannot hold the rate (cycle time above 80 %
of the period or starts later than half a period, at the 90th percentile) the run is
refused with one line — a rate that passes but then overruns is run and the overruns are
reported (and trip the loop after ``safety.max_overruns`` in a row).
"""

from __future__ import annotations

import gc
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..names import Signals
from .log import signal_schema

__all__ = ["MAX_RATE_HZ", "RealtimeSettings", "RunResult", "mp_context", "realtime_setup",
           "run", "wait_until"]

MAX_RATE_HZ = 20000.0
STOP_TEXT = {1: "interrupted (Ctrl-C)", 2: "stop button (monitor)",
             3: "watchdog: loop heartbeat stalled", 4: "terminated (SIGTERM)",
             5: "logger process failed", 6: "stop requested"}
# ctl (shared int64) slots
C_STOP, C_HEART, C_LAST_NS, C_STATE, C_T0_NS, C_PID = 0, 1, 2, 3, 4, 5
S_INIT, S_PREFLIGHT, S_RUNNING, S_STOPPING, S_DONE = 0, 1, 2, 3, 4
RUN, RAMP, DONE = 0, 1, 2


def mp_context():
    """``fork`` where available (children inherit compiled kernels), else ``spawn``."""
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


# ---------------------------------------------------------------- real-time settings


@dataclass(frozen=True)
class RealtimeSettings:
    """How hard the OS is asked for real time (see module docstring)."""

    mode: str = "auto"           # auto | on | off
    priority: int = 80           # SCHED_FIFO priority of the loop
    plant_priority: int = 70     # ... and of the virtual plant
    loop_cpu: int | None = None  # default: the last allowed CPU
    plant_cpu: int | None = None  # default: the first allowed CPU
    spin_us: float | None = None  # spin before each deadline; default min(150 µs, T/4)
                                  # with SCHED_FIFO, min(400 µs, T/2) without
    lock_memory: bool = True
    max_catchup: int = 5         # a cycle starting later than this many periods skips the
                                 # deadlines it missed instead of catching up on them

    def __post_init__(self):
        if self.mode not in ("auto", "on", "off"):
            raise InputError(f"--realtime must be auto, on or off (got {self.mode!r})")
        if not 1 <= self.priority <= 99 or not 1 <= self.plant_priority <= 99:
            raise InputError("real-time priorities must be 1..99")
        if self.spin_us is not None and not (0 <= self.spin_us <= 1e5):
            raise InputError(f"spin_us must be 0..100000 (got {self.spin_us})")
        if not (isinstance(self.max_catchup, int) and self.max_catchup >= 1):
            raise InputError(f"max_catchup must be an integer >= 1 (got {self.max_catchup})")

    def for_process(self, role: str) -> dict[str, Any] | None:
        if self.mode == "off":
            return None
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        if role == "loop":
            cpu = self.loop_cpu if self.loop_cpu is not None else (cpus[-1] if cpus else None)
            prio = self.priority
        else:
            cpu = self.plant_cpu if self.plant_cpu is not None else (cpus[0] if cpus else None)
            prio = self.plant_priority
        return {"mode": self.mode, "priority": prio, "cpu": cpu, "n_cpus": len(cpus),
                "lock_memory": self.lock_memory}


def realtime_setup(rt: Mapping[str, Any] | None, *, name: str) -> dict[str, Any]:
    """Apply real-time settings to the calling process; a report of what took effect.

    Raises ``RuntimeError`` when ``rt['mode'] == 'on'`` and the OS refuses.
    """
    from .log import _set_name

    _set_name(name)
    report: dict[str, Any] = {"process": name, "pid": os.getpid(), "policy": "SCHED_OTHER",
                              "priority": 0, "cpu": None, "mlock": False, "notes": []}
    try:  # 1 ns timer slack: sleeps end when asked, not up to 50 µs later
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(29, 1, 0, 0, 0) == 0:  # PR_SET_TIMERSLACK
            report["timer_slack_ns"] = 1
    except Exception:  # noqa: BLE001
        libc = None
    if not rt:
        report["notes"].append("real-time settings off")
        return report
    strict = rt.get("mode") == "on"
    problems = []
    if rt.get("n_cpus", 2) < 2:
        problems.append("only one CPU: a SCHED_FIFO loop would starve the other processes")
    else:
        if rt.get("cpu") is not None and hasattr(os, "sched_setaffinity"):
            try:
                os.sched_setaffinity(0, {int(rt["cpu"])})
                report["cpu"] = int(rt["cpu"])
            except OSError as exc:
                problems.append(f"CPU pinning refused ({exc.strerror})")
        if hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(rt["priority"])))
                report["policy"] = "SCHED_FIFO"
                report["priority"] = int(rt["priority"])
            except OSError as exc:
                problems.append(f"SCHED_FIFO refused ({exc.strerror}; needs root, "
                                "CAP_SYS_NICE or an rtprio limit)")
        else:
            problems.append("no SCHED_FIFO on this OS")
    if rt.get("lock_memory") and libc is not None:
        try:
            if libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
                report["mlock"] = True
            else:
                problems.append(f"mlockall refused (errno {ctypes.get_errno()})")
        except Exception:  # noqa: BLE001
            problems.append("mlockall unavailable")
    report["notes"] += problems
    if strict and report["policy"] != "SCHED_FIFO":
        raise RuntimeError("real-time scheduling not available: " + "; ".join(problems))
    return report


def wait_until(deadline_ns: int, spin_ns: int) -> None:
    """Sleep until ``spin_ns`` before ``deadline_ns`` (monotonic ns), then spin."""
    rem = deadline_ns - time.monotonic_ns()
    if rem > spin_ns:
        time.sleep((rem - spin_ns) * 1e-9)
    while time.monotonic_ns() < deadline_ns:
        pass


# ---------------------------------------------------------------- the loop process


@dataclass
class _LoopSpec:
    daq: Any
    controller: Any
    experiment: Any
    limits: Any
    rate_hz: float
    duration: float
    rig: Any
    tip_ratio: float
    rt: dict | None
    spin_us: float | None
    max_catchup: int
    preflight: float
    stuck_check: bool
    names: tuple[str, ...]


PREFLIGHT_WINDOWS = 3


def _refusal(rate: float, T: float, c90: float, l90: float, windows: int) -> str:
    """The one-line reason a dry run refuses ``rate``, with what to try instead."""
    what = (f"the machine cannot hold {rate:g} Hz: the dry run's cycles took {c90 * 1e6:.0f} µs "
            f"and started {l90 * 1e6:.0f} µs late (90th percentiles in the last of {windows} "
            f"dry-run windows; period {T * 1e6:.0f} µs)")
    if c90 > 0.8 * T:
        best = max(math.floor(0.7 / c90 / 100.0) * 100.0, 100.0)
        return f"{what}; try at most about {best:.0f} Hz"
    # the cycles themselves fit: the loop is kept off the CPU by other load
    return (f"{what}; the cycles fit in the period but the loop is kept waiting by other "
            "load on the machine: stop other programs, or give the loop real-time priority "
            "(see docs/realtime.md)")


def _loop_main(spec: _LoopSpec, ring, ctl, conn) -> None:
    """Main of the loop process (see module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def on_term(signum, frame):
        if ctl[C_STOP] == 0:
            ctl[C_STOP] = 4

    signal.signal(signal.SIGTERM, on_term)
    _parent_death_signal()
    ctl[C_PID] = os.getpid()
    try:
        report = realtime_setup(spec.rt, name="fsms-rt-loop")
    except RuntimeError as exc:
        conn.send(("failed", str(exc)))
        return
    conn.send(("rt", report))
    daq = spec.daq
    try:
        daq.open()
    except Exception as exc:  # noqa: BLE001 - the device's own message
        conn.send(("failed", f"{daq.backend}: cannot open the device: {exc}"))
        return
    try:
        _loop_body(spec, daq, ring, ctl, conn, report)
    except BaseException as exc:  # a bug in the loop itself: stop the outputs first
        try:
            daq.zero()
        except Exception:  # noqa: BLE001
            pass
        conn.send(("stopped", {"reason": f"loop error: {type(exc).__name__}: {exc}"}))
    finally:
        try:
            daq.close()
        except Exception:  # noqa: BLE001
            pass


def _parent_death_signal() -> None:
    """Ask Linux to SIGTERM this process when the supervisor dies (orderly stop)."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001
        pass


def _loop_body(spec: _LoopSpec, daq, ring, ctl, conn, report) -> None:
    from .daq import DAQError
    from .estimate import Estimator
    from .safety import Ramp, SafetyMonitor

    rate = spec.rate_hz
    T = 1.0 / rate
    T_ns = 1e9 / rate
    fifo = report["policy"] == "SCHED_FIFO"
    # spin the last 150 µs before a deadline (400 without SCHED_FIFO), at most a quarter
    # (half) period: a loop that never sleeps starves the kernel's work on its CPU
    spin_us = spec.spin_us if spec.spin_us is not None else (
        min(150.0, 0.25e6 * T) if fifo else min(400.0, 0.5e6 * T))
    spin_ns = int(min(spin_us * 1e3, T_ns))
    mono = time.monotonic_ns
    ctrl = spec.controller
    exp = spec.experiment
    lim = spec.limits
    est = Estimator(spec.rig.sensors, rate, spec.tip_ratio,
                    counts_per_rev=getattr(daq, "cpr", 0))
    analog = tuple(c for c in daq.inputs if c in ("pot", "acc", "gauge"))
    safety = SafetyMonitor(lim, rate, analog, stuck=spec.stuck_check)
    delay_n = int(round(getattr(ctrl, "delay", 0.0) * rate))
    delay_line: deque = deque([0.0] * delay_n)

    gc.collect()
    if hasattr(gc, "freeze"):
        gc.freeze()
    gc.disable()

    # ---- dry run (outputs at zero) and idle until the supervisor says go
    epoch = mono()
    daq.start(epoch)
    ctl[C_STATE] = S_PREFLIGHT
    n_pre = max(100, int(spec.preflight * rate))
    # A start-up transient (the logger and monitor processes importing, page faults) can
    # stall the first window; lateness then decays over many cycles and dominates its 90th
    # percentile although the machine holds the rate.  So the dry run takes up to
    # PREFLIGHT_WINDOWS windows, each on a fresh deadline grid, and passes on the first
    # window that holds; it refuses only when every window fails.
    comp, late = [], []
    k = 0
    k_pre = 0        # cycles in the current window
    windows = 0
    deadline = epoch + int(2 * T_ns)
    base = deadline
    k_base = 0       # the cycle the current deadline grid starts at
    go = False
    pre = None
    try:
        ctrl.reset()
        while True:
            wait_until(deadline, spin_ns)
            now = mono()
            last_idle = now
            t = (now - epoch) * 1e-9
            y = daq.read(t)
            e = est.update(y)
            if pre is None:
                ctrl.update(k * T, {**y, **e})
            nxt = base + int(round((k - k_base + 1) * T_ns))
            daq.write(t, {"Va": 0.0}, next_read=(nxt - epoch) * 1e-9)
            end = mono()
            if pre is None:
                comp.append((end - now) * 1e-9)
                late.append((now - deadline) * 1e-9)
                k_pre += 1
            k += 1
            deadline = nxt
            if pre is None and k_pre == n_pre:
                windows += 1
                c90, l90 = float(np.percentile(comp, 90)), float(np.percentile(late, 90))
                window = {"cycles": n_pre, "compute_p90_us": c90 * 1e6,
                          "lateness_p90_us": l90 * 1e6, "spin_us": spin_us,
                          "compute_max_us": max(comp) * 1e6, "windows": windows}
                if c90 <= 0.8 * T and l90 <= 0.5 * T:
                    pre = window
                    conn.send(("preflight", pre))
                elif windows < PREFLIGHT_WINDOWS:
                    comp, late, k_pre = [], [], 0
                    base = deadline = mono() + int(T_ns)  # a fresh grid: no inherited lag
                    k_base = k
                    continue
                else:
                    window["reason"] = _refusal(rate, T, c90, l90, windows)
                    conn.send(("refused", window))
                    daq.zero()
                    return
            if pre is not None and conn.poll():
                msg = conn.recv()
                if msg == "go":
                    go = True
                    break
                conn.send(("stopped", {"reason": "aborted before the run started"}))
                daq.zero()
                return
            if pre is not None and (now - epoch) * 1e-9 > 30.0 + windows * n_pre * T:
                conn.send(("stopped", {"reason": "supervisor never started the run"}))
                daq.zero()
                return
    except DAQError as exc:
        daq.zero()
        conn.send(("failed", f"{daq.backend}: {exc}"))
        return
    except Exception as exc:  # noqa: BLE001 - the controller failed in the dry run
        daq.zero()
        conn.send(("failed", f"controller {type(ctrl).__name__} failed in the dry run: "
                             f"{type(exc).__name__}: {exc}"))
        return
    assert go

    # ---- the run
    ctrl.reset()
    est.reset()
    safety.reset()
    t0_ns = deadline   # the deadline grid (moves when deadlines are skipped)
    start_ns = t0_ns   # the run's start (measured run time counts from here)
    skip_ns = spec.max_catchup * T_ns
    missed_total = 0
    ctl[C_T0_NS] = t0_ns
    if hasattr(daq, "set_run_start"):
        daq.set_run_start((t0_ns - epoch) * 1e-9)
    names = spec.names
    ix = {n: i for i, n in enumerate(names)}
    row = [0.0] * len(names)
    inputs = daq.inputs
    i_in = [ix[c] for c in inputs]
    i_est = [ix[c] for c in est.names]
    i_t, i_tr, i_per, i_late, i_comp, i_ov, i_miss, i_state = (
        ix["t"], ix["t_read"], ix["period"], ix["lateness"], ix["compute"], ix["overrun"],
        ix["missed"], ix["state"])
    i_uc, i_ex, i_va, i_on, i_tap = (ix["u_ctrl"], ix["excitation"], ix["Va"],
                                     ix["controller_on"], ix["tap"])
    state = RUN
    reason = ""
    ramp = None
    u_out = 0.0
    prev = last_idle  # the run continues the dry run's deadline grid
    overrun = False
    duration = spec.duration
    kr = 0
    isfinite = math.isfinite
    ctl[C_STATE] = S_RUNNING
    deadline = t0_ns

    def begin_stop(why: str, tn: float) -> None:
        nonlocal state, reason, ramp
        if state != RUN:
            return
        state = RAMP
        reason = why
        ramp = Ramp({"Va": u_out}, tr, lim.ramp_time)
        ctl[C_STATE] = S_STOPPING
        # t: the sample's time (k T, the log's t column); t_read: measured run time, which
        # runs ahead of k T by the deadlines skipped in long stalls (faults, limits and the
        # ramp act on it)
        conn.send(("event", {"t": tn, "t_read": tr, "kind": "stop", "reason": why}))

    while True:
        wait_until(deadline, spin_ns)
        now = mono()
        t = (now - epoch) * 1e-9
        tn = kr * T
        tr = (now - start_ns) * 1e-9  # measured run time: the stop ramp runs on it
        lateness = (now - deadline) * 1e-9
        missed = 0
        if now - deadline > skip_ns:  # a long stall: skip its deadlines, keep the samples
            missed = int((now - deadline) // T_ns)
            t0_ns += int(round(missed * T_ns))
            missed_total += missed
        try:
            y = daq.read(t)
        except DAQError as exc:
            reason = reason or f"DAQ error: {exc}"
            break
        e = est.update(y, (now - prev) * 1e-9 if prev is not None else None)
        u_ctrl = exc_v = 0.0
        on = False
        tap = 0.0
        if state == RUN:
            code = ctl[C_STOP]
            if code:
                begin_stop(STOP_TEXT.get(int(code), f"stop code {code}"), tn)
            else:
                el = (now - prev) * 1e-9 if prev is not None else None
                why = safety.check(y, e, el) or safety.check_timing(lateness, overrun)
                if why:
                    begin_stop(why, tn)
        if state == RUN:
            exc_v, on, tap = exp.at(kr, tn, e)
            if tap:
                ok = daq.event("tap", t, impulse=tap)
                conn.send(("event", {"t": tn, "t_read": tr, "kind": "tap", "impulse": tap,
                                     "supported": ok}))
            try:
                cmd = ctrl.update(tn, Signals({**y, **e}))  # old names answer too
                u_ctrl = float(cmd.get("Va", 0.0))
            except Exception as exc:  # noqa: BLE001 - any crash of the controller code
                begin_stop(f"controller error: {type(exc).__name__}: {exc}", tn)
                u_ctrl = 0.0
            if state == RUN and not isfinite(u_ctrl):
                begin_stop(f"controller error: non-finite command {u_ctrl}", tn)
                u_ctrl = 0.0
            if delay_n:
                delay_line.append(u_ctrl)
                u_ctrl = delay_line.popleft()
            if state == RUN:
                u, why = safety.clamp((u_ctrl if on else 0.0) + exc_v)
                if why:
                    begin_stop(why, tn)
                else:
                    u_out = u
                if state == RUN and tn >= duration:
                    begin_stop("completed", tn)
        if state == RAMP:
            vals, finished = ramp.at(tr)
            u_out = vals["Va"]
            if finished:
                state = DONE
                u_out = 0.0
        nxt = t0_ns + int(round((kr + 1) * T_ns))
        try:
            daq.write(t, {"Va": u_out}, next_read=(nxt - epoch) * 1e-9)
        except DAQError as exc:
            reason = reason or f"DAQ error: {exc}"
            break
        end = mono()
        overrun = end > nxt
        row[i_t] = tn
        row[i_tr] = tr
        row[i_miss] = float(missed)
        row[i_per] = (now - prev) * 1e-9 if prev is not None else math.nan
        row[i_late] = lateness
        row[i_comp] = (end - now) * 1e-9
        row[i_ov] = 1.0 if overrun else 0.0
        row[i_state] = float(state)
        for c, i in zip(inputs, i_in):
            row[i] = y[c]
        for c, i in zip(est.names, i_est):
            row[i] = e[c]
        row[i_uc] = u_ctrl
        row[i_ex] = exc_v
        row[i_va] = u_out
        row[i_on] = 1.0 if on else 0.0
        row[i_tap] = tap
        ring.push(row)
        ctl[C_HEART] = kr
        ctl[C_LAST_NS] = end  # alive at the end of the cycle (the watchdog's heartbeat)
        if state == DONE:
            break
        prev = now
        kr += 1
        deadline = nxt
    try:
        daq.zero()
        zero_ok = True
    except Exception:  # noqa: BLE001
        zero_ok = False
    ctl[C_STATE] = S_DONE
    out = daq.last_output() if hasattr(daq, "last_output") else {"Va": 0.0 if zero_ok else None}
    conn.send(("stopped", {"reason": reason, "cycles": kr + 1, "outputs": out,
                           "zeroed_by_loop": zero_ok, "missed_periods": missed_total}))


# ---------------------------------------------------------------- the supervisor


@dataclass(frozen=True)
class RunResult:
    """What a run did; ``to_json()`` is what ``fsms rt run --json`` prints."""

    log: Path
    samples: int
    rate_hz: float
    overruns: int
    jitter_p99_us: float
    jitter_max_us: float
    stop_reason: str
    summary: Mapping[str, Any] = field(default_factory=dict)
    outputs_at_stop: Mapping[str, Any] | None = None
    analysis: Mapping[str, Any] = field(default_factory=dict)
    realtime: Mapping[str, Any] = field(default_factory=dict)
    events: tuple = ()

    def to_json(self) -> dict[str, Any]:
        """The run's JSON summary (non-finite numbers become null)."""
        from .log import _json

        return json.loads(_json(self._json_dict()))

    def _json_dict(self) -> dict[str, Any]:
        d = {"samples": self.samples, "rate_hz": self.rate_hz, "overruns": self.overruns,
             "jitter_p99_us": round(self.jitter_p99_us, 3),
             "jitter_max_us": round(self.jitter_max_us, 3), "stop_reason": self.stop_reason,
             "log": str(self.log), "outputs_at_stop": self.outputs_at_stop}
        if self.analysis:
            d["experiment"] = dict(self.analysis)
        return d


def _signal_meta(inputs, units) -> tuple[tuple[str, ...], dict[str, dict]]:
    """The log's columns and their units: the schema lives in :mod:`fsms.realtime.log`."""
    return signal_schema(inputs, units)


class _Interrupt:
    """Ctrl-C/SIGTERM in the supervisor become an orderly stop request."""

    def __init__(self, ctl):
        self.ctl = ctl
        self.old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig, code in ((signal.SIGINT, 1), (signal.SIGTERM, 4)):
                self.old[sig] = signal.signal(sig, self._handler(code))
        return self

    def _handler(self, code):
        def handler(signum, frame):
            if self.ctl[C_STOP] == 0:
                self.ctl[C_STOP] = code
        return handler

    def __exit__(self, *exc):
        for sig, old in self.old.items():
            signal.signal(sig, old)


def _validate_rate(rate_hz: float, duration: float) -> None:
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz)
            and 1.0 <= rate_hz <= MAX_RATE_HZ):
        raise InputError(f"--rate must be 1..{MAX_RATE_HZ:g} Hz (got {rate_hz})")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration)
            and 0 < duration <= 86400):
        raise InputError(f"--duration must be > 0 and at most 86400 s (got {duration})")


def run(*, backend: str = "virtual", rig: Any = "unitau", controller=None,
        rate_hz: float = 1000.0, duration: float = 10.0, log: str | os.PathLike = "run.h5",
        experiment=None, daq_config: Mapping[str, Any] | None = None, faults=(),
        limits=None, realtime: RealtimeSettings | str = "auto", monitor=None,
        seed: int | None = None, preflight: float = 0.3,
        on_event: Callable[[dict], None] | None = None,
        on_progress: Callable[[float, float], None] | None = None,
        on_start: Callable[[dict], None] | None = None,
        extra_config: Mapping[str, Any] | None = None,
        lock_timeout: float = 600.0) -> RunResult:
    """Run the real-time loop for ``duration`` s and log it to ``log`` (HDF5).

    Parameters
    ----------
    backend : 'virtual' | 'nidaqmx'
    rig : preset name, TOML path or :class:`~fsms.params.Params` — the virtual plant, and
        the sensor calibration the estimates use.
    controller : :class:`fsms.control.Controller` with ``dt = 1/rate_hz`` (default: off).
    experiment : :class:`~fsms.realtime.experiments.Experiment` (default: none).
    daq_config : parsed DAQ configuration (tables ``daq``, ``safety``, ``virtual``).
    faults : :class:`~fsms.realtime.daq.virtual.Fault` s to inject (virtual back end).
    limits : :class:`~fsms.realtime.safety.Limits` (default: ``[safety]`` of daq_config).
    monitor : None, or a :class:`~fsms.realtime.monitor.MonitorOptions`.
    on_event, on_progress, on_start : callbacks (events as dicts; run time and duration;
        ``{"loop_pid", "logger_pid", "plant_pid", "monitor_url"}`` once running).
    lock_timeout : s to wait while another real-time run holds the machine (one run at a
        time: a second loop would starve, or be starved by, the first).

    Every check of the input happens before any process starts or output is driven, and
    raises ``ValueError`` (one line).  After that the run always ends with the outputs at
    zero and a log that says why it stopped (``RunResult.stop_reason``).
    """
    from ..control.base import ZeroController
    from ..params import load_params
    from .daq import DAQConfigError, make_daq
    from .estimate import tip_per_strain
    from .experiments import Experiment
    from .laws import check_controller
    from .log import (
        SampleRing,
        _json,
        check_log_path,
        logger_main,
        read_log,
        repair_log,
        timing_summary,
    )
    from .safety import Limits, limits_from_dict

    # ---------------- validation: nothing is started before all of this passed
    _validate_rate(rate_hz, duration)
    rt = realtime if isinstance(realtime, RealtimeSettings) else RealtimeSettings(mode=realtime)
    params = rig if hasattr(rig, "sensors") else load_params(rig)
    daq_config = dict(daq_config or {})
    bad = [k for k in daq_config if k not in ("daq", "safety", "virtual", "controller",
                                              "experiment")]
    if bad:
        raise InputError("DAQ config: " + "; ".join(f"unknown table [{k}]" for k in bad))
    if limits is None:
        limits = limits_from_dict(daq_config.get("safety"))
    elif not isinstance(limits, Limits):
        limits = limits_from_dict(limits)
    controller = controller if controller is not None else ZeroController(1.0 / rate_hz)
    check_controller(controller, rate_hz)
    experiment = experiment if experiment is not None else Experiment()
    experiment.prepare(rate_hz, duration, params)
    log_path = check_log_path(log)
    if preflight <= 0:
        raise InputError(f"preflight must be > 0 s (got {preflight})")
    daq = make_daq(backend, rig=params, config=daq_config, rate_hz=rate_hz, faults=faults,
                   seed=seed)
    mon_opts = monitor
    if mon_opts is not None:
        from .monitor import MonitorOptions, check_monitor

        if mon_opts is True:
            mon_opts = MonitorOptions()
        check_monitor(mon_opts)
    from ..model.compile import build_model

    model = daq._plant.model if getattr(daq, "_plant", None) is not None else build_model(params)
    tip_ratio = tip_per_strain(model) if params.model.formulation != "lumped" else math.nan
    stuck = True
    noise_lsb = getattr(daq, "options", {}).get("adc_noise_lsb") if backend == "virtual" else None
    if noise_lsb is not None and noise_lsb < 0.3 and not any(
            (params.sensors.noise_pot, params.sensors.noise_acc, params.sensors.noise_gauge)):
        stuck = False  # a noiseless virtual ADC repeats values at rest: no stuck detection

    lock = _machine_lock(lock_timeout, on_event)
    zeroed = False
    early = None
    ctx = mp_context()
    procs: dict[str, Any] = {}
    ring = None
    monitor_srv = None
    old_affinity = None
    loop_rt = rt.for_process("loop")
    others = None
    if loop_rt and loop_rt.get("cpu") is not None and hasattr(os, "sched_getaffinity"):
        allowed = os.sched_getaffinity(0)
        others = allowed - {loop_rt["cpu"]} or None
    try:
        if mon_opts is not None:
            from .monitor import MonitorServer

            monitor_srv = MonitorServer(None, mon_opts, rate_hz=rate_hz, duration=duration,
                                        stop=None, info={"rig": params.name,
                                                         "backend": backend,
                                                         "controller": controller.config(),
                                                         "experiment": experiment.name})
    except BaseException:
        _release(lock)
        raise
    try:
        try:
            daq.prepare(rt=rt.for_process("plant")) if backend == "virtual" else daq.prepare()
        except DAQConfigError:
            raise
        names, meta = _signal_meta(daq.inputs, daq.units)
        capacity = int(max(4096, min(rate_hz * 20, 400000)))
        ring = SampleRing(names, capacity)
        ctl = ctx.RawArray("q", 8)
        sup_conn, loop_conn = ctx.Pipe(duplex=True)
        spec = _LoopSpec(daq=daq, controller=controller, experiment=experiment, limits=limits,
                         rate_hz=float(rate_hz), duration=float(duration), rig=params,
                         tip_ratio=tip_ratio, rt=loop_rt, spin_us=rt.spin_us,
                         max_catchup=rt.max_catchup,
                         preflight=preflight, stuck_check=stuck, names=names)
        loop_p = ctx.Process(target=_loop_main, args=(spec, ring, ctl, loop_conn),
                             name="fsms-rt-loop", daemon=True)
        loop_p.start()
        procs["loop"] = loop_p
        loop_conn.close()

        # ---------------- dry run: refuse before any output is driven
        rt_report, pre = {}, None
        limit = time.monotonic() + 60.0 + preflight
        early = _Interrupt(ctl).__enter__()  # Ctrl-C now: abort before anything moves
        while pre is None:
            if ctl[C_STOP]:
                raise KeyboardInterrupt("interrupted before the run started")
            if not sup_conn.poll(0.05):
                if not loop_p.is_alive():
                    raise RuntimeError("the loop process died during start-up (exit code "
                                       f"{loop_p.exitcode})")
                if time.monotonic() > limit:
                    raise RuntimeError("the loop process did not finish its dry run")
                continue
            kind, data = sup_conn.recv()
            if kind == "rt":
                rt_report = data
            elif kind == "preflight":
                pre = data
            elif kind in ("refused", "failed"):
                loop_p.join(5)
                msg = data["reason"] if kind == "refused" else data
                raise InputError(msg)
            elif kind == "stopped":
                raise RuntimeError(data.get("reason", "loop stopped"))

        if ctl[C_STOP]:
            raise KeyboardInterrupt("interrupted before the run started")

        # ---------------- the log, then go
        config = {
            "fsms_version": _version(), "backend": backend, "rate_hz": float(rate_hz),
            "duration_s": float(duration), "rig": _rig_dict(params),
            "daq": daq.config(), "daq_config": daq_config,
            "controller": controller.config(), "experiment": experiment.config(),
            "safety": limits.to_dict(), "stuck_detection": stuck,
            "realtime": {"settings": rt.__dict__, "loop": rt_report,
                         "plant": getattr(daq, "rt_report", None)},
            "preflight": pre, "tip_per_strain": tip_ratio, "signals": meta,
            "host": {"cpus": os.cpu_count(), "platform": sys.platform},
            **(dict(extra_config) if extra_config else {}),
        }
        log_sup, log_child = ctx.Pipe(duplex=True)
        logger_p = ctx.Process(target=logger_main, name="fsms-rt-log", daemon=True,
                               args=(str(log_path), ring, meta, float(rate_hz), config,
                                     log_child, 0.05, os.getpid(), others))
        logger_p.start()
        procs["logger"] = logger_p
        log_child.close()
        if others is not None:  # keep the supervisor (and its monitor) off the loop's CPU
            old_affinity = os.sched_getaffinity(0)
            try:
                os.sched_setaffinity(0, others)
            except OSError:
                old_affinity = None
        if monitor_srv is not None:
            monitor_srv.attach(ring, stop=lambda: _request_stop(ctl, 2))
            monitor_srv.start()
        sup_conn.send("go")
        if on_start is not None:
            plant = getattr(daq, "_proc", None)
            on_start({"loop_pid": loop_p.pid, "logger_pid": logger_p.pid,
                      "plant_pid": plant.pid if plant is not None else None,
                      "monitor_url": monitor_srv.url if monitor_srv else None})

        # ---------------- supervise
        events: list[dict] = []
        stopped = None
        watchdog_at = None
        last_progress = 0.0
        with _Interrupt(ctl):
            while True:
                if sup_conn.poll(0.01):
                    try:
                        kind, data = sup_conn.recv()
                    except (EOFError, OSError):
                        kind, data = "eof", None
                    if kind == "event":
                        events.append(data)
                        _send(log_sup, ("event", data))
                        if monitor_srv:
                            monitor_srv.event(data)
                        if on_event:
                            on_event(data)
                    elif kind == "stopped":
                        stopped = data
                    elif kind == "eof":
                        pass
                if stopped is not None or not loop_p.is_alive():
                    break
                now_ns = time.monotonic_ns()
                last = ctl[C_LAST_NS]
                if ctl[C_STATE] in (S_RUNNING, S_STOPPING) and last and \
                        now_ns - last > limits.watchdog * 1e9:
                    if watchdog_at is None:
                        watchdog_at = time.monotonic()
                        stall = (now_ns - last) * 1e-9
                        ev = {"t": None, "kind": "watchdog", "stalled_s": stall}
                        events.append(ev)
                        _send(log_sup, ("event", ev))
                        if ctl[C_STOP] == 0:
                            ctl[C_STOP] = 3
                    elif time.monotonic() - watchdog_at > limits.ramp_time + 1.0:
                        loop_p.kill()  # it does not answer: kill it, zero the outputs below
                        stopped = {"reason": f"watchdog: loop stalled for more than "
                                             f"{limits.watchdog:g} s and was killed"}
                        break
                elif watchdog_at is not None and last and now_ns - last < limits.watchdog * 1e9:
                    watchdog_at = None
                if not logger_p.is_alive() and ctl[C_STOP] == 0:
                    ctl[C_STOP] = 5
                if monitor_srv and monitor_srv.stop_requested and ctl[C_STOP] == 0:
                    ctl[C_STOP] = 2
                if on_progress and time.monotonic() - last_progress > 0.25:
                    last_progress = time.monotonic()
                    on_progress(ctl[C_HEART] / rate_hz, duration)
            loop_p.join(5.0)
            if loop_p.is_alive():
                loop_p.kill()
                loop_p.join(2.0)
            if stopped is None:
                code = loop_p.exitcode
                why = (f"loop process killed by signal {signal.Signals(-code).name}"
                       if code is not None and code < 0 else
                       f"loop process exited (code {code}) without stopping")
                stopped = {"reason": why}
            while sup_conn.poll(0):  # late events
                try:
                    kind, data = sup_conn.recv()
                except (EOFError, OSError):
                    break
                if kind == "event":
                    events.append(data)
                    _send(log_sup, ("event", data))
            reason = stopped.get("reason") or "stopped"
            # outputs to zero whatever happened in the loop process
            final = daq.emergency_zero()
            zeroed = True
            if final is None:
                final = stopped.get("outputs")
            extra = {"stop_reason": reason, "outputs_at_stop": final,
                     "zeroed_by_loop": stopped.get("zeroed_by_loop", False),
                     "plant": daq.status() if hasattr(daq, "status") else None}
            summary = {}
            if logger_p.is_alive() and _send(log_sup, ("finish", reason, extra)):
                try:
                    if log_sup.poll(60.0):
                        kind, data = log_sup.recv()
                        summary = data if kind == "done" else {"logger_error": data}
                except (EOFError, OSError):
                    pass
                logger_p.join(10.0)
            if not summary:  # the logger died: cut the file to its flushed samples
                logger_p.join(5.0)
                try:
                    repair_log(log_path, reason)
                    data = read_log(log_path)
                    summary = timing_summary(data["period"], data["compute"],
                                             data["lateness"], data["overrun"], rate_hz,
                                             data.samples.get("missed"))
                    summary.update(samples=int(data.t.size), **extra)
                except (OSError, ValueError, KeyError):
                    summary = dict(extra)
        analysis = {}
        try:
            data = read_log(log_path)
            analysis = experiment.analyse(data) if data.t.size else {}
            if analysis:
                import h5py

                with h5py.File(log_path, "r+") as fh:
                    fh.attrs["analysis"] = _json(analysis)
        except Exception as exc:  # noqa: BLE001 - the run itself is over and logged
            analysis = {"error": f"{type(exc).__name__}: {exc}"}
        if monitor_srv:
            monitor_srv.finish(reason)
        return RunResult(log=log_path, samples=int(summary.get("samples", 0)),
                         rate_hz=float(rate_hz),
                         overruns=int(summary.get("deadlines_missed",
                                                  summary.get("overruns", 0))),
                         jitter_p99_us=float(summary.get("jitter_p99_us", 0.0)),
                         jitter_max_us=float(summary.get("jitter_max_us", 0.0)),
                         stop_reason=reason, summary=summary, outputs_at_stop=final,
                         analysis=analysis, realtime={"loop": rt_report}, events=tuple(events))
    finally:
        if early is not None:  # the caller's signal handlers back
            early.__exit__()
        for p in procs.values():
            if p.is_alive():
                p.kill()
                p.join(2.0)
        if procs and not zeroed:  # the supervisor itself failed: outputs to zero anyway
            try:
                daq.emergency_zero()
            except Exception:  # noqa: BLE001
                pass
        try:
            daq.shutdown()
        except Exception:  # noqa: BLE001
            pass
        if monitor_srv is not None:
            monitor_srv.close()
        if ring is not None:
            ring.close()
        if old_affinity is not None:
            try:
                os.sched_setaffinity(0, old_affinity)
            except OSError:
                pass
        _release(lock)


def _machine_lock(timeout: float, on_event=None):
    """One real-time run per machine: an exclusive ``flock`` on a file in the temp dir
    (two SCHED_FIFO loops pinned to the same CPU would starve each other).  Waits up to
    ``timeout`` s for another run to finish."""
    import tempfile

    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    path = os.path.join(tempfile.gettempdir(), "fsms-realtime.lock")
    try:
        fh = open(path, "a+")
    except OSError:
        try:  # another user's lock file: flock works on a read-only descriptor too
            fh = open(path)
        except OSError:
            return None
    t_end = time.monotonic() + timeout
    told = False
    while True:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() > t_end:
                fh.seek(0)
                holder = fh.read().strip() or "?"
                fh.close()
                raise InputError(f"another real-time run (pid {holder}) holds this machine "
                                 f"({path}); waited {timeout:g} s") from None
            if not told and on_event is not None:
                on_event({"t": None, "kind": "waiting",
                          "reason": "another real-time run is active; waiting for it"})
                told = True
            time.sleep(0.1)
    try:
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
    except OSError:
        pass
    return fh


def _release(lock) -> None:
    if lock is None:
        return
    try:
        import fcntl

        fcntl.flock(lock, fcntl.LOCK_UN)
    except (ImportError, OSError):
        pass
    lock.close()


def _send(conn, msg) -> bool:
    """Send to a helper process that may have died; False if it has."""
    try:
        conn.send(msg)
        return True
    except (OSError, EOFError):
        return False


def _request_stop(ctl, code: int) -> None:
    if ctl[C_STOP] == 0:
        ctl[C_STOP] = code


def _version() -> str:
    from .. import __version__

    return __version__


def _rig_dict(params) -> dict:
    from ..params import to_dict

    return to_dict(params)

