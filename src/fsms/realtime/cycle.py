"""The fixed-rate cycle: the main of the loop process (``fsms-rt-loop``).

Per cycle: read -> condition (estimates) -> safety -> controller/experiment -> write ->
ring.  Timing.  Cycle k is due at ``t0 + k T`` on ``CLOCK_MONOTONIC``.  The loop sleeps
until ``spin`` µs before the deadline and spins for the rest (hybrid sleep/spin).  A cycle
that starts more than ``max_catchup`` periods late (default 1: the machine took the CPU
for longer than a period) skips the deadlines it missed and the grid moves on, instead of
running the missed cycles back to back to catch up: catching up would read the same
instant several times, feed the controller samples a period apart that are not, and turn
one stall of L into about L / (T - compute) overruns instead of L / T.  Sample k keeps the
nominal time ``t = k T``; ``t_read`` (measured) runs ahead of it by the skipped deadlines
(the ``missed`` column).  Per cycle it records the period (start-to-start), lateness
(start - deadline), computation time (start to the end of the write) and the CPU time the
process used in it (``compute_cpu``: compute minus this is time the CPU was taken from the
loop, by the hypervisor or an interrupt, the evidence of a stall), and whether it overran
(finished after the next deadline).

Before any output is driven the loop runs a dry run (``preflight`` s, outputs held at
zero) at the requested rate; when the machine cannot hold the rate (cycle time above 80 %
of the period or starts later than half a period, at the 90th percentile) the run is
refused with one line — a rate that passes but then overruns is run and the overruns are
reported (and trip the loop after ``safety.max_overruns`` in a row).

The supervisor (:mod:`fsms.realtime.supervisor`) talks to the loop through ``ctl`` (a
shared int64 array, slots ``C_*``), a pipe (messages ``rt``, ``preflight``, ``refused``,
``failed``, ``event``, ``stopped``; ``go`` the other way) and the sample ring, whose row is
:func:`signal_meta`'s.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import names as sn
from ..errors import DAQError
from ..names import Signals
from .conditioning import Estimator
from .experiments import MACRO_COLUMNS
from .log import signal_schema
from .rtos import parent_death_signal, realtime_setup, wait_until
from .safety import Ramp, SafetyMonitor

__all__ = ["C_HEART", "C_LAST_NS", "C_PID", "C_STATE", "C_STOP", "C_T0_NS", "C_URGENT",
           "Cycle",
           "LoopSpec", "PREFLIGHT_WINDOWS", "STOP_TEXT", "S_DONE", "S_INIT", "S_PREFLIGHT",
           "S_RUNNING", "S_STOPPING", "loop_main", "macro_stop_ramp", "refusal", "signal_meta"]

#: the stop codes written to ``ctl[C_STOP]`` and the stop reason each one logs
STOP_TEXT = {1: "interrupted (Ctrl-C)", 2: "stop button (monitor)",
             3: "watchdog: loop heartbeat stalled", 4: "terminated (SIGTERM)",
             5: "logger process failed", 6: "stop requested",
             7: "supervisor process died"}
# ctl (shared int64) slots; C_URGENT: a stop code that zeroes the outputs at once (a
# second Ctrl-C, a SIGTERM while stopping, the supervisor's death), no ramp
C_STOP, C_HEART, C_LAST_NS, C_STATE, C_T0_NS, C_PID, C_URGENT = 0, 1, 2, 3, 4, 5, 6
# the loop process's phase (ctl[C_STATE])
S_INIT, S_PREFLIGHT, S_RUNNING, S_STOPPING, S_DONE = 0, 1, 2, 3, 4
# the run's output state (the log's "state" column)
RUN, RAMP, DONE = 0, 1, 2
PREFLIGHT_WINDOWS = 3


@dataclass
class LoopSpec:
    """Everything the loop process needs, built by the supervisor before it starts."""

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


def signal_meta(inputs, units, *, macro: bool = False
                ) -> tuple[tuple[str, ...], dict[str, dict]]:
    """The ring's (and the log's) row: signal names in order, and each one's unit and
    description; the schema lives in :mod:`fsms.realtime.log`.  With ``macro`` (an
    experiment that moves the macro axis) the macro command's columns
    (:data:`~fsms.realtime.experiments.MACRO_COLUMNS`) follow."""
    names, meta = signal_schema(inputs, units)
    if not macro:
        return names, meta
    extra = {n: {"unit": sn.unit(n), "description": "commanded " + sn.describe(n)}
             for n in MACRO_COLUMNS}
    return names + MACRO_COLUMNS, {**meta, **extra}


def refusal(rate: float, T: float, c90: float, l90: float, windows: int) -> str:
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


def loop_main(spec: LoopSpec, ring, ctl, conn) -> None:
    """Main of the loop process: real-time set-up, open the DAQ, dry run, run, close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    parent = os.getppid()

    def on_term(signum, frame):
        if os.getppid() != parent:  # the supervisor died: nobody watches a ramp, zero now
            if ctl[C_STOP] == 0:
                ctl[C_STOP] = 7
            ctl[C_URGENT] = 7
        elif ctl[C_STOP] == 0:
            ctl[C_STOP] = 4
        else:  # SIGTERM while stopping: zero at once
            ctl[C_URGENT] = 4

    signal.signal(signal.SIGTERM, on_term)
    parent_death_signal(signal.SIGTERM)  # the supervisor died: see on_term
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
        cycle = Cycle(spec, ring, ctl, conn, fifo=report["policy"] == "SCHED_FIFO")
        if cycle.dry_run():
            cycle.run()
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


def macro_stop_ramp(tau: float, angle: float, rate: float, ramp_time: float
                    ) -> tuple[float, float, float]:
    """The macro axis ``tau`` s into a stop: from ``rate`` (rad/s) at ``angle`` (rad) to
    rest at constant deceleration over ``ramp_time`` s, the same time the outputs take to
    ramp to zero (0: at once); (angle, rate, acceleration)."""
    if ramp_time <= 0 or rate == 0.0:
        return angle, 0.0, 0.0
    if tau >= ramp_time:
        return angle + 0.5 * rate * ramp_time, 0.0, 0.0
    acc = -rate / ramp_time
    return angle + rate * tau + 0.5 * acc * tau * tau, rate + acc * tau, acc


class Cycle:
    """The loop's state across cycles: timing grid, estimator, safety, stop ramp.

    :meth:`dry_run` (outputs at zero until the supervisor says ``go``), then :meth:`run`.
    The stop state (``state`` RUN -> RAMP -> DONE, ``reason``, ``ramp``) is changed only
    by :meth:`begin_stop` and the ramp's end.
    """

    def __init__(self, spec: LoopSpec, ring, ctl, conn, *, fifo: bool):
        self.spec, self.ring, self.ctl, self.conn = spec, ring, ctl, conn
        self.daq = daq = spec.daq
        rate = self.rate = spec.rate_hz
        self.T = 1.0 / rate
        self.T_ns = 1e9 / rate
        # spin the last 150 µs before a deadline (400 without SCHED_FIFO), at most a quarter
        # (half) period: a loop that never sleeps starves the kernel's work on its CPU
        # (a tenth of the period when the virtual plant shares the loop's CPU: it can only
        # integrate while the loop does not run)
        shared = getattr(daq, "shares_loop_cpu", False)
        self.spin_us = spec.spin_us if spec.spin_us is not None else (
            min(150.0, (0.1e6 if shared else 0.25e6) * self.T) if fifo
            else min(400.0, 0.5e6 * self.T))
        self.spin_ns = int(min(self.spin_us * 1e3, self.T_ns))
        self.est = Estimator(spec.rig.sensors, rate, spec.tip_ratio,
                             counts_per_rev=getattr(daq, "cpr", 0))
        # inputs the experiment says are meaningless in it (the accelerometer in a macro
        # slew: it rides on the base and its chain saturates) are logged, not checked
        skip = getattr(spec.experiment, "unchecked_inputs", ())
        analog = tuple(c for c in daq.inputs if c in ("pot", "acc", "gauge") and c not in skip)
        self.safety = SafetyMonitor(spec.limits, rate, analog, stuck=spec.stuck_check)
        # the controller's declared dead time, as a line of samples
        self.delay_n = int(round(getattr(spec.controller, "delay", 0.0) * rate))
        self.delay_line: deque = deque([0.0] * self.delay_n)
        # set by dry_run, read by run: the deadline grid and the cycle count carry over
        self.epoch = 0
        self.deadline = 0
        self.last_idle = None
        # the stop state
        self.state = RUN
        self.reason = ""
        self.ramp = None

    # ------------------------------------------------------------ dry run
    def dry_run(self) -> bool:
        """Cycles at the run's rate with the outputs at zero until the supervisor says
        ``go`` (True) or the run is refused / aborted (False, outputs zeroed, supervisor
        told)."""
        spec, daq, ctl, conn = self.spec, self.daq, self.ctl, self.conn
        rate, T, T_ns, spin_ns = self.rate, self.T, self.T_ns, self.spin_ns
        ctrl, est = spec.controller, self.est
        mono = time.monotonic_ns

        gc.collect()
        if hasattr(gc, "freeze"):
            gc.freeze()
        gc.disable()

        epoch = self.epoch = mono()
        daq.start(epoch)
        ctl[C_STATE] = S_PREFLIGHT
        n_pre = max(100, int(spec.preflight * rate))
        # A start-up transient (the logger and monitor processes importing, page faults) can
        # stall the first window; lateness then decays over many cycles and dominates its
        # 90th percentile although the machine holds the rate.  So the dry run takes up to
        # PREFLIGHT_WINDOWS windows, each on a fresh deadline grid, and passes on the first
        # window that holds; it refuses only when every window fails.
        comp, late = [], []
        k = 0
        k_pre = 0        # cycles in the current window
        windows = 0
        deadline = epoch + int(2 * T_ns)
        base = deadline
        k_base = 0       # the cycle the current deadline grid starts at
        pre = None
        try:
            ctrl.reset()
            while True:
                wait_until(deadline, spin_ns)
                now = mono()
                self.last_idle = now
                t = (now - epoch) * 1e-9
                y = daq.read(t)
                e = est.update(y)
                if pre is None:
                    # each window runs the controller from t = 0, as the run will
                    ctrl.update((k - k_base) * T, Signals({**y, **e}))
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
                              "lateness_p90_us": l90 * 1e6, "spin_us": self.spin_us,
                              "compute_max_us": max(comp) * 1e6, "windows": windows}
                    if c90 <= 0.8 * T and l90 <= 0.5 * T:
                        pre = window
                        conn.send(("preflight", pre))
                    elif windows < PREFLIGHT_WINDOWS:
                        comp, late, k_pre = [], [], 0
                        base = deadline = mono() + int(T_ns)  # a fresh grid: no inherited lag
                        k_base = k
                        ctrl.reset()
                        continue
                    else:
                        window["reason"] = refusal(rate, T, c90, l90, windows)
                        conn.send(("refused", window))
                        daq.zero()
                        return False
                if pre is not None and conn.poll():
                    msg = conn.recv()
                    if msg == "go":
                        self.deadline = deadline
                        return True
                    conn.send(("stopped", {"reason": "aborted before the run started"}))
                    daq.zero()
                    return False
                if pre is not None and (now - epoch) * 1e-9 > 30.0 + windows * n_pre * T:
                    conn.send(("stopped", {"reason": "supervisor never started the run"}))
                    daq.zero()
                    return False
        except DAQError as exc:
            daq.zero()
            conn.send(("failed", f"{daq.backend}: {exc}"))
            return False
        except Exception as exc:  # noqa: BLE001 - the controller failed in the dry run
            daq.zero()
            conn.send(("failed", f"controller {type(ctrl).__name__} failed in the dry run: "
                                 f"{type(exc).__name__}: {exc}"))
            return False

    # ------------------------------------------------------------ stop state
    def begin_stop(self, why: str, tn: float, tr: float, u_out: float) -> None:
        """Start the stop ramp from the output ``u_out`` (no-op once stopping)."""
        if self.state != RUN:
            return
        self.state = RAMP
        self.reason = why
        self.ramp = Ramp({"Va": u_out}, tr, self.spec.limits.ramp_time)
        self.ctl[C_STATE] = S_STOPPING
        # t: the sample's time (k T, the log's t column); t_read: measured run time, which
        # runs ahead of k T by the deadlines skipped in long stalls (faults, limits and the
        # ramp act on it)
        self.tell(("event", {"t": tn, "t_read": tr, "kind": "stop", "reason": why}))

    def tell(self, msg) -> None:
        """A message to the supervisor, which may have died (then the log has the rows)."""
        try:
            self.conn.send(msg)
        except (OSError, EOFError):
            pass

    # ------------------------------------------------------------ the run
    def run(self) -> None:
        """The run, from the dry run's deadline grid until the outputs are at zero."""
        spec, daq, ctl, ring = self.spec, self.daq, self.ctl, self.ring
        T, T_ns, spin_ns, epoch = self.T, self.T_ns, self.spin_ns, self.epoch
        ctrl, exp, est, safety = spec.controller, spec.experiment, self.est, self.safety
        begin_stop = self.begin_stop
        mono = time.monotonic_ns
        cpu_ns = time.thread_time_ns
        delay_n, delay_line = self.delay_n, self.delay_line

        ctrl.reset()
        est.reset()
        safety.reset()
        t0_ns = self.deadline  # the deadline grid (moves when deadlines are skipped)
        start_ns = t0_ns       # the run's start (measured run time counts from here)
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
        i_t, i_tr, i_per, i_late, i_comp, i_cpu, i_ov, i_miss, i_state = (
            ix["t"], ix["t_read"], ix["period"], ix["lateness"], ix["compute"],
            ix["compute_cpu"], ix["overrun"], ix["missed"], ix["state"])
        i_uc, i_ex, i_va, i_on, i_tap = (ix["u_ctrl"], ix["excitation"], ix["Va"],
                                         ix["controller_on"], ix["tap"])
        u_out = 0.0
        # the macro axis (an experiment that moves it): its command, and once stopping the
        # (t_read, angle, rate) the stop ramp decelerates from
        macro = MACRO_COLUMNS[0] in ix
        i_mac = [ix[n] for n in MACRO_COLUMNS] if macro else []
        mac = (0.0, 0.0, 0.0)
        mac_stop = None
        ramp_time = spec.limits.ramp_time
        prev = self.last_idle  # the run continues the dry run's deadline grid
        overrun = False
        duration = spec.duration
        kr = 0
        isfinite = math.isfinite
        ctl[C_STATE] = S_RUNNING
        deadline = t0_ns

        while True:
            wait_until(deadline, spin_ns)
            now = mono()
            cpu0 = cpu_ns()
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
                self.reason = self.reason or f"DAQ error: {exc}"
                break
            e = est.update(y, (now - prev) * 1e-9 if prev is not None else None)
            u_ctrl = exc_v = 0.0
            on = False
            tap = 0.0
            if self.state == RUN:
                code = ctl[C_STOP]
                if code:
                    begin_stop(STOP_TEXT.get(int(code), f"stop code {code}"), tn, tr, u_out)
                else:
                    el = (now - prev) * 1e-9 if prev is not None else None
                    why = safety.check(y, e, el) or safety.check_timing(lateness, overrun)
                    if why:
                        begin_stop(why, tn, tr, u_out)
            if self.state == RUN:
                exc_v, on, tap = exp.at(kr, tn, e)
                if tap:
                    ok = daq.event("tap", t, impulse=tap)
                    self.tell(("event", {"t": tn, "t_read": tr, "kind": "tap",
                                         "impulse": tap, "supported": ok}))
                try:
                    cmd = ctrl.update(tn, Signals({**y, **e}))  # old names answer too
                    u_ctrl = float(cmd.get("Va", 0.0))
                except Exception as exc:  # noqa: BLE001 - any crash of the controller code
                    begin_stop(f"controller error: {type(exc).__name__}: {exc}", tn, tr, u_out)
                    u_ctrl = 0.0
                if self.state == RUN and not isfinite(u_ctrl):
                    begin_stop(f"controller error: non-finite command {u_ctrl}", tn, tr, u_out)
                    u_ctrl = 0.0
                if delay_n:
                    delay_line.append(u_ctrl)
                    u_ctrl = delay_line.popleft()
                if self.state == RUN:
                    u, why = safety.clamp((u_ctrl if on else 0.0) + exc_v)
                    if why:
                        begin_stop(why, tn, tr, u_out)
                    else:
                        u_out = u
                    if self.state == RUN and tn >= duration:
                        begin_stop("completed", tn, tr, u_out)
            if self.state == RAMP and ctl[C_URGENT]:  # escalated: zero now, no ramp
                urgent = int(ctl[C_URGENT])
                self.state = DONE
                self.tell(("event", {"t": tn, "t_read": tr, "kind": "stop",
                                     "reason": f"escalated ({STOP_TEXT.get(urgent, urgent)}): "
                                               "outputs zeroed at once",
                                     "outputs_before": {"Va": u_out}, "mono_ns": now}))
                u_out = 0.0
            if self.state == RAMP:
                vals, finished = self.ramp.at(tr)
                u_out = vals["Va"]
                if finished:
                    self.state = DONE
                    u_out = 0.0
            values = {"Va": u_out}
            if macro:
                if self.state == RUN:
                    mac = exp.macro_at(tr)
                else:
                    if mac_stop is None:
                        mac_stop = (tr, mac[0], mac[1])
                    mac = macro_stop_ramp(tr - mac_stop[0], mac_stop[1], mac_stop[2],
                                          ramp_time)
                values.update(zip(MACRO_COLUMNS, mac))
            nxt = t0_ns + int(round((kr + 1) * T_ns))
            try:
                daq.write(t, values, next_read=(nxt - epoch) * 1e-9)
            except DAQError as exc:
                self.reason = self.reason or f"DAQ error: {exc}"
                break
            row[i_cpu] = (cpu_ns() - cpu0) * 1e-9  # read inside [now, end]: never > compute
            end = mono()
            overrun = end > nxt
            row[i_t] = tn
            row[i_tr] = tr
            row[i_miss] = float(missed)
            row[i_per] = (now - prev) * 1e-9 if prev is not None else math.nan
            row[i_late] = lateness
            row[i_comp] = (end - now) * 1e-9
            row[i_ov] = 1.0 if overrun else 0.0
            row[i_state] = float(self.state)
            for c, i in zip(inputs, i_in):
                row[i] = y[c]
            for c, i in zip(est.names, i_est):
                row[i] = e[c]
            row[i_uc] = u_ctrl
            row[i_ex] = exc_v
            row[i_va] = u_out
            row[i_on] = 1.0 if on else 0.0
            row[i_tap] = tap
            for i, v in zip(i_mac, mac):
                row[i] = v
            ring.push(row)
            ctl[C_HEART] = kr
            ctl[C_LAST_NS] = end  # alive at the end of the cycle (the watchdog's heartbeat)
            if self.state == DONE:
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
        out = daq.last_output() if hasattr(daq, "last_output") else {
            "Va": 0.0 if zero_ok else None}
        self.tell(("stopped", {"reason": self.reason, "cycles": kr + 1, "outputs": out,
                               "zeroed_by_loop": zero_ok, "missed_periods": missed_total}))
