"""The supervisor: the process that starts, watches and stops a real-time run.

Processes of one run (``ps -o pid,comm`` names)::

    supervisor (the caller of run(), e.g. `fsms rt run`): validation, Ctrl-C, watchdog,
    |                                    live monitor, final zeroing of the outputs
    +-- fsms-rt-loop   read -> estimate -> safety -> controller/experiment -> write -> ring
    |                  (:mod:`fsms.realtime.cycle`)
    +-- fsms-rt-log    ring -> HDF5, flushed every 50 ms (:mod:`fsms.realtime.log`)
    +-- fsms-rt-plant  the virtual rig (virtual back end only)

Every check of the input happens before any process starts or output is driven.  Then the
loop's dry run must hold the rate; the supervisor starts the logger and says ``go``, and
from then on watches the loop's heartbeat (``safety.watchdog``: a stop request, then a
kill after the stop ramp's time), turns Ctrl-C/SIGTERM, the monitor's stop button and a
dead logger into stop requests, and after the loop process ended however it ended drives
the outputs to zero itself and closes (or repairs) the log.

Real-time settings (:class:`~fsms.realtime.rtos.RealtimeSettings`, mode ``auto``):
``SCHED_FIFO`` priority 80 for the loop and 70 for the virtual plant, the loop pinned to the
last CPU and the plant to the first, ``mlockall``, 1 ns timer slack, garbage collector
frozen and disabled; the supervisor and the logger keep off the loop's CPU.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._jsonable import dumps as json_dumps
from .._version import __version__
from ..control.base import ZeroController
from ..errors import DAQConfigError, InputError
from ..model.compile import build_model
from ..params import load_params
from ..params import to_dict as params_to_dict
from .conditioning import tip_per_strain
from .cycle import (
    C_HEART,
    C_LAST_NS,
    C_STATE,
    C_STOP,
    C_URGENT,
    S_RUNNING,
    S_STOPPING,
    LoopSpec,
    loop_main,
    signal_meta,
)
from .daq import make_daq
from .experiments import Experiment
from .laws import check_controller
from .log import (
    SampleRing,
    check_log_path,
    logger_main,
    read_log,
    repair_log,
    timing_summary,
)
from .monitor import MonitorOptions, MonitorServer, check_monitor
from .rtos import RealtimeSettings, machine_lock, mp_context, release_lock
from .safety import Limits, limits_from_dict

__all__ = ["MAX_RATE_HZ", "RunResult", "achievable_rate", "run", "validate_rate"]

MAX_RATE_HZ = 20000.0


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
    #: the dry run's timing: cycle time (read + compute + write) and the rate it allows
    dry_run: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The run's JSON summary (non-finite numbers become null)."""
        return json.loads(json_dumps(self._json_dict()))

    def _json_dict(self) -> dict[str, Any]:
        d = {"samples": self.samples, "rate_hz": self.rate_hz, "overruns": self.overruns,
             "jitter_p99_us": round(self.jitter_p99_us, 3),
             "jitter_max_us": round(self.jitter_max_us, 3), "stop_reason": self.stop_reason,
             "log": str(self.log), "outputs_at_stop": self.outputs_at_stop}
        if self.dry_run:
            d["dry_run"] = dict(self.dry_run)
        if self.analysis:
            d["experiment"] = dict(self.analysis)
        return d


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
            else:  # a second Ctrl-C, or SIGTERM, while stopping: outputs to zero at once
                self.ctl[C_URGENT] = code
        return handler

    def __exit__(self, *exc):
        for sig, old in self.old.items():
            signal.signal(sig, old)


def validate_rate(rate_hz: float, duration: float) -> None:
    """The run's rate (Hz) and duration (s), checked: one-line :class:`InputError`."""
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
    backend : 'virtual' | 'nidaqmx' | 'labjack' | 'mcc' | 'firmata' | 'serial'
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
    # ---------------- validation: nothing is started before all of this passed
    validate_rate(rate_hz, duration)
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
    controller = experiment.micro_controller(controller)  # e.g. a move's compensation
    check_controller(controller, rate_hz)
    log_path = check_log_path(log)
    if preflight <= 0:
        raise InputError(f"preflight must be > 0 s (got {preflight})")
    daq = make_daq(backend, rig=params, config=daq_config, rate_hz=rate_hz, faults=faults,
                   seed=seed)
    experiment.check_daq(daq)  # e.g. a move on a back end without a macro-axis output
    if experiment.moves_macro and hasattr(daq, "enable_macro"):
        daq.enable_macro()  # the virtual rig's plant takes the macro command as base motion
    if experiment.initial_joints is not None and hasattr(daq, "set_initial_joints"):
        daq.set_initial_joints(experiment.initial_joints)  # the virtual rig starts there
    mon_opts = monitor
    if mon_opts is not None:
        if mon_opts is True:
            mon_opts = MonitorOptions()
        check_monitor(mon_opts)
    model = daq.model if daq.model is not None else build_model(params)
    tip_ratio = tip_per_strain(model) if params.model.formulation != "lumped" else math.nan
    stuck = True
    noise_lsb = getattr(daq, "options", {}).get("adc_noise_lsb") if backend == "virtual" else None
    if noise_lsb is not None and noise_lsb < 0.3 and not any(
            (params.sensors.noise_pot, params.sensors.noise_acc, params.sensors.noise_gauge)):
        stuck = False  # a noiseless virtual ADC repeats values at rest: no stuck detection

    lock = machine_lock(lock_timeout, on_event)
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
            monitor_srv = MonitorServer(None, mon_opts, rate_hz=rate_hz, duration=duration,
                                        stop=None, info={"rig": params.name,
                                                         "backend": backend,
                                                         "controller": controller.config(),
                                                         "experiment": experiment.name})
    except BaseException:
        release_lock(lock)
        raise
    try:
        try:
            if backend == "virtual":
                daq.prepare(rt=rt.for_process("plant"),
                            loop_cpu=loop_rt.get("cpu") if loop_rt else None)
            else:
                daq.prepare()
        except DAQConfigError:
            raise
        names, meta = signal_meta(daq.inputs, daq.units, macro=experiment.moves_macro)
        capacity = int(max(4096, min(rate_hz * 20, 400000)))
        ring = SampleRing(names, capacity)
        ctl = ctx.RawArray("q", 8)
        sup_conn, loop_conn = ctx.Pipe(duplex=True)
        spec = LoopSpec(daq=daq, controller=controller, experiment=experiment, limits=limits,
                        rate_hz=float(rate_hz), duration=float(duration), rig=params,
                        tip_ratio=tip_ratio, rt=loop_rt, spin_us=rt.spin_us,
                        max_catchup=rt.max_catchup,
                        preflight=preflight, stuck_check=stuck, names=names)
        loop_p = ctx.Process(target=loop_main, args=(spec, ring, ctl, loop_conn),
                             name="fsms-rt-loop", daemon=True)
        loop_p.start()
        procs["loop"] = loop_p
        loop_conn.close()

        # ---------------- dry run: refuse before any output is driven
        early = _Interrupt(ctl).__enter__()  # Ctrl-C now: abort before anything moves
        rt_report, pre = _await_dry_run(ctl, sup_conn, loop_p,
                                        time.monotonic() + 60.0 + preflight)

        if ctl[C_STOP]:
            raise KeyboardInterrupt("interrupted before the run started")
        pre = {**pre, "achievable_rate_hz": achievable_rate(pre)}

        # ---------------- the log, then go
        config = {
            "fsms_version": __version__, "backend": backend, "rate_hz": float(rate_hz),
            "duration_s": float(duration), "rig": params_to_dict(params),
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
            on_start({"loop_pid": loop_p.pid, "logger_pid": logger_p.pid,
                      "plant_pid": daq.helper_pid,
                      "monitor_url": monitor_srv.url if monitor_srv else None})

        # ---------------- supervise
        with _Interrupt(ctl):
            stopped, events = _watch(ctl, sup_conn, log_sup, loop_p, logger_p, limits,
                                     monitor_srv, on_event, on_progress, rate_hz, duration)
            stopped = _join_loop(loop_p, stopped)
            _late_events(sup_conn, log_sup, events)
            reason = stopped.get("reason") or "stopped"
            # outputs to zero whatever happened in the loop process
            final = daq.emergency_zero()
            zeroed = True
            if final is None:
                final = stopped.get("outputs")
            extra = {"stop_reason": reason, "outputs_at_stop": final,
                     "zeroed_by_loop": stopped.get("zeroed_by_loop", False),
                     "plant": daq.status() if hasattr(daq, "status") else None}
            summary = _close_log(log_sup, logger_p, log_path, reason, extra, rate_hz)
        analysis = _analyse(log_path, experiment)
        if monitor_srv:
            monitor_srv.finish(reason)
        return RunResult(log=log_path, samples=int(summary.get("samples", 0)),
                         rate_hz=float(rate_hz),
                         overruns=int(summary.get("deadlines_missed",
                                                  summary.get("overruns", 0))),
                         jitter_p99_us=float(summary.get("jitter_p99_us", 0.0)),
                         jitter_max_us=float(summary.get("jitter_max_us", 0.0)),
                         stop_reason=reason, summary=summary, outputs_at_stop=final,
                         analysis=analysis, realtime={"loop": rt_report}, events=tuple(events),
                         dry_run={"compute_p90_us": pre.get("compute_p90_us"),
                                  "achievable_rate_hz": pre["achievable_rate_hz"],
                                  "timing": daq.config().get("timing")})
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
        release_lock(lock)


def achievable_rate(pre: Mapping[str, Any]) -> float:
    """The highest loop rate the dry run's cycles allow (Hz): the rate at which the 90th
    percentile of one cycle's time (read + compute + write on this back end) is 80 % of the
    period, the dry run's own pass criterion."""
    c90 = float(pre.get("compute_p90_us") or 0.0) * 1e-6
    return 0.8 / c90 if c90 > 0 else math.inf


def _await_dry_run(ctl, sup_conn, loop_p, limit: float) -> tuple[dict, dict]:
    """Wait (until ``limit``, monotonic s) for the loop's dry run to pass: the loop's
    real-time report and the dry run's timing.  A refused rate or a failed device is an
    :class:`InputError` (one line); Ctrl-C a ``KeyboardInterrupt``."""
    rt_report, pre = {}, None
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
    return rt_report, pre


def _watch(ctl, sup_conn, log_sup, loop_p, logger_p, limits, monitor_srv, on_event,
           on_progress, rate_hz: float, duration: float) -> tuple[dict | None, list[dict]]:
    """Watch the running loop until it says it stopped, dies, or the watchdog kills it.

    Forwards the loop's events (log, monitor, ``on_event``); turns a stalled heartbeat
    (``limits.watchdog`` s) into a stop request and, when the loop still does not answer
    after the stop ramp's time, kills it; a dead logger and the monitor's stop button into
    stop requests.  Returns the loop's ``stopped`` message (None: it died without one) and
    the events."""
    events: list[dict] = []
    stopped = None
    watchdog_at = None
    last_progress = 0.0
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
    return stopped, events


def _join_loop(loop_p, stopped: dict | None) -> dict:
    """Wait for the loop process to end (kill it after 5 s); its stop message, or why it
    ended without one."""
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
    return stopped


def _late_events(sup_conn, log_sup, events: list[dict]) -> None:
    """Events the loop sent after the watch ended: into the log and ``events``."""
    while sup_conn.poll(0):
        try:
            kind, data = sup_conn.recv()
        except (EOFError, OSError):
            break
        if kind == "event":
            events.append(data)
            _send(log_sup, ("event", data))


def _close_log(log_sup, logger_p, log_path: Path, reason: str, extra: dict,
               rate_hz: float) -> dict:
    """Tell the logger to finish the file; its summary.  When the logger died, cut the
    file to its flushed samples and compute the summary from them."""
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
    return summary


def _analyse(log_path: Path, experiment) -> dict:
    """The experiment's analysis of the finished log, also saved in the log's attributes
    (an error becomes ``{"error": ...}``: the run itself is over and logged)."""
    analysis = {}
    try:
        data = read_log(log_path)
        analysis = experiment.analyse(data) if data.t.size else {}
        if analysis:
            import h5py  # lazy: heavy, and only when the experiment has an analysis

            with h5py.File(log_path, "r+") as fh:
                fh.attrs["analysis"] = json_dumps(analysis)
    except Exception as exc:  # noqa: BLE001 - the run itself is over and logged
        analysis = {"error": f"{type(exc).__name__}: {exc}"}
    return analysis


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



