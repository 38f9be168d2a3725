"""The virtual rig: an fsms plant simulated in real time behind the DAQ interface.

The rig itself is :class:`fsms.simulate.plant.VirtualPlant` (model + servo + sensor chain,
``step(dt, Va) -> sensor voltages``; re-exported here): the same plant, on the same compiled
kernels, as the offline sampled runs (:func:`fsms.simulate.sampled.run_sampled`), stepped
here one message at a time.  Reads and writes go through the converters of
:mod:`fsms.rig.adc`.

:class:`VirtualDAQ` is what the loop sees.  The plant runs in its own process; the loop
process holds only the client side, which talks to it through a pipe (commands) and a
shared-memory mailbox (samples):

* plant time is the loop's clock: every message carries the loop time ``t`` (s since the
  loop's epoch on ``CLOCK_MONOTONIC``), and the plant advances exactly to it, so it moves
  by exactly the elapsed loop period whatever the jitter;
* a write at ``t_w`` takes effect at ``t_w + ao_latency`` (zero-order hold, DAC range and
  quantization); with it comes the time of the next read, up to which the plant
  integrates while the loop sleeps and publishes the sample there with its time
  derivative;
* a read at ``t_r`` a little after that time returns ``y + dy/dt (t_r - t_s)``
  (first-order hold over the wake-up jitter, error <= |y''| dt^2 / 2); a read later than
  ``exact_after`` periods asks the plant for an exact sample at ``t_r`` (one round trip);
* sensor transport delay (rig ``[sensors] delay``) comes from a history of samples;
  noise (rig noise plus ``adc_noise_lsb`` of ADC input noise), clipping and quantization
  to the rig's ADC are applied to every read;
* faults can be injected: ``dropout`` (NaN: no data), ``stuck`` (value frozen), ``spike``
  (one sample offset by ``value`` V, default full scale), ``late`` (reads delivered
  ``value`` s late, default 5 periods);
* a read returns within ``stale_after`` periods like a board would: if the plant process
  is late (a hiccup of the simulation, e.g. its CPU stalled), the newest sample is
  extrapolated instead and the input ``stale`` is 1 for that sample;
* like a real board with an output watchdog, the plant zeroes its output when no write
  arrived for ``ao_watchdog`` s of wall-clock time.
"""

from __future__ import annotations

import gc
import math
import os
import re
import signal
import struct
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from multiprocessing import shared_memory
from multiprocessing.connection import wait
from typing import Any

import numpy as np

from ...errors import DAQConfigError, DAQError
from ...jit.backend import backend as _jit_backend
from ...params import load_params
from ...rig.adc import lsb as _lsb
from ...rig.adc import quantize as _adc
from ...simulate.plant import SENSORS, VirtualPlant
from ...simulate.scenarios import BaseMotion
from ...simulate.signals import table
from ..rtos import mp_context, parent_death_signal, realtime_setup
from .base import DAQ

__all__ = ["FAULT_KINDS", "Fault", "VirtualDAQ", "VirtualPlant", "parse_fault"]

FAULT_KINDS = ("dropout", "stuck", "spike", "late")

# ---------------------------------------------------------------- faults


@dataclass(frozen=True)
class Fault:
    """A fault injected into the virtual DAQ at loop time ``t`` (s since the run start).

    ``kind``: ``dropout`` (the channel delivers no data: NaN), ``stuck`` (the channel
    repeats its value at ``t``), ``spike`` (one sample offset by ``value`` V, default the
    ADC's full scale), ``late`` (every read delivered ``value`` s late, default 5 loop
    periods).  ``duration`` (s): default the rest of the run (0: one sample for spikes).
    """

    kind: str
    t: float
    channel: str | None = None
    duration: float | None = None
    value: float | None = None

    def __post_init__(self):
        problems = []
        if self.kind not in FAULT_KINDS:
            problems.append(f"unknown fault kind {self.kind!r}; expected one of "
                            f"{', '.join(FAULT_KINDS)}")
        if self.kind in ("dropout", "stuck", "spike") and self.channel not in SENSORS:
            problems.append(f"fault '{self.kind}' needs a channel, one of {', '.join(SENSORS)}"
                            f" (got {self.channel!r})")
        if not (math.isfinite(self.t) and self.t >= 0):
            problems.append(f"fault time must be >= 0 s (got {self.t})")
        if self.duration is not None and not (self.duration >= 0):
            problems.append(f"fault duration must be >= 0 s (got {self.duration})")
        if self.value is not None and not math.isfinite(self.value):
            problems.append(f"fault value must be finite (got {self.value})")
        if problems:
            raise DAQConfigError("fault: " + "; ".join(problems))

    def spec(self) -> str:
        s = self.kind + (f":{self.channel}" if self.channel else "") + f"@{self.t:g}"
        if self.duration is not None:
            s += f"+{self.duration:g}"
        if self.value is not None:
            s += f"={self.value:g}"
        return s


_NUM = r"[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?"
_FAULT_RE = re.compile(rf"^(?P<kind>[a-z]+)(?::(?P<ch>[a-z_0-9]+))?@(?P<t>{_NUM})"
                       rf"(?:\+(?P<dur>{_NUM}))?(?:=(?P<val>[-+]?{_NUM}))?$")


def parse_fault(text: str | Mapping[str, Any]) -> Fault:
    """A fault from ``KIND[:CHANNEL]@T[+DURATION][=VALUE]`` (e.g. ``dropout:gauge@1.0``,
    ``spike:pot@0.5=5``, ``late@1+0.1=0.004``) or a TOML table with the same keys."""
    if isinstance(text, Mapping):
        known = {"kind", "t", "channel", "duration", "value"}
        bad = [k for k in text if k not in known]
        missing = [k for k in ("kind", "t") if k not in text]
        if bad or missing:
            raise DAQConfigError("fault table: " + "; ".join(
                [f"unknown key '{k}'" for k in bad] + [f"missing key '{k}'" for k in missing]))
        try:
            return Fault(kind=str(text["kind"]), t=float(text["t"]),
                         channel=text.get("channel"),
                         duration=None if text.get("duration") is None
                         else float(text["duration"]),
                         value=None if text.get("value") is None else float(text["value"]))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, DAQConfigError):
                raise
            raise DAQConfigError(f"fault table: {exc}") from None
    m = _FAULT_RE.match(text.strip())
    if not m:
        raise DAQConfigError(f"--fault: cannot read {text!r}; expected "
                             "KIND[:CHANNEL]@T[+DURATION][=VALUE], e.g. dropout:gauge@1.5")
    try:
        return Fault(kind=m["kind"], t=float(m["t"]), channel=m["ch"],
                     duration=None if m["dur"] is None else float(m["dur"]),
                     value=None if m["val"] is None else float(m["val"]))
    except ValueError as exc:
        if isinstance(exc, DAQConfigError):
            raise
        raise DAQConfigError(f"--fault: cannot read {text!r} ({exc})") from None


# ---------------------------------------------------------------- plant process

_MB = 24  # mailbox doubles
_MB_ID, _MB_T, _MB_Y, _MB_YD, _MB_NOISE, _MB_STRAIN, _MB_PT, _MB_U, _MB_ERR = (
    0, 1, 2, 5, 8, 11, 12, 13, 14)
_MB_TRUTH = 15  # q_r1, qd_r1, tip, va at plant time (for tests)
_W = struct.Struct("<cqddddd")  # W, id, t_write, Va, t_next, macro rate, macro acceleration
_R = struct.Struct("<cqd")     # R, id, t_read
_T = struct.Struct("<cdd")     # T, t, impulse
_B = struct.Struct("<cd")      # B (begin at loop time t), Z (zero), Q (quit), S (status)

_OPTIONS = {
    "substep_hz": (10000.0, "largest RK4 step 1/substep_hz (Hz)"),
    "tap_duration": (0.008, "s of contact of a tap (half-sine force on the beam tip; 0: "
                            "ideal impulse)"),
    "ao_latency": (10e-6, "s from a write to the new output voltage (DAC update)"),
    "ai_latency": (0.0, "s by which every sample lags its read (conversion), added to "
                        "the rig's [sensors] delay"),
    "dac_range": (10.0, "DAC output range +-V"),
    "dac_bits": (16, "DAC resolution (0: none)"),
    "adc_noise_lsb": (1.0, "ADC input noise, rms in LSB of the rig's ADC (added to the "
                           "rig's sensor noise)"),
    "ao_watchdog": (0.1, "s of wall-clock time without a write after which the output "
                         "goes to 0 (0: off)"),
    "exact_after": (0.25, "a read later than this many periods after the expected time "
                          "gets an exact sample (round trip) instead of the extrapolated one"),
    "encoder_counts_per_rev": (0, "joint encoder (counter input 'enc', counts) resolution; "
                                  "0: no encoder"),
    "reply_timeout": (0.5, "s to wait for the plant before the read fails"),
    "stale_after": (0.3, "periods a read waits for a late plant process before it returns "
                         "the newest sample, extrapolated, flagged in the input 'stale'"),
    "seed": (None, "noise seed (default: random)"),
    "faults": ([], "[[virtual.faults]] tables: kind, t, channel, duration, value"),
}


class _MacroAxis:
    """The virtual rig's macro axis: the plant's prescribed slew is one cubic piece
    (:func:`fsms.simulate.signals.table`, kind PPOLY: data ``[1, t_a, t_b, c3, c2, c1,
    c0]`` at ``OFF_SIG`` of the plant's ``cf``, the kernels' documented layout), rewritten
    before every hold to the command in force: the rate at the hold's start and the held
    acceleration.  The piece ends far after the hold (at its end a piece stops moving)."""

    HORIZON = 1e6  # s

    def __init__(self, plant: VirtualPlant):
        self.cf = plant.cf
        self.o = int(plant.k.OFF_SIG)
        if plant.base is None or plant.cf.size != self.o + 7 or plant.cf[self.o] != 1.0:
            raise DAQConfigError("virtual rig: the plant's macro axis is not the one-piece "
                                 "slew this back end drives")  # pragma: no cover - layout

    @staticmethod
    def base() -> BaseMotion:
        return BaseMotion(slew=table([0.0, _MacroAxis.HORIZON], [0.0, 0.0], "cubic"))

    def set(self, t: float, rate: float, acc: float) -> None:
        cf, o = self.cf, self.o
        cf[o + 1] = t
        cf[o + 2] = t + self.HORIZON
        cf[o + 3] = 0.0
        cf[o + 4] = 0.5 * acc
        cf[o + 5] = rate
        cf[o + 6] = 0.0  # the angle itself does not enter the equations (rotating frame)


def _poller(conns):
    """``ready(timeout) -> [connections with data]`` for a fixed set of connections: one
    ``select.poll`` object kept for the whole run (``multiprocessing.connection.wait``
    builds a selector on every call, a large part of the plant's time per message)."""
    import select

    if not hasattr(select, "poll"):  # pragma: no cover - Windows pipes are not pollable
        return lambda timeout: wait(conns, timeout=timeout)
    poll = select.poll()
    by_fd = {}
    for c in conns:
        by_fd[c.fileno()] = c
        poll.register(c.fileno(), select.POLLIN)

    def ready(timeout: float):
        return [by_fd[fd] for fd, _ in poll.poll(timeout * 1e3)]
    return ready


def _serve(plant: VirtualPlant, loop_conn, sup_conn, mailbox, opts: dict,
           rt: dict | None, parent_ends=(), parent_pid: int | None = None) -> None:
    """Main of the plant process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's business
    for c in parent_ends:  # copies inherited through fork: without closing them the
        try:               # pipes never report the supervisor's death
            c.close()
        except OSError:
            pass
    parent_death_signal(signal.SIGKILL)  # die with the supervisor (Linux)
    try:
        report = realtime_setup(rt, name="fsms-rt-plant")
    except RuntimeError as exc:
        report = {"error": str(exc)}
    sup_conn.send(("rt", report))
    gc.collect()  # a full collection of the heap inherited through fork takes ~6 ms:
    gc.freeze()   # keep it out of the way of the replies (steady state allocates only
    gc.disable()  # short-lived objects that reference counting frees)
    mb = np.ndarray((_MB,), dtype=np.float64, buffer=mailbox.buf)
    sens = plant.params.sensors
    adc_sd = opts["adc_noise_lsb"] * _lsb(sens.adc_range, sens.adc_bits)
    sd = np.sqrt(np.array([sens.noise_pot, sens.noise_acc, sens.noise_gauge]) ** 2 + adc_sd**2)
    rng = np.random.default_rng(opts["seed"])
    delay = sens.delay + opts["ai_latency"]
    ao_lat = opts["ao_latency"]
    hist: deque = deque(maxlen=4096)
    u = 0.0
    # the macro axis: slew rate (rad/s) and acceleration (rad/s^2) now; a command holds the
    # acceleration until the next one (zero-order hold, like Va), the rate integrates it
    mac = [0.0, 0.0]
    # (time it takes effect, Va, macro rate, macro acceleration)
    pending: list[tuple[float, float, float, float]] = []
    last_write = time.monotonic()
    wd = opts["ao_watchdog"]

    axis = _MacroAxis(plant) if plant.base is not None else None

    def hold(dt: float) -> None:
        if axis is not None:
            axis.set(plant.t, mac[0], mac[1])
            mac[0] += mac[1] * dt
        plant.advance(dt, u)

    def advance_to(t: float) -> None:
        nonlocal u
        while pending and pending[0][0] <= t:
            te, val, rate, acc = pending.pop(0)
            if te > plant.t:
                hold(te - plant.t)
            u = val
            mac[:] = (rate, acc)
        if t > plant.t:
            hold(t - plant.t)
        y = plant.sample()
        hist.append((plant.t, y))

    def value_at(ts: float) -> np.ndarray:
        if delay <= 0 or len(hist) < 2:
            return hist[-1][1]
        target = ts - delay
        if target <= hist[0][0]:
            return hist[0][1]
        for i in range(len(hist) - 1, 0, -1):  # recent first: the delay is small
            t0, y0 = hist[i - 1]
            t1, y1 = hist[i]
            if t0 <= target <= t1:
                h = t1 - t0
                if h <= 0:
                    return y1
                s = (target - t0) / h  # cubic Hermite with the derivatives
                h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
                h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
                out = y1.copy()
                out[:3] = (h00 * y0[:3] + h10 * h * y0[3:6] + h01 * y1[:3]
                           + h11 * h * y1[3:6])
                out[3:6] = y0[3:6] + s * (y1[3:6] - y0[3:6])
                return out
        return hist[-1][1]

    # slots _MB_T .. _MB_U of the mailbox, filled here and copied in one assignment; the
    # sensor noise drawn a block at a time (the same stream as three draws per sample)
    pub = np.zeros(_MB_U + 1 - _MB_T)
    noise = np.zeros((0, 3))
    n_used = 0

    def publish(ident: int, ts: float) -> None:
        nonlocal noise, n_used
        y = value_at(ts)
        if n_used == len(noise):
            noise, n_used = rng.normal(0.0, 1.0, (512, 3)) * sd, 0
        pub[0] = ts
        pub[_MB_Y - _MB_T:_MB_NOISE - _MB_T] = y[:6]  # values, then their derivatives
        pub[_MB_NOISE - _MB_T:_MB_STRAIN - _MB_T] = noise[n_used]
        n_used += 1
        pub[_MB_STRAIN - _MB_T] = y[6]
        pub[_MB_PT - _MB_T] = plant.t
        pub[_MB_U - _MB_T] = u
        mb[_MB_ID] = -2  # being written (the client never takes a half-written sample)
        mb[_MB_T:_MB_U + 1] = pub
        tr = plant.x
        mb[_MB_TRUTH] = tr[0]
        mb[_MB_TRUTH + 1] = tr[plant.n]
        mb[_MB_ID] = ident  # last: the client waits for it

    conns = [c for c in (loop_conn, sup_conn) if c is not None]
    ready_conns = _poller(conns)
    running = True
    try:
        while running:
            ready = ready_conns(0.02)
            if parent_pid is not None and os.getppid() != parent_pid:
                break  # the supervisor is gone
            if not ready:
                if wd > 0 and u != 0.0 and time.monotonic() - last_write > wd:
                    u = 0.0  # output watchdog expired (the macro drive's too: it stops)
                    mac[:] = (0.0, 0.0)
                    pending.clear()
                    mb[_MB_U] = 0.0
                continue
            for c in ready:
                try:
                    msg = c.recv_bytes()
                except (EOFError, OSError):
                    conns.remove(c)
                    ready_conns = _poller(conns)
                    if c is sup_conn or not conns:
                        running = False
                    continue
                kind = msg[:1]
                if kind == b"W":
                    _, ident, tw, va, tnext, rate, acc = _W.unpack(msg)
                    last_write = time.monotonic()
                    pending.append((tw + ao_lat, va, rate, acc))
                    advance_to(max(tnext, plant.t))
                    publish(ident, tnext)
                elif kind == b"R":
                    _, ident, tr = _R.unpack(msg)
                    advance_to(max(tr, plant.t))
                    publish(ident, tr)
                elif kind == b"T":
                    _, tt, imp = _T.unpack(msg)
                    advance_to(max(tt, plant.t))
                    plant.tap(imp)
                    hist.append((plant.t, plant.sample()))
                elif kind == b"B":
                    _, t0 = _B.unpack(msg)
                    plant.t = t0
                    hist.clear()
                    hist.append((plant.t, plant.sample()))
                    pending.clear()
                    last_write = time.monotonic()
                elif kind == b"Z":
                    u = 0.0
                    mac[:] = (0.0, 0.0)
                    pending.clear()
                    mb[_MB_U] = 0.0
                    if c is sup_conn:
                        c.send(("zeroed", {"Va": u}))
                elif kind == b"S":
                    c.send(("status", {"Va": u, "plant_t": plant.t, "steps": plant.steps,
                                       **{f"true_{k}": v for k, v in plant.truth().items()}}))
                elif kind == b"Q":
                    running = False
    except Exception as exc:  # noqa: BLE001 - report to the client instead of hanging it
        mb[_MB_ERR] = 1.0
        try:
            sup_conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:  # noqa: BLE001
            pass


# ---------------------------------------------------------------- the DAQ back end


class VirtualDAQ(DAQ):
    """DAQ back end on the virtual rig (see the module docstring).

    Inputs ``pot``, ``acc``, ``gauge`` (V; and ``enc`` in counts with an encoder), output
    ``Va`` (V).  ``options`` is the ``[virtual]`` table of the DAQ config file.
    """

    backend = "virtual"
    outputs = ("Va",)

    def __init__(self, rig, options: Mapping[str, Any] | None = None, *,
                 rate_hz: float = 1000.0, faults=(), seed: int | None = None):
        options = dict(options or {})
        problems = [f"unknown key 'virtual.{k}'" for k in options if k not in _OPTIONS]
        opts = {k: v[0] for k, v in _OPTIONS.items()}
        for k, v in options.items():
            if k in _OPTIONS and k not in ("faults", "seed"):
                if not isinstance(v, (int, float)) or isinstance(v, bool) or not (v >= 0):
                    problems.append(f"virtual.{k} must be a number >= 0 (got {v!r})")
                    continue
            opts[k] = v
        seed_v = options.get("seed")
        if seed_v is not None and (not isinstance(seed_v, int) or isinstance(seed_v, bool)
                                   or seed_v < 0):
            problems.append(f"virtual.seed must be a whole number >= 0 (got {seed_v!r})")
        if opts["substep_hz"] <= 0:
            problems.append("virtual.substep_hz must be > 0")
        fault_list = list(faults)
        raw = options.get("faults", [])
        if not isinstance(raw, list):
            problems.append("virtual.faults must be an array of tables")
            raw = []
        for entry in raw:
            try:
                fault_list.append(parse_fault(entry))
            except DAQConfigError as exc:
                problems.append(str(exc))
        if problems:
            raise DAQConfigError("DAQ config: " + "; ".join(problems))
        if seed is not None:
            opts["seed"] = seed
        self.rig = load_params(rig if rig is not None else "unitau") \
            if not hasattr(rig, "sensors") else rig
        self.options = opts
        self.faults = tuple(fault_list)
        self.rate_hz = float(rate_hz)
        self.cpr = int(opts["encoder_counts_per_rev"])
        self.inputs = SENSORS + (("enc",) if self.cpr > 0 else ()) + ("stale",)
        self.units = {"pot": "V", "acc": "V", "gauge": "V", "Va": "V", "stale": "-",
                      **({"enc": "counts"} if self.cpr > 0 else {})}
        sens = self.rig.sensors
        self._rng = sens.adc_range
        self._lsb = _lsb(sens.adc_range, sens.adc_bits)
        self._dac_rng = float(opts["dac_range"])
        self._dac_lsb = _lsb(self._dac_rng, int(opts["dac_bits"]))
        self._plant: VirtualPlant | None = None
        self._initial = [0.0] * self.rig.n_links
        self._macro = False
        self._proc = None
        self._mailbox = None
        #: the plant process runs on the loop's CPU (set by :meth:`prepare`)
        self.shares_loop_cpu = False

    # -- supervisor side -----------------------------------------------------------
    def prepare(self, rt: dict | None = None, *, loop_cpu: int | None = None) -> None:
        if self._proc is not None:
            return
        self.shares_loop_cpu = bool(rt) and rt.get("cpu") is not None \
            and rt.get("cpu") == loop_cpu
        try:
            self._plant = VirtualPlant(self.rig, substep_hz=float(self.options["substep_hz"]),
                                       tap_duration=float(self.options["tap_duration"]),
                                       base=_MacroAxis.base() if self._macro else None)
        except ValueError as exc:  # a rig the virtual board cannot simulate: configuration
            raise DAQConfigError(str(exc)) from None
        self._plant.sample()  # compile every entry point now, not inside a loop cycle
        self._plant.tap(0.0, duration=0.0)
        self._plant.tap(0.0)
        self._plant.advance(1e-3, 0.0)
        n_modes = self._plant.n - len(self._initial)
        self._plant.reset(np.concatenate([self._initial, np.zeros(n_modes)]))
        ctx = mp_context()
        self._mailbox = shared_memory.SharedMemory(create=True, size=_MB * 8)
        self._mb = np.ndarray((_MB,), dtype=np.float64, buffer=self._mailbox.buf)
        self._mb[:] = 0.0
        self._mb[_MB_ID] = -1
        self._loop_end, plant_loop = ctx.Pipe(duplex=True)
        self._sup_end, plant_sup = ctx.Pipe(duplex=True)
        fork = ctx.get_start_method() == "fork"
        self._proc = ctx.Process(target=_serve, name="fsms-rt-plant", daemon=True,
                                 args=(self._plant, plant_loop, plant_sup, self._mailbox,
                                       dict(self.options), rt,
                                       (self._loop_end, self._sup_end) if fork else (),
                                       os.getpid()))
        self._proc.start()
        plant_loop.close()
        plant_sup.close()
        self.rt_report = None
        if self._sup_end.poll(30.0):
            kind, data = self._sup_end.recv()
            self.rt_report = data
            if "error" in data:
                self.shutdown()
                raise DAQConfigError(f"virtual rig: {data['error']}")

    @property
    def model(self):
        """The compiled model of the simulated rig (after :meth:`prepare`; else None)."""
        return self._plant.model if self._plant is not None else None

    @property
    def helper_pid(self) -> int | None:
        """Process id of the plant process (after :meth:`prepare`; else None)."""
        return self._proc.pid if self._proc is not None else None

    def emergency_zero(self) -> dict[str, float] | None:
        if self._proc is None or not self._proc.is_alive():
            return None
        try:
            self._sup_end.send_bytes(b"Z" + bytes(8))
            if self._sup_end.poll(2.0):
                kind, data = self._sup_end.recv()
                return data if kind == "zeroed" else None
        except (OSError, EOFError):
            return None
        return None

    def status(self) -> dict[str, float] | None:
        """Plant process: output value, plant time, true state (supervisor side)."""
        if self._proc is None or not self._proc.is_alive():
            return None
        try:
            self._sup_end.send_bytes(b"S" + bytes(8))
            if self._sup_end.poll(2.0):
                kind, data = self._sup_end.recv()
                return data if kind == "status" else None
        except (OSError, EOFError):
            return None
        return None

    def shutdown(self) -> None:
        if self._proc is not None:
            try:
                self._sup_end.send_bytes(b"Q" + bytes(8))
            except (OSError, EOFError):
                pass
            self._proc.join(2.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(1.0)
            self._proc = None
        if self._mailbox is not None:
            try:
                self._mailbox.close()
                self._mailbox.unlink()
            except (FileNotFoundError, BufferError):
                pass
            self._mailbox = None

    # -- loop side -----------------------------------------------------------------
    def open(self) -> None:
        if self._proc is None:
            raise DAQError("virtual rig: prepare() was not called (no plant process)")
        self._conn = self._loop_end
        self._next_id = 0
        self._next_t: float | None = None
        self._period = 1.0 / self.rate_hz
        self._exact = float(self.options["exact_after"]) * self._period
        self._timeout_ns = int(float(self.options["reply_timeout"]) * 1e9)
        self._stale_ns = int(float(self.options["stale_after"]) * self._period * 1e9)
        self._have_sample = False
        self.stale = 0.0
        self.stale_count = 0
        self._va = 0.0
        self._held: dict[str, float] = {}
        self._faults = sorted(self.faults, key=lambda f: f.t)
        self._run_t0 = math.inf  # no faults before the run starts
        self._fired: set[int] = set()

    def start(self, epoch_ns: int) -> None:
        super().start(epoch_ns)
        t = (time.monotonic_ns() - self.epoch_ns) * 1e-9
        self._conn.send_bytes(_B.pack(b"B", t))
        self._next_t = None

    @property
    def macro_outputs(self) -> tuple[str, ...]:
        """The macro axis's commands (rate and acceleration drive the plant's prescribed
        base motion; the angle is logged): on a rig with macro motion (formulation
        'full')."""
        if self.rig.model.formulation != "full":
            return ()
        return ("base_theta", "base_thetadot", "base_thetaddot")

    def enable_macro(self) -> None:
        """Drive the macro axis (supervisor side, before :meth:`prepare`): the plant then
        takes the slew rate and acceleration of every write as its base motion (a plant
        without it skips the base-motion terms)."""
        if not self.macro_outputs:
            raise DAQConfigError(f"virtual rig: rig '{self.rig.name}' has no macro motion "
                                 "(formulation 'full' has it)")
        self._macro = True

    def set_initial_joints(self, joints) -> None:
        """Start the rig at these joint angles (rad), at rest, beam undeformed (supervisor
        side, before :meth:`prepare`)."""
        q = [float(v) for v in joints]
        n_links = self.rig.n_links
        if len(q) != n_links or not all(math.isfinite(v) for v in q):
            raise DAQConfigError(f"virtual rig: initial joint angles: expected {n_links} "
                                 f"finite angle(s) in rad (got {joints!r})")
        self._initial = q

    def set_run_start(self, t0: float) -> None:
        """Loop time at which the run (fault schedule) starts."""
        self._run_t0 = float(t0)

    def _wait(self, ident: int) -> np.ndarray:
        """The mailbox once it holds sample ``ident``: spin, then sleep in 20 µs steps
        (at once when the plant shares this CPU at a lower priority: spinning would starve
        it).  A board answers in bounded time, so when the plant process is late by more
        than ``stale_after`` periods (a hiccup of the simulation, not of the rig) the
        newest complete sample is returned instead and counted as stale; the plant catches
        up with the queued messages, which carry their own times."""
        mb = self._mb
        now = time.monotonic_ns()
        # On its own CPU the loop spins until the sample is due to be served stale: a sleep
        # of 20 µs often lasts 50-100 µs on a VM.  On the plant's CPU spinning would only
        # delay the sample it waits for.
        spin_until = now + (0 if self.shares_loop_cpu else self._stale_ns)
        stale_at = now + self._stale_ns
        limit = now + self._timeout_ns
        while mb[_MB_ID] != ident:
            now = time.monotonic_ns()
            if now > spin_until:
                if mb[_MB_ERR]:
                    raise DAQError("virtual rig: the plant process failed")
                if now > stale_at and self._have_sample:
                    snap = self._snapshot()
                    if snap is not None:
                        self.stale = 1.0
                        self.stale_count += 1
                        return snap
                if now > limit:
                    raise DAQError("virtual rig: no sample from the plant process within "
                                   f"{self._timeout_ns / 1e9:g} s (plant process dead?)")
                time.sleep(20e-6)
        self.stale = 0.0
        self._have_sample = True
        return mb.copy()

    def _snapshot(self) -> np.ndarray | None:
        """A consistent copy of the mailbox (None while the plant is writing it)."""
        mb = self._mb
        for _ in range(100):
            before = mb[_MB_ID]
            if before >= 0:
                snap = mb.copy()
                if mb[_MB_ID] == before:
                    return snap
            time.sleep(5e-6)
        return None

    def read(self, t: float) -> dict[str, float]:
        ident = self._next_id
        self._next_id += 1
        if self._next_t is None or t - self._next_t > self._exact:
            self._conn.send_bytes(_R.pack(b"R", ident, t))
        mb = self._wait(ident)
        dt = t - mb[_MB_T]
        rng_v, lsb = self._rng, self._lsb
        out = {}
        for i, name in enumerate(SENSORS):
            out[name] = _adc(mb[_MB_Y + i] + mb[_MB_YD + i] * dt + mb[_MB_NOISE + i],
                             rng_v, lsb)
        if self.cpr > 0:
            # counts of the true joint angle at the plant's time (an encoder has no noise)
            out["enc"] = float(round(mb[_MB_TRUTH] * self.cpr / (2 * math.pi)))
        out["stale"] = self.stale
        if self._faults and t >= self._run_t0:
            out = self._apply_faults(t - self._run_t0, out)
        return out

    def _apply_faults(self, tr: float, out: dict[str, float]) -> dict[str, float]:
        for i, f in enumerate(self._faults):
            if tr < f.t:
                break
            end = math.inf if f.duration is None else f.t + f.duration
            if f.kind == "spike":
                if i not in self._fired:
                    self._fired.add(i)
                    full = self._rng if self._rng > 0 else 10.0
                    out[f.channel] = _adc(out[f.channel] + (f.value if f.value is not None
                                                            else 2 * full),
                                          self._rng, self._lsb)
                continue
            if tr > end:
                continue
            if f.kind == "dropout":
                out[f.channel] = math.nan
            elif f.kind == "stuck":
                key = f"{i}"
                if key not in self._held:
                    self._held[key] = out[f.channel]
                out[f.channel] = self._held[key]
            elif f.kind == "late":
                lag = f.value if f.value is not None else 5 * self._period
                until = time.monotonic_ns() + int(lag * 1e9)
                while time.monotonic_ns() < until:
                    pass
        return out

    def write(self, t: float, values: Mapping[str, float], *,
              next_read: float | None = None) -> None:
        va = float(values.get("Va", 0.0))
        if not math.isfinite(va):
            va = 0.0
        va = _adc(va, self._dac_rng, self._dac_lsb)
        self._va = va
        nxt = t + self._period if next_read is None else float(next_read)
        self._next_t = max(nxt, t)
        rate = float(values.get("base_thetadot", 0.0))
        acc = float(values.get("base_thetaddot", 0.0))
        if not (math.isfinite(rate) and math.isfinite(acc)):
            rate = acc = 0.0
        self._conn.send_bytes(_W.pack(b"W", self._next_id, t, va, self._next_t, rate, acc))

    def last_output(self) -> dict[str, float]:
        return {"Va": self._va}

    def event(self, name: str, t: float, **options: Any) -> bool:
        if name != "tap":
            return False
        self._conn.send_bytes(_T.pack(b"T", t, float(options.get("impulse", 0.02))))
        return True

    def zero(self) -> None:
        t = (time.monotonic_ns() - self.epoch_ns) * 1e-9 if hasattr(self, "epoch_ns") else 0.0
        self.write(t, {"Va": 0.0})

    def close(self) -> None:
        pass

    def config(self) -> dict[str, Any]:
        cfg = super().config()
        cfg.update({"rig": self.rig.name, "rate_hz": self.rate_hz,
                    "adc_range": self._rng, "adc_lsb": self._lsb,
                    "dac_range": self._dac_rng, "dac_lsb": self._dac_lsb,
                    "options": {k: v for k, v in self.options.items() if k != "faults"},
                    "faults": [f.spec() for f in self.faults],
                    "jit": _jit_backend() if self._plant else None})
        return cfg
