"""Safety of the real-time loop: limits, input-fault detection, the stop ramp.

Every cycle the loop calls :meth:`SafetyMonitor.check` on what it read and estimated; the
first problem found is the *trip reason*.  A trip, a stop request (Ctrl-C, the monitor's
stop button, the supervisor's watchdog), the end of the run, an exception in the
controller or a failing device all end the same way: the loop stops calling the
controller, ramps the outputs linearly to zero over ``ramp_time`` (:class:`Ramp`), writes
zero, and records why it stopped.  Commands are always clamped to ``±max_command``.

Checks (0 disables a numeric one):

* ``max_angle`` |q_r1| (rad), ``max_rate`` |qd_r1| (rad/s), ``max_strain`` |strain|;
* input faults: a non-finite sample (``dropout``: the device delivered no data), a value
  repeated exactly for ``stuck_time`` s (``stuck``; needs an ADC with >= 1 LSB of noise,
  which real 16-bit boards and the virtual one have), a jump faster than ``max_slew`` V/s
  between two samples (``spike``);
* timing: a cycle starting more than ``max_lateness`` s after its deadline, or
  ``max_overruns`` consecutive overruns (the defaults let the loop ride out and catch up
  after a stall of the machine of a few tens of ms, and stop it when it cannot keep up);
* the supervisor's watchdog stops a loop whose heartbeat is older than ``watchdog`` s, and
  kills it (outputs zeroed by the supervisor) if it does not stop by itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from ..errors import InputError

__all__ = ["Limits", "MAX_RAMP_TIME", "Ramp", "SafetyMonitor", "limits_from_dict"]

#: the longest stop ramp (s): a stop is a stop, not a slow wind-down of the run
MAX_RAMP_TIME = 10.0


@dataclass(frozen=True)
class Limits:
    """Safety limits and fault detection thresholds (see module docstring)."""

    max_angle: float = 1.5
    max_rate: float = 8.0
    max_strain: float = 2.0e-3
    max_command: float = 5.0
    command_trip: bool = False
    stuck_time: float = 0.25
    max_slew: float = 2000.0
    max_lateness: float = 0.1
    max_overruns: int = 500
    watchdog: float = 0.2
    ramp_time: float = 0.2

    def __post_init__(self):
        problems = []
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "command_trip":
                if not isinstance(v, bool):
                    problems.append(f"safety.command_trip must be true or false (got {v!r})")
                continue
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) \
                    or v < 0:
                problems.append(f"safety.{f.name} must be a number >= 0 (got {v!r})")
        if not problems and self.max_command <= 0:
            problems.append("safety.max_command must be > 0")
        if not problems and self.watchdog <= 0:
            problems.append("safety.watchdog must be > 0")
        if not problems and self.ramp_time > MAX_RAMP_TIME:
            problems.append(f"safety.ramp_time must be at most {MAX_RAMP_TIME:g} s "
                            f"(got {self.ramp_time:g})")
        if problems:
            raise InputError("; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def limits_from_dict(data: Mapping[str, Any] | None, base: Limits | None = None) -> Limits:
    """Limits from a ``[safety]`` table (unknown keys are errors, all reported at once)."""
    base = base or Limits()
    data = dict(data or {})
    known = {f.name for f in fields(Limits)}
    bad = [k for k in data if k not in known]
    if bad:
        raise InputError("; ".join(f"unknown key 'safety.{k}' (known: {', '.join(sorted(known))})"
                                   for k in bad))
    merged = {**base.to_dict(), **data}
    return Limits(**merged)


class SafetyMonitor:
    """Per-cycle checks of :class:`Limits` on the inputs and estimates."""

    def __init__(self, limits: Limits, rate_hz: float, channels: tuple[str, ...],
                 *, stuck: bool = True):
        self.limits = limits
        self.dt = 1.0 / rate_hz
        self.channels = tuple(channels)
        self.stuck_n = int(round(limits.stuck_time * rate_hz)) if stuck else 0
        self.max_jump = limits.max_slew * self.dt
        self.reset()

    def reset(self) -> None:
        self._last = {c: None for c in self.channels}
        self._same = {c: 0 for c in self.channels}
        self._overruns = 0

    def check(self, y: Mapping[str, float], est: Mapping[str, float],
              elapsed: float | None = None) -> str | None:
        """The first problem with this cycle's inputs, or None.  ``elapsed`` (s) is the
        time since the previous sample (default one period): the slew limit scales with
        it, so a late sample is not mistaken for a spike."""
        lim = self.limits
        jump = self.max_jump if elapsed is None else lim.max_slew * max(elapsed, self.dt)
        for c in self.channels:
            v = y.get(c)
            if v is None or not math.isfinite(v):
                return f"sensor fault: {c} delivered no data (dropout)"
            last = self._last[c]
            if last is not None:
                if jump > 0 and abs(v - last) > jump:
                    return (f"sensor fault: {c} jumped {v - last:+.3g} V in one sample "
                            f"(spike; limit {jump:.3g} V)")
                if self.stuck_n > 0:
                    if v == last:
                        self._same[c] += 1
                        if self._same[c] >= self.stuck_n:
                            return (f"sensor fault: {c} stuck at {v:.6g} V for "
                                    f"{self._same[c] * self.dt:.3g} s")
                    else:
                        self._same[c] = 0
            self._last[c] = v
        q, qd, eps = est.get("q_r1"), est.get("qd_r1"), est.get("strain")
        if lim.max_angle > 0 and q is not None and abs(q) > lim.max_angle:
            return f"limit: joint angle {q:+.4g} rad beyond ±{lim.max_angle:g} rad"
        if lim.max_rate > 0 and qd is not None and abs(qd) > lim.max_rate:
            return f"limit: joint rate {qd:+.4g} rad/s beyond ±{lim.max_rate:g} rad/s"
        if lim.max_strain > 0 and eps is not None and abs(eps) > lim.max_strain:
            return f"limit: strain {eps:+.4g} beyond ±{lim.max_strain:g}"
        return None

    def check_timing(self, lateness: float, overrun: bool) -> str | None:
        lim = self.limits
        if lim.max_lateness > 0 and lateness > lim.max_lateness:
            return (f"timing: cycle started {lateness * 1e3:.3g} ms late "
                    f"(limit {lim.max_lateness * 1e3:g} ms)")
        self._overruns = self._overruns + 1 if overrun else 0
        if lim.max_overruns > 0 and self._overruns >= lim.max_overruns:
            return f"timing: {self._overruns} consecutive overruns"
        return None

    def clamp(self, u: float) -> tuple[float, str | None]:
        """``u`` clamped to ±max_command, and a trip reason when ``command_trip`` is set."""
        m = self.limits.max_command
        if not math.isfinite(u):
            return 0.0, "controller: non-finite command"
        if abs(u) > m:
            if self.limits.command_trip:
                return math.copysign(m, u), f"limit: command {u:+.4g} V beyond ±{m:g} V"
            return math.copysign(m, u), None
        return u, None


class Ramp:
    """Linear ramp of the outputs from their value at the stop to zero in ``duration`` s."""

    def __init__(self, start: Mapping[str, float], t0: float, duration: float):
        self.start = {k: (v if math.isfinite(v) else 0.0) for k, v in start.items()}
        self.t0 = t0
        self.duration = duration

    def at(self, t: float) -> tuple[dict[str, float], bool]:
        """Outputs at ``t`` and whether the ramp is over."""
        if self.duration <= 0:
            return {k: 0.0 for k in self.start}, True
        s = 1.0 - (t - self.t0) / self.duration
        if s <= 1e-9:  # the last cycle of the ramp: exactly zero, whatever the rounding
            return {k: 0.0 for k in self.start}, True
        return {k: v * s for k, v in self.start.items()}, False
