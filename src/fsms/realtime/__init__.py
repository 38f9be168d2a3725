"""Real-time digital control of an FSMS rig (the paper's DACS, section 5).

Run
    :func:`run` (:mod:`~fsms.realtime.supervisor`: the loop of :mod:`~fsms.realtime.cycle`
    in its own process, supervised: watchdog, Ctrl-C, monitor) -> :class:`RunResult`;
    :class:`RealtimeSettings` (:mod:`~fsms.realtime.rtos`: SCHED_FIFO, CPU pinning,
    mlockall).
DAQ back ends
    :class:`DAQ`, :func:`make_daq`, ``virtual`` (:class:`VirtualDAQ` on a
    :class:`VirtualPlant` in a separate process; :class:`Fault` injection) and ``nidaqmx``
    (:class:`NIDAQ`); :class:`DAQError`, :class:`DAQConfigError`.
Safety
    :class:`Limits` (angle, rate, strain, command, input faults, timing, watchdog, ramp).
Logs
    :func:`read_log` -> :class:`LogData` (``/samples/<signal>`` 1-D datasets, ``t`` in s,
    ``/config`` JSON), :func:`repair_log`, :func:`plot_log`.
Experiments and laws
    :class:`NoiseExcitation`, :class:`DecayTest`, :func:`fig89`; built-in laws
    :func:`builtin_controller` (``off``, ``strain``, ``strain-rate``, ``coupling``).

See ``docs/realtime.md`` for running on hardware.
"""

from .daq import BACKENDS, DAQ, DAQConfigError, DAQError, make_daq
from .daq.nidaqmx import NIDAQ
from .daq.virtual import Fault, VirtualDAQ, VirtualPlant, parse_fault
from .experiments import DecayTest, Experiment, NoiseExcitation
from .laws import LAWS, builtin_controller
from .log import LogData, read_log, repair_log
from .procedures import fig89
from .replay import plot_log
from .rtos import RealtimeSettings
from .safety import Limits
from .supervisor import RunResult, run

__all__ = [
    "BACKENDS",
    "DAQ",
    "DAQConfigError",
    "DAQError",
    "DecayTest",
    "Experiment",
    "Fault",
    "LAWS",
    "Limits",
    "LogData",
    "NIDAQ",
    "NoiseExcitation",
    "RealtimeSettings",
    "RunResult",
    "VirtualDAQ",
    "VirtualPlant",
    "builtin_controller",
    "fig89",
    "make_daq",
    "parse_fault",
    "plot_log",
    "read_log",
    "repair_log",
    "run",
]
