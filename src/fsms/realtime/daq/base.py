"""The interface the real-time loop sees a rig through (:class:`DAQ`); its life cycle is
described in :mod:`fsms.realtime.daq`."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

__all__ = ["DAQ", "MACRO_RATE_OUTPUT"]

#: the output a hardware back end drives the macro axis through: the macro drive's slew-rate
#: command (rad/s; board volts = gain * rate + offset).  A rate, not a position: zeroed
#: outputs (a stop, a dead loop process, the supervisor's final zeroing) then stop the axis
#: where it is instead of sending it back to the zero of a position command.
MACRO_RATE_OUTPUT = "base_thetadot"


class DAQ(ABC):
    """One acquisition device as the real-time loop sees it (see the module docstring)."""

    backend: str = "?"
    #: names of the values returned by :meth:`read` (analog inputs in V, counters)
    inputs: tuple[str, ...] = ()
    #: names of the analog outputs accepted by :meth:`write` (V)
    outputs: tuple[str, ...] = ()
    #: unit of every input and output
    units: Mapping[str, str] = {}

    @property
    def macro_outputs(self) -> tuple[str, ...]:
        """The macro-axis commands this back end drives (``()``: it has no macro axis).
        ``write`` then takes ``base_theta`` (rad from the start), ``base_thetadot`` (rad/s)
        and ``base_thetaddot`` (rad/s^2) with ``Va``; a hardware back end drives the one
        output named :data:`MACRO_RATE_OUTPUT` of its channel map."""
        return (MACRO_RATE_OUTPUT,) if MACRO_RATE_OUTPUT in self.outputs else ()

    @property
    def macro_rate_limit(self) -> float | None:
        """The largest slew rate (rad/s) the macro output can command unclipped (None: no
        limit known)."""
        return None

    def prepare(self) -> None:
        """Supervisor side, before the loop process starts: check the driver and devices,
        start helper processes.  Drives no output."""
        return None

    @abstractmethod
    def open(self) -> None:
        """Loop side: acquire the device; every output at 0 V."""

    def start(self, epoch_ns: int) -> None:
        """Loop side: the loop's time origin (``time.monotonic_ns()``); ``t`` in
        :meth:`read`/:meth:`write` is seconds since it."""
        self.epoch_ns = int(epoch_ns)

    @abstractmethod
    def read(self, t: float) -> dict[str, float]:
        """Sample every input now (loop time ``t``, s).  NaN marks a channel without data."""

    @abstractmethod
    def write(self, t: float, values: Mapping[str, float], *,
              next_read: float | None = None) -> None:
        """Set the outputs (V) now.  ``next_read`` is when the loop will read next (a hint
        for simulated back ends)."""

    def event(self, name: str, t: float, **options: Any) -> bool:
        """Make an event on the rig (``tap``: impulse on the beam).  False: not supported."""
        return False

    @abstractmethod
    def zero(self) -> None:
        """Loop side: every output to 0 V immediately."""

    def close(self) -> None:
        """Loop side: release the device (outputs left at 0 V)."""
        return None

    def emergency_zero(self) -> dict[str, float] | None:
        """Supervisor side, after the loop process ended however it ended: drive every
        output to 0 V and return the output values read back (None if unknown)."""
        return None

    def shutdown(self) -> None:
        """Supervisor side: stop helper processes, release everything."""
        return None

    @property
    def model(self):
        """The compiled model of the rig the back end simulates (a
        :class:`~fsms.model.compile.NumericModel`), None for hardware."""
        return None

    @property
    def helper_pid(self) -> int | None:
        """Process id of the back end's helper process (the virtual plant), if any."""
        return None

    def config(self) -> dict[str, Any]:
        """Plain-data description saved with the run log."""
        return {"backend": self.backend, "inputs": list(self.inputs),
                "outputs": list(self.outputs), "units": dict(self.units)}
