"""One sampled-plant runner: the servo-driven rig with a controller in the loop, sample by
sample, compiled end to end.

:func:`run_sampled` runs a :class:`~fsms.simulate.plant.VirtualPlant` (mechanism + velocity
servo + sensor chain, RK4 sub-steps) for ``duration`` s at the sample period ``dt``.  At
each sample time it reads the sensors (optionally through the ADC), computes the servo
reference ``Va`` (the controller's command plus the experiment's excitation, optionally
through the DAC) and holds it until the next sample, as a DAQ board and its D/A converter
would.  The result is a :class:`~fsms.simulate.result.SimulationResult` with the sensor
voltages, ``Va``, the servo's amplifier voltage and the model's outputs.

The controller is compiled into the loop when it is a :class:`LinearLaw` (an observer and a
state / output feedback as matrices: what :func:`fsms.control.run.closed_loop` makes of a
state-feedback law), or absent (open loop).  Any other controller — an object with
``update(t, measurements) -> {'Va': V}``, the interface of :mod:`fsms.control.base` — is
called from Python once per sample, between two compiled halves of the sample.

The experiment (:class:`Excitation`) is given as samples: the excitation added to the
command at each sample (an array, a :class:`~fsms.simulate.signals.Signal` or a constant),
a weak centering feedback on the potentiometer, and taps on the beam tip.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..jit.backend import backend
from ..names import Signals, rate_name
from ..rig.adc import lsb
from ..rig.sensors import SENSOR_NAMES
from .result import SimulationResult
from .signals import Signal

__all__ = ["Excitation", "LinearLaw", "run_sampled", "sample_times"]


@dataclass(frozen=True)
class Excitation:
    """What the experiment adds to the servo reference, and when it taps the beam.

    Parameters
    ----------
    va : array (one value per sample, V), Signal (evaluated at the sample times, counted
        from the start of the run), float or None: added to the controller's command at
        each sample
    centering : V per rad: ``-centering * q_r1`` (the joint angle read from the
        potentiometer) is added too, a weak term that keeps the joint from drifting during
        a long noise excitation (:class:`fsms.realtime.experiments.NoiseExcitation`)
    taps : ((t s, impulse N s, duration s or None), ...): transverse taps on the beam
        tip, t counted from the start of the run: a half-sine force pulse of that duration
        (None: the plant's ``tap_duration``) starting at t, or an ideal impulse (duration
        0) at the first sample at or after t, before that sample is read
    """

    va: np.ndarray | Signal | float | None = None
    centering: float = 0.0
    taps: tuple[tuple[float, float, float | None], ...] = ()

    def __post_init__(self):
        if not math.isfinite(self.centering):
            raise InputError(f"centering must be finite (got {self.centering})")
        taps = []
        for tap in self.taps:
            t, imp, *rest = tap
            dur = rest[0] if rest else None
            if not (math.isfinite(t) and t >= 0 and math.isfinite(imp)):
                raise InputError(f"tap {tap!r}: needs a time >= 0 s and a finite impulse")
            if dur is not None and not dur >= 0:
                raise InputError(f"tap {tap!r}: the duration must be >= 0 s")
            taps.append((float(t), float(imp), None if dur is None else float(dur)))
        object.__setattr__(self, "taps", tuple(taps))

    def samples(self, t: np.ndarray) -> np.ndarray:
        """The excitation at the sample times ``t`` (V)."""
        m = t.size
        if self.va is None:
            return np.zeros(m)
        if isinstance(self.va, Signal):
            return np.ascontiguousarray(self.va(t), dtype=float)
        v = np.asarray(self.va, dtype=float)
        if v.ndim == 0:
            return np.full(m, float(v))
        if v.shape != (m,):
            raise InputError(f"excitation has {v.size} samples, the run has {m}")
        return np.ascontiguousarray(v)


@dataclass(frozen=True)
class LinearLaw:
    """A sampled linear law the compiled loop runs: a state observer, state feedback and
    direct feedback of the measurements ``z = [pot, acc, gauge, q (n), qd (n)]``::

        x_f = x + L (z[sel] - C x - Du u_prev)          (correction)
        u   = sat(c + F z - K x_f, -limit, limit)       (command; not finite: 0)
        x   = Ad x_f + Bd u                             (prediction)

    ``x0`` and ``u0`` are the observer's state and last command at the start.  With no
    observer (``K`` empty) it is a static output feedback.
    """

    K: np.ndarray = field(default_factory=lambda: np.zeros(0))
    F: np.ndarray | None = None
    c: float = 0.0
    limit: float = math.inf
    sel: Sequence[int] = ()
    Ad: np.ndarray | None = None
    Bd: np.ndarray | None = None
    C: np.ndarray | None = None
    Du: np.ndarray | None = None
    L: np.ndarray | None = None
    x0: np.ndarray | None = None
    u0: float = 0.0

    def arrays(self, nz: int) -> tuple:
        """The arrays of the kernel, checked: (xl, sel, Ad, Bd, C, Du, L, K, F, law)."""
        K = np.ascontiguousarray(np.atleast_1d(np.asarray(self.K, float)).ravel())
        nx = K.size
        sel = np.ascontiguousarray(np.asarray(list(self.sel), dtype=np.int64))
        ns = sel.size
        if np.any(sel < 0) or np.any(sel >= nz):
            raise InputError(f"LinearLaw.sel must index the {nz} measurements")

        def mat(a, shape, name):
            a = np.zeros(shape) if a is None else np.asarray(a, float)
            if a.size == 0 and 0 in shape:
                return np.zeros(shape)
            a = a.reshape(shape) if a.size == int(np.prod(shape)) else a
            if a.shape != shape:
                raise InputError(f"LinearLaw.{name} has shape {a.shape}; expected {shape}")
            return np.ascontiguousarray(a)

        F = mat(self.F, (nz,), "F")
        xl = mat(self.x0, (nx,), "x0").copy()
        law = np.array([float(self.limit), float(self.c), float(self.u0)])
        return (xl, sel, mat(self.Ad, (nx, nx), "Ad"), mat(self.Bd, (nx,), "Bd"),
                mat(self.C, (ns, nx), "C"), mat(self.Du, (ns,), "Du"),
                mat(self.L, (nx, ns), "L"), K, F, law)


def sample_times(duration: float, dt: float) -> int:
    """Samples of a run of ``duration`` s at ``dt``: k dt for k = 0 .. floor(duration/dt)."""
    return int(np.floor(duration / dt * (1 + 1e-12))) + 1


def _python_controller(controller) -> bool:
    return controller is not None and not isinstance(controller, LinearLaw)


def run_sampled(plant, dt: float, duration: float, controller=None,
                experiment: Excitation | None = None, *, samples: int | None = None,
                adc: bool = False, dac: tuple[float, int] | None = None,
                label: str = "") -> SimulationResult:
    """Run the sampled ``plant`` from its current state for ``duration`` s at period ``dt``.

    Parameters
    ----------
    plant : VirtualPlant
        Its state moves to the end of the run (it can go on sample by sample); its base
        motion, if any (``VirtualPlant(..., base=BaseMotion(...))``), runs on the plant's
        clock, so a run that starts at plant time t0 sees the base where it is at t0.
    dt, duration : sample period and length of the run, s; samples at t0 + k dt for
        k = 0 .. floor(duration/dt) (``samples`` overrides the count), t0 the plant's time
    controller : None (open loop), :class:`LinearLaw` (compiled into the loop), or an object
        with ``update(t, measurements) -> {'Va': V}`` called once per sample with the
        sensor voltages ``pot``, ``acc``, ``gauge`` and the true coordinates and rates
        (``q_r1``, ``qd_r1``, ...; names from :mod:`fsms.names`) at the time ``k dt``
        since the start of the run; a
        command that is not finite is replaced by zero (counted in the metadata)
    experiment : :class:`Excitation`, optional
    adc : read the sensors through the rig's ADC (``[sensors] adc_range, adc_bits``)
    dac : (range V, bits) of a D/A converter on the command, or None (ideal)

    Returns
    -------
    SimulationResult with outputs ``Va``, ``pot``, ``acc``, ``gauge``, ``servo_voltage``
    (the amplifier voltage) and the model's outputs; ``u`` is the servo's joint torque.
    Accelerations are central differences of the sampled rates.
    """
    wall0 = time.perf_counter()
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be > 0 s (got {dt})")
    if samples is None:
        if not (duration > 0 and math.isfinite(duration)):
            raise InputError(f"duration must be > 0 s (got {duration})")
        samples = sample_times(duration, dt)
    m = int(samples)
    if m < 1:
        raise InputError(f"a run needs at least one sample (got {m})")
    exp = experiment if experiment is not None else Excitation()
    k, params = plant.k, plant.params
    n = plant.n
    t0 = float(plant.t)
    t = t0 + dt * np.arange(m)
    va_in = exp.samples(t - t0)
    # taps: half-sine pulses in the force schedule, ideal impulses at their sample
    imp = np.zeros(m)
    pulses = list(plant.pulses)
    for tt, impulse, dur in exp.taps:
        tau = plant.tap_duration if dur is None else dur
        if tau > 0:
            pulses.append((t0 + tt, tau, impulse))
        else:
            j = int(math.ceil(tt / dt - 1e-9))
            if j < m:
                imp[j] += impulse
    tb, fv = plant.force_schedule(pulses)
    nz = k.NZ
    fb = np.zeros(nz + 1)
    if exp.centering:
        s = params.sensors
        if s.pot_gain == 0:
            raise InputError("centering needs a potentiometer gain (sensors.pot_gain = 0)")
        # -centering * (pot - pot_offset) / pot_gain: the angle read from the pot
        fb[0] = -exp.centering / s.pot_gain
        fb[nz] = exp.centering * s.pot_offset / s.pot_gain
    sens = params.sensors
    conv = np.zeros(6)
    if adc:
        conv[0], conv[1], conv[4] = sens.adc_range, lsb(sens.adc_range, sens.adc_bits), 1.0
    if dac is not None:
        rng, bits = dac
        conv[2], conv[3], conv[5] = float(rng), lsb(float(rng), int(bits)), 1.0
    Q, QD = np.zeros((m, n)), np.zeros((m, n))
    R = np.zeros((m, k.NREC))
    x, cf, ci = plant.x, plant.cf, plant.ci
    h = plant.h_max
    if _python_controller(controller):
        steps, va_last, bad = _python_loop(plant, controller, t, dt, tb, fv, imp, va_in, fb,
                                           conv, Q, QD, R)
        method = "servo (virtual-rig plant, RK4 sub-steps; Python controller per sample)"
    else:
        law = controller if controller is not None else LinearLaw()
        arrays = law.arrays(nz)
        steps, va_last, bad = k.run(cf, ci, x, t0, dt, m, h, float(plant.va), tb, fv, imp,
                                    va_in, fb, conv, controller is not None, *arrays, Q, QD,
                                    R)
        method = "servo (virtual-rig plant, RK4 sub-steps)"
    # the plant is now at the last sample, the last command applied from there on
    plant.t = float(t[-1])
    plant.va = float(va_last)
    plant.steps += int(steps)
    plant.pulses = [p for p in pulses if p[0] + p[1] > plant.t]
    return _result(plant, t, dt, Q, QD, R, steps, bad, method, wall0, label)


def _python_loop(plant, controller, t, dt, tb, fv, imp, va_in, fb, conv, Q, QD, R):
    """The sampled run with a controller written in Python, called between the two
    compiled halves of each sample."""
    k, model = plant.k, plant.model
    x, cf, ci = plant.x, plant.cf, plant.ci
    nx = x.size
    wk = np.zeros(k.W_SIZE)
    k.init_work(cf, wk)
    kk, xs, dx, z = np.zeros(4 * nx), np.zeros(nx), np.zeros(nx), np.zeros(k.NZ)
    names = list(model.dofs)
    rates = [rate_name(d) for d in names]
    n, m, h = plant.n, t.size, plant.h_max
    steps = bad = 0
    va = float(plant.va)
    for j in range(m):
        k.begin_sample(cf, ci, x, j, t[j], va, tb, fv, imp, conv, Q, QD, R, z, wk, dx)
        meas = Signals(zip(SENSOR_NAMES, z[:3].tolist()))
        for i, d in enumerate(names):
            meas[d], meas[rates[i]] = float(x[i]), float(x[n + i])
        u = float(controller.update(j * dt, meas).get("Va", 0.0))
        if not math.isfinite(u):
            u, bad = 0.0, bad + 1
        t_next = t[j] + dt
        s, va, b = k.end_sample(cf, ci, x, j, t[j], t_next, u, va_in, fb, conv, tb, fv, h, R,
                                z, j == m - 1, wk, kk, xs)
        steps += s
        bad += b
    return steps, va, bad


def _result(plant, t, dt, Q, QD, R, steps, bad, method, wall0, label) -> SimulationResult:
    k, model = plant.k, plant.model
    m, nl = t.size, model.n_links
    QDD = np.gradient(QD, dt, axis=0) if m > 1 else np.zeros_like(QD)
    Y = np.zeros((m, len(model.output_names)))
    E = np.zeros(m)
    CM = np.zeros((m, model.n_modes))
    BASE = np.zeros((m, 5))
    k.post(plant.cf, plant.ci, np.ascontiguousarray(t, dtype=float), Q, QD,
           np.ascontiguousarray(QDD), Y, E, CM, BASE)
    outs = {name: Y[:, i] for i, name in enumerate(model.output_names)}
    outs["Va"] = R[:, k.R_VA]
    for i, s in enumerate(SENSOR_NAMES):
        outs[s] = R[:, i]
    outs["servo_voltage"] = R[:, k.R_E]
    U = np.zeros((m, nl))
    U[:, 0] = R[:, k.R_TAU]
    meta = {"method": method, "joints": ["servo"] + ["free"] * (nl - 1), "dt": dt,
            "substep_hz": plant.substep_hz, "params": model.params.name,
            "steps": int(steps), "non_finite_commands": int(bad), "backend": backend(),
            "wall_time_s": time.perf_counter() - wall0, "label": label}
    if plant.base is not None:
        meta["base"] = plant.base.describe()
    return SimulationResult(t=t, q=Q, qd=QD, qdd=QDD, u=U, base=BASE,
                            energy=E, coupling_momentum=CM, outputs=outs,
                            dofs=model.dofs, metadata=meta)
