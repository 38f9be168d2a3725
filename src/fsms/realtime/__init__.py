"""Real-time digital control of an FSMS rig (the paper's DACS, section 5).

Run
    :func:`run` (the loop in its own process, supervised: watchdog, Ctrl-C, monitor) ->
    :class:`RunResult`; :class:`RealtimeSettings` (SCHED_FIFO, CPU pinning, mlockall).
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
from .experiments import DecayTest, Experiment, NoiseExcitation, fig89
from .laws import LAWS, builtin_controller
from .log import LogData, read_log, repair_log
from .loop import RealtimeSettings, RunResult, run
from .replay import plot_log
from .safety import Limits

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
