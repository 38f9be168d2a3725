"""Data-acquisition interface of the real-time loop, and its back ends.

The loop sees a rig only through a :class:`DAQ`: it reads named inputs (analog inputs in V,
counters in counts), writes named analog outputs (V), and can ask for an event (``tap``:
an impulsive disturbance, where the back end has a way to make one).  Back ends:

``virtual`` (default, :class:`~fsms.realtime.daq.virtual.VirtualDAQ`)
    an fsms plant simulated in real time in a separate process, with ADC/DAC range and
    quantization, sensor noise, latency and injectable faults;
``nidaqmx`` (:class:`~fsms.realtime.daq.nidaqmx.NIDAQ`)
    National Instruments boards through the ``nidaqmx`` package (``pip install
    'fsms[nidaq]'`` and the NI-DAQmx driver), channels mapped by a config file.

Life cycle, split across processes: the supervisor builds the back end with
:func:`make_daq` (validation: bad input raises :class:`DAQConfigError` before anything is
driven) and calls :meth:`DAQ.prepare`; the loop process calls :meth:`DAQ.open`,
:meth:`DAQ.start`, then ``read``/``write`` every cycle, and :meth:`DAQ.close`; afterwards
the supervisor calls :meth:`DAQ.emergency_zero` (outputs to 0 even if the loop process
died) and :meth:`DAQ.shutdown`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

from ...errors import DAQConfigError, DAQError

__all__ = ["BACKENDS", "DAQ", "DAQConfigError", "DAQError", "make_daq"]

BACKENDS = ("virtual", "nidaqmx")


class DAQ(ABC):
    """One acquisition device as the real-time loop sees it (see the module docstring)."""

    backend: str = "?"
    #: names of the values returned by :meth:`read` (analog inputs in V, counters)
    inputs: tuple[str, ...] = ()
    #: names of the analog outputs accepted by :meth:`write` (V)
    outputs: tuple[str, ...] = ()
    #: unit of every input and output
    units: Mapping[str, str] = {}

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

    def config(self) -> dict[str, Any]:
        """Plain-data description saved with the run log."""
        return {"backend": self.backend, "inputs": list(self.inputs),
                "outputs": list(self.outputs), "units": dict(self.units)}


def make_daq(backend: str, *, rig=None, config: Mapping[str, Any] | None = None,
             rate_hz: float = 1000.0, faults=(), seed: int | None = None) -> DAQ:
    """Build (but do not open) the back end ``backend`` for ``rig`` (:class:`Params`).

    ``config`` is the parsed DAQ configuration file (its ``[daq]`` and ``[virtual]``
    tables); ``faults`` are :class:`~fsms.realtime.daq.virtual.Fault` s (virtual only).

    Raises
    ------
    DAQConfigError
        Unknown back end, invalid configuration, faults for a back end without injection.
    """
    config = dict(config or {})
    if backend == "virtual":
        from .virtual import VirtualDAQ

        return VirtualDAQ(rig, config.get("virtual", {}), rate_hz=rate_hz, faults=faults,
                          seed=seed)
    if backend == "nidaqmx":
        if faults:
            raise DAQConfigError("--fault: fault injection needs --backend virtual")
        from .nidaqmx import NIDAQ

        return NIDAQ(config, rate_hz=rate_hz)
    raise DAQConfigError(f"--backend: unknown DAQ back end {backend!r}; expected one of "
                         f"{', '.join(BACKENDS)}")
