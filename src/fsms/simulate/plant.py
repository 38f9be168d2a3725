"""The rig as a sampled plant: model + velocity servo + sensor chain, stepped in fixed time.

:class:`VirtualPlant` is the rig itself — the nonlinear equations of motion of a
:class:`~fsms.model.compile.NumericModel`, the velocity servo with saturation
(:func:`fsms.actuators.servo_derivatives`, same equations) and the sensor chain
(potentiometer, accelerometer with its filter, strain-gauge bridge), stepped by classic
RK4 in sub-steps of at most ``1/substep_hz``.  Its one method that matters is
``step(dt, Va) -> sensor voltages``: what a DAQ board would read after holding ``Va`` for
``dt``.  It is used offline (the ``servo`` joint mode of :func:`fsms.simulate.simulate`,
closed-loop runs on the servoed plant, the paper's virtual experiments) and behind the DAQ
interface of the real-time loop (:mod:`fsms.realtime.daq.virtual`, which runs it in its
own process).  It lives here, upstream of both, so that neither simulation nor control
imports the real-time package.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import sys
from importlib import resources
from typing import Any

import numpy as np

__all__ = ["SENSORS", "VirtualPlant", "plant_kernels"]

SENSORS = ("pot", "acc", "gauge")

# ---------------------------------------------------------------- compiled kernels

_KERNEL_FUNCS = ("solve_spd", "servo_torque", "derivative", "advance", "sensor_values",
                 "mass_matrix", "velocity_terms", "outputs")
_KERNELS: dict[str, Any] = {}


def plant_kernels(model) -> Any:
    """The integration kernels of the virtual rig for ``model``'s structure.

    The kernel template (``_plant_kernel.py``) and the model's generated source are
    written as one module file under ``cache_dir()/realtime`` and compiled with
    ``numba.njit(cache=True)``, so only the first run of a structure compiles (plain
    Python without numba, or with ``FSMS_JIT=0``: same numbers, too slow for real time).
    """
    from ..jit.backend import numba_module
    from ..model.derive import cache_dir

    numba = numba_module()
    template = (resources.files(__package__) / "_plant_kernel.py").read_text("utf-8")
    generated = model._ns.get("__source__")
    if generated is None:  # pragma: no cover - models built by build_model carry it
        from ..model.compile import generate_source

        generated = generate_source(model.symbolic)
    source = template + "\n\n# ---- generated model source\n" + generated
    tag = f"numba {numba.__version__}" if numba is not None else "python"
    digest = hashlib.sha1((source + tag).encode()).hexdigest()[:12]
    if digest in _KERNELS:
        return _KERNELS[digest]
    folder = cache_dir() / "realtime"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        import tempfile

        folder = __import__("pathlib").Path(tempfile.gettempdir()) / "fsms-realtime"
        folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"plant_{digest}.py"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(source, encoding="utf-8")
        os.replace(tmp, path)
    name = f"_fsms_rt_plant_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    if numba is not None:
        for fn in _KERNEL_FUNCS:
            setattr(mod, fn, numba.njit(cache=True, nogil=True)(getattr(mod, fn)))
    mod.JIT = tag
    _KERNELS[digest] = mod
    return mod


# ---------------------------------------------------------------- the plant

_MODELS: dict[Any, Any] = {}  # built models by rig: runs in one process reuse them


def _model_key(params) -> Any:
    try:
        return hash(params), params
    except TypeError:  # pragma: no cover - Params is a frozen dataclass of numbers
        return id(params), params


class VirtualPlant:
    """The rig ``params`` simulated: model + servo + sensor chain (see module docstring).

    Parameters
    ----------
    params : Params
        The rig; it needs a ``[servo]`` (the DAC output ``Va`` drives it).
    model : NumericModel, optional
        Built from ``params`` when not given.
    substep_hz : float
        Largest RK4 step is ``1/substep_hz`` s (default 10 kHz: the unitau servo's
        electrical pole at 5000 rad/s gives h*|lambda| = 0.5).
    """

    sensors = SENSORS

    def __init__(self, params, model=None, *, substep_hz: float = 10000.0,
                 tap_duration: float = 0.008):
        from ..actuators import servo_state_names
        from ..model.compile import build_model
        from ..sensors import acc_filter

        if params.servo is None:
            raise ValueError(f"rig '{params.name}' has no [servo] section: the virtual "
                                 "rig needs one (the DAC output Va drives the servo)")
        if not (substep_hz > 0 and math.isfinite(substep_hz)):
            raise ValueError(f"substep_hz must be > 0 (got {substep_hz})")
        self.params = params
        if model is None:
            key = _model_key(params)
            model = _MODELS.get(key)
            if model is None:
                model = _MODELS[key] = build_model(params)
        self.model = model
        self.substep_hz = float(substep_hz)
        if not (tap_duration >= 0):
            raise ValueError(f"tap_duration must be >= 0 s (got {tap_duration})")
        self.tap_duration = float(tap_duration)
        self.k = plant_kernels(self.model)
        m, servo, sen = self.model, params.servo, params.sensors
        self.n = m.n
        names = servo_state_names(servo)
        self.ns = len(names)
        A, B, C, D = acc_filter(sen)
        self.na = A.shape[0]
        sv = np.zeros(14)
        sv[0] = 1.0 if servo.mode == "current" else 0.0
        sv[1] = servo.gear_ratio * servo.efficiency * servo.torque_constant
        sv[2:6] = (servo.velocity_gain, servo.tach_gain, servo.integral_gain,
                   servo.voltage_limit)
        sv[6:10] = (servo.resistance, servo.inductance, servo.back_emf * servo.gear_ratio,
                    servo.current_gain)
        sv[10] = names.index("servo_current") if "servo_current" in names else -1
        sv[11] = names.index("servo_integral") if "servo_integral" in names else -1
        sv[12] = servo.reflected_inertia
        sv[13] = servo.reflected_friction
        out_names = list(m.output_names)
        for needed in ("strain", "tip_acceleration", "tip_displacement"):
            if needed not in out_names:  # pragma: no cover - every formulation has them
                raise ValueError(f"model has no output '{needed}'")
        pack = np.zeros(15)
        pack[0:3] = (sen.pot_gain, sen.pot_offset, sen.gauge_gain)
        pack[3] = out_names.index("strain")
        pack[4] = out_names.index("tip_acceleration")
        pack[5] = D[0, 0]
        pack[6] = self.na
        pack[7:7 + self.na * self.na] = 0.0
        for i in range(self.na):
            for j in range(self.na):
                pack[7 + 2 * i + j] = A[i, j]
            pack[11 + i] = B[i, 0]
            pack[13 + i] = C[0, i]
        self._tip_jacobian = self._output_jacobian("tip_displacement")
        self._args = (self.n, self.ns, np.array(m.p), np.array(m.K), np.array(m.D),
                      np.ascontiguousarray(np.array(m.B)[:, 0]), self._tip_jacobian, sv,
                      pack, np.array(m.base_at_rest))
        self._out = np.zeros(7)
        self.reset()

    def _output_jacobian(self, name: str) -> np.ndarray:
        """d output / d q at rest (central differences; the outputs used are linear)."""
        n, h = self.n, 1e-6
        jac = np.zeros(n)
        z = np.zeros(n)
        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            jac[j] = (self.model.outputs(e, z)[name] - self.model.outputs(-e, z)[name]) / (2 * h)
        return jac

    def reset(self, q0=None) -> None:
        """Back to rest at time 0 (optionally at joint/modal coordinates ``q0``)."""
        self.x = np.zeros(2 * self.n + self.ns + self.na)
        if q0 is not None:
            self.x[:self.n] = np.asarray(q0, float)
        self.t = 0.0
        self.va = 0.0
        self.steps = 0
        self._pulses: list[tuple[float, float, float]] = []  # (start, duration, impulse)

    _SEG = 8  # a tap's half-sine force is held piecewise constant over this many pieces

    def _force(self, t: float) -> float:
        """Tip force (N) at ``t`` from the taps in progress."""
        f = 0.0
        for t0, tau, imp in self._pulses:
            if t0 <= t < t0 + tau:
                j = min(int((t - t0) / tau * self._SEG), self._SEG - 1)
                f += imp * (math.cos(math.pi * j / self._SEG)
                            - math.cos(math.pi * (j + 1) / self._SEG)) / (2 * tau / self._SEG)
        return f

    def advance(self, dt: float, va: float) -> None:
        """Hold ``Va`` (V) for ``dt`` s."""
        if not dt > 0:
            return
        self.va = float(va)
        t, end = self.t, self.t + dt
        cuts = sorted({t0 + tau * j / self._SEG for t0, tau, _ in self._pulses
                       for j in range(self._SEG + 1)
                       if t < t0 + tau * j / self._SEG < end})
        h = 1.0 / self.substep_hz
        for b in cuts + [end]:
            if b > t:
                self.steps += self.k.advance(self.x, b - t, self.va, self._force(0.5 * (t + b)),
                                             h, *self._args)
                t = b
        self.t = end
        if self._pulses:
            self._pulses = [p for p in self._pulses if p[0] + p[1] > self.t]

    def sample(self) -> np.ndarray:
        """[pot, acc, gauge] (V, analog: before the ADC), their time derivatives (V/s) and
        the true strain, at the current state."""
        return self.k.sensor_values(self.x, self.va, self._force(self.t), *self._args,
                                    self._out).copy()

    def step(self, dt: float, va: float) -> dict[str, float]:
        """Hold ``Va`` for ``dt`` s; the analog sensor voltages at the end (V)."""
        self.advance(dt, va)
        y = self.sample()
        return dict(zip(SENSORS, y[:3].tolist()))

    def tap(self, impulse: float, duration: float | None = None) -> None:
        """A tap of ``impulse`` N s on the beam tip, transverse: a half-sine force pulse of
        ``duration`` s (default ``tap_duration``; a hammer's contact time keeps the modes
        far above 1/duration quiet) starting now, or with duration 0 an ideal impulse
        qd += M(q)^-1 J^T impulse with J = d(tip displacement)/dq."""
        tau = self.tap_duration if duration is None else float(duration)
        if tau > 0:
            self._pulses.append((self.t, tau, float(impulse)))
            return
        q = np.ascontiguousarray(self.x[:self.n])
        M = np.zeros((self.n, self.n))
        self.k.mass_matrix(q, self._args[2], M)
        M[0, 0] += self.params.servo.reflected_inertia
        dv = np.zeros(self.n)  # the kernel's Cholesky: no BLAS threads in the plant process
        self.k.solve_spd(M, self._tip_jacobian * float(impulse), dv)
        self.x[self.n:2 * self.n] += dv

    def truth(self) -> dict[str, float]:
        """Physical state: joint angle/rate, tip displacement, strain (for tests/logs)."""
        q, qd = self.x[:self.n], self.x[self.n:2 * self.n]
        out = self.model.outputs(q, qd)
        return {"t": self.t, "q_r1": float(q[0]), "qd_r1": float(qd[0]),
                "tip_displacement": out["tip_displacement"], "strain": out["strain"],
                "Va": self.va}

    def __reduce__(self):  # rebuilt (not copied) when sent to a spawned process
        return (_rebuild_plant, (self.params, self.substep_hz, self.tap_duration))


def _rebuild_plant(params, substep_hz, tap_duration):
    return VirtualPlant(params, substep_hz=substep_hz, tap_duration=tap_duration)
