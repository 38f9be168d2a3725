"""Former home of the real-time loop, kept importable: the names it exported, re-exported.

The loop is now three modules: :mod:`~fsms.realtime.rtos` (what is asked of the OS),
:mod:`~fsms.realtime.cycle` (the fixed-rate cycle in the loop process) and
:mod:`~fsms.realtime.supervisor` (the process that starts, watches and stops it).
"""

from .rtos import RealtimeSettings, mp_context, realtime_setup, wait_until
from .supervisor import MAX_RATE_HZ, RunResult, run, validate_rate

__all__ = ["MAX_RATE_HZ", "RealtimeSettings", "RunResult", "mp_context", "realtime_setup",
           "run", "validate_rate", "wait_until"]
