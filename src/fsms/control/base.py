"""The controller interface shared by simulation and the real-time loop.

A controller is a discrete-time object with a sample period ``dt`` (s) and a computation
delay ``delay`` (s, applied by whoever runs it).  Every sample it receives the measured
signals (sensor voltages ``pot``, ``acc``, ``gauge`` in V, and physical signals: in a
simulation the true ``q_r1``, ``q_f1``, ``qd_r1``, ...; in the real-time loop the estimates
``q_r1``, ``qd_r1``, ``strain``, ``tip_displacement``) and returns the commands (``Va`` in V
for a velocity-servoed joint, ``torque`` / ``torque_1``.. in N m, or ``qd_r1``.. /
``qdd_r1``.. for an ideal joint loop).  Every name is registered in :mod:`fsms.names` with
its unit; the measurements arrive as a :class:`fsms.names.Signals`, which still answers a
deprecated key (``dq_r1``, ``q_f``) with a DeprecationWarning.  It keeps its
own state; ``reset()`` returns it to the initial state.  It must never return NaN: a
controller that cannot compute a command returns zeros and says why in ``status``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping

from ..errors import InputError

__all__ = ["Controller", "ZeroController"]


class Controller(ABC):
    """Base class of every fsms controller (see module docstring)."""

    #: names of the commands this controller returns
    outputs: tuple[str, ...] = ("Va",)

    def __init__(self, dt: float, delay: float = 0.0):
        if not (dt > 0):
            raise InputError(f"controller sample period dt must be > 0 (got {dt})")
        if delay < 0:
            raise InputError(f"controller delay must be >= 0 (got {delay})")
        self.dt = float(dt)
        self.delay = float(delay)
        self.status = ""

    def reset(self) -> None:
        """Return to the initial state (called before every run)."""
        self.status = ""

    @abstractmethod
    def update(self, t: float, y: Mapping[str, float]) -> dict[str, float]:
        """One sample: measurements ``y`` at time ``t`` -> commands."""

    def config(self) -> dict:
        """Plain-data description, saved with every run log."""
        return {"type": type(self).__name__, "dt": self.dt, "delay": self.delay}


class ZeroController(Controller):
    """Open loop: always commands zero (the 'controller off' half of an experiment)."""

    def __init__(self, dt: float = 1e-3, outputs: tuple[str, ...] = ("Va",)):
        super().__init__(dt)
        self.outputs = tuple(outputs)

    def update(self, t, y):
        return {k: 0.0 for k in self.outputs}
