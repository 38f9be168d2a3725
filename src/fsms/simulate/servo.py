"""Joint mode ``servo``: the first joint driven by its velocity servo (DC motor, gearbox,
amplifier; ``[servo]`` of the rig), the servo reference V_a(t) held over each sample, the
sensor chain (potentiometer, accelerometer, strain gauge) in the loop.

The plant is the virtual rig (:class:`fsms.simulate.plant.VirtualPlant`: nonlinear
mechanism + servo states + reflected rotor inertia + sensor filters, RK4 sub-steps of 0.1
ms) run by the sampled-plant runner (:func:`fsms.simulate.sampled.run_sampled`), so a
simulation and the virtual rig see the same physics.  Accelerations are central
differences of the sampled rates.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model.compile import NumericModel
from .plant import VirtualPlant
from .result import SimulationResult
from .sampled import Excitation, run_sampled
from .signals import Signal

__all__ = ["simulate_servo"]


def simulate_servo(model: NumericModel, duration: float, va: Signal | float | None = None, *,
                   dt: float = 1e-3, x0=None, q0=None, tip_impulse: float = 0.0,
                   substep_hz: float = 10000.0, label: str = "") -> SimulationResult:
    """Simulate the servo-driven rig for ``duration`` s; ``va`` is the servo reference (V)."""
    if model.params.servo is None:
        raise InputError("joint condition 'servo' needs a [servo] section in the rig file")
    if not (duration > 0 and np.isfinite(duration)):
        raise InputError(f"duration must be > 0 s (got {duration})")
    if not (dt > 0 and np.isfinite(dt)):
        raise InputError(f"dt must be > 0 s (got {dt})")
    n = model.n
    vp = VirtualPlant(model.params, model, substep_hz=substep_hz)
    if x0 is not None:
        x0 = np.asarray(x0, float)
        if x0.shape != (2 * n,) or not np.all(np.isfinite(x0)):
            raise InputError(f"x0 must be {2 * n} finite numbers")
        vp.reset(x0[:n])
        vp.x[n:2 * n] = x0[n:]
    elif q0 is not None:
        q = np.zeros(n)
        q[: min(len(q0), n)] = np.asarray(q0, float)[:n]
        vp.reset(q)
    taps = ((0.0, float(tip_impulse), 0.0),) if tip_impulse else ()
    return run_sampled(vp, dt, duration, experiment=Excitation(va=va, taps=taps), label=label)
