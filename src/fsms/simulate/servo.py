"""Joint mode ``servo``: the first joint driven by its velocity servo (DC motor, gearbox,
amplifier; ``[servo]`` of the rig), the servo reference V_a(t) held over each sample, the
sensor chain (potentiometer, accelerometer, strain gauge) in the loop.

The plant is the virtual rig's compiled plant (:class:`fsms.simulate.plant.VirtualPlant`:
nonlinear mechanism + servo states + reflected rotor inertia + sensor
filters, RK4 sub-steps of 0.1 ms), stepped sample by sample, so a simulation and the virtual
rig see the same physics.  Accelerations are central differences of the sampled rates.
"""

from __future__ import annotations

import time

import numpy as np

from ..model.compile import NumericModel
from .result import SimulationResult
from .signals import Signal

__all__ = ["simulate_servo"]


def simulate_servo(model: NumericModel, duration: float, va: Signal | float | None = None, *,
                   dt: float = 1e-3, x0=None, q0=None, tip_impulse: float = 0.0,
                   substep_hz: float = 10000.0, label: str = "") -> SimulationResult:
    """Simulate the servo-driven rig for ``duration`` s; ``va`` is the servo reference (V)."""
    from ..actuators import servo_derivatives
    from .plant import VirtualPlant

    wall0 = time.perf_counter()
    if model.params.servo is None:
        raise ValueError("joint mode 'servo' needs a [servo] section in the rig file")
    if not (duration > 0 and np.isfinite(duration)):
        raise ValueError(f"duration must be > 0 s (got {duration})")
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be > 0 s (got {dt})")
    n, nl = model.n, model.n_links
    vp = VirtualPlant(model.params, model, substep_hz=substep_hz)
    if x0 is not None:
        x0 = np.asarray(x0, float)
        if x0.shape != (2 * n,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be {2 * n} finite numbers")
        vp.reset(x0[:n])
        vp.x[n:2 * n] = x0[n:]
    elif q0 is not None:
        q = np.zeros(n)
        q[: min(len(q0), n)] = np.asarray(q0, float)[:n]
        vp.reset(q)
    if tip_impulse:
        vp.tap(float(tip_impulse), duration=0.0)
    m = int(np.floor(duration / dt * (1 + 1e-12))) + 1
    t = dt * np.arange(m)
    if va is None:
        v = np.zeros(m)
    elif isinstance(va, Signal):
        v = np.array([float(va.derivatives(tk)[0]) for tk in t])
    else:
        v = np.full(m, float(va))
    Q, QD = np.zeros((m, n)), np.zeros((m, n))
    sens = {s: np.zeros(m) for s in ("pot", "acc", "gauge")}
    U = np.zeros((m, nl))
    ns = vp.ns
    for k in range(m):
        x = vp.x
        Q[k], QD[k] = x[:n], x[n:2 * n]
        y = vp.sample()
        for i, s in enumerate(("pot", "acc", "gauge")):
            sens[s][k] = y[i]
        U[k, 0] = servo_derivatives(model.params.servo, x[2 * n:2 * n + ns], v[k],
                                    float(x[n]))[0]
        if k < m - 1:
            vp.advance(dt, v[k])
    QDD = np.gradient(QD, dt, axis=0)
    outs = {name: np.zeros(m) for name in model.output_names}
    energy = np.zeros(m)
    cm = np.zeros((m, model.n_modes))
    j_add = model.params.servo.reflected_inertia
    for k in range(m):
        o = model.outputs(Q[k], QD[k], QDD[k])
        for name in outs:
            outs[name][k] = o[name]
        M = model.mass_matrix(Q[k])
        energy[k] = 0.5 * QD[k] @ M @ QD[k] + 0.5 * j_add * QD[k, 0] ** 2 \
            + 0.5 * Q[k] @ np.asarray(model.K) @ Q[k]
        cm[k] = M[nl:, :nl] @ QD[k, :nl]
    outs["Va"] = v
    outs.update(sens)
    meta = {"method": "servo (virtual-rig plant, RK4 sub-steps)", "joints": ["servo"] +
            ["free"] * (nl - 1), "dt": dt, "substep_hz": substep_hz, "params": model.params.name,
            "wall_time_s": time.perf_counter() - wall0, "label": label}
    return SimulationResult(t=t, q=Q, qd=QD, qdd=QDD, u=U, base=np.zeros((m, 5)),
                            energy=energy, coupling_momentum=cm, outputs=outs,
                            dofs=model.dofs, metadata=meta)
