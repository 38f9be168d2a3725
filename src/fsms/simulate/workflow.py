"""What ``fsms simulate`` does, callable from Python with the same defaults.

:func:`simulate_run` turns the scenario a user describes (initial condition, joint
excitation, macro motion, integrator) into one :func:`fsms.simulate.simulate` (or, for a
velocity-servoed joint, :func:`fsms.simulate.servo.simulate_servo`) call. The defaults the
command line documents live here, once:

>>> from fsms import load_params
>>> from fsms.simulate.workflow import simulate_run
>>> res = simulate_run(load_params("table1"), 1.0, excite="random")  # doctest: +SKIP
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io import read_signal_csv
from ..model.compile import build_model
from ..params import Params
from . import scenarios  # module: its tip_impulse etc. share names with the options
from .engine import simulate
from .scenarios import (
    BaseMotion,
    base_motion_warning,
    deflection_warning,
)
from .servo import simulate_servo
from .signals import random_signal, rest_to_rest, sweep

__all__ = ["DEFAULTS", "EXCITATIONS", "default_joint", "simulate_run"]

EXCITATIONS = ("random", "sweep")

# The scenario defaults (SI units; band in Hz). ``fsms simulate --help`` states the same.
DEFAULTS: dict[str, Any] = {
    "band_hz": (0.5, 50.0),        # excitation band
    "amplitude_torque": 0.01,      # N m (rms for random): a torque-driven joint 1
    "amplitude_angle": 0.01,       # rad: a prescribed joint-1 angle
    "amplitude_va": 0.1,           # V: the servo reference of a servoed joint 1
    "seed": 0,
    "slew_time": 1.0,              # s, rest-to-rest macro slew
    "spin_time": 1.0,              # s, macro spin-up
    "radial_time": 1.0,            # s, rest-to-rest radial move
    "method": "adaptive",
    "dt": 1e-3,                    # s, sample interval of the result
    "substeps": "auto",
    "rtol": 1e-8,
}

# A prescribed angle is differentiated twice by the engine: it starts with a smooth ramp
# (5 % of the run, at most 0.5 s) and a random one is sampled at least 20x its top frequency
# and interpolated with a cubic spline, so the joint acceleration stays bounded.
_PRESCRIBED_RAMP_FRACTION, _PRESCRIBED_RAMP_MAX_S, _PRESCRIBED_OVERSAMPLING = 0.05, 0.5, 20.0


def default_joint(excite=None, torque=None, motion=None) -> str:
    """The joint condition a scenario implies: prescribed with a motion, torque with an
    excitation or torque file, else free."""
    if motion is not None:
        return "prescribed"
    return "torque" if (excite is not None or torque is not None) else "free"


def _base_motion(base_slew, slew_time, spin_up, spin_time, radial, radial_time,
                 duration):
    slew = None
    if base_slew is not None:
        slew = rest_to_rest(base_slew, slew_time)
    elif spin_up is not None:
        # held to past the end so the rate does not drop on the last step
        slew = scenarios.spin_up(spin_up, spin_time, duration + 1.0)
    r = rest_to_rest(radial, radial_time) if radial is not None else None
    return BaseMotion(slew=slew, radial=r) if slew is not None or r is not None else None


def simulate_run(model, duration: float, *, joint: str | None = None,
                 q0: Sequence[float] | None = None, tip_impulse: float | None = None,
                 tip_deflection: float | None = None, base_slew: float | None = None,
                 slew_time: float = DEFAULTS["slew_time"], spin_up: float | None = None,
                 spin_time: float = DEFAULTS["spin_time"], radial: float | None = None,
                 radial_time: float = DEFAULTS["radial_time"], excite: str | None = None,
                 amplitude: float | None = None,
                 band_hz: Sequence[float] = DEFAULTS["band_hz"],
                 seed: int = DEFAULTS["seed"], torque: str | Path | None = None,
                 motion: str | Path | None = None, damping: float | None = None,
                 method: str = DEFAULTS["method"], dt: float = DEFAULTS["dt"],
                 substeps: int | str = DEFAULTS["substeps"], rtol: float = DEFAULTS["rtol"],
                 progress: bool = False, label: str | None = None,
                 warn: Callable[[str], None] | None = None):
    """Simulate one scenario of ``fsms simulate``; returns the :class:`SimulationResult`.

    Parameters
    ----------
    model : :class:`~fsms.Params` or a built :class:`~fsms.NumericModel`
    duration : simulated time, s
    joint : free | locked | torque | prescribed | servo (all joints; servo: joint 1 driven
        by the rig's velocity servo, ``excite`` drives V_a). Default: prescribed with
        ``motion``, torque with ``excite`` or ``torque``, else free.
    q0 : joint angles, rad; ``tip_impulse`` (N s) or ``tip_deflection`` (m): the initial
        condition (they exclude each other)
    base_slew : macro slew, rad, rest to rest (quintic) over ``slew_time`` s; or
        ``spin_up``: constant angular acceleration to this rate, rad/s, over ``spin_time``;
        ``radial``: radial move, m, rest to rest over ``radial_time`` s
    excite : random | sweep on joint 1 (its torque, its angle when prescribed, V_a when
        servoed), ``amplitude`` (N m, rad or V; rms for random; default per
        :data:`DEFAULTS`) in ``band_hz`` (Hz)
    torque, motion : CSV files of joint torques / prescribed joint motion (rad, added to q0)
    damping : modal damping ratio of the beam modes (default: the rig's)
    method, dt, substeps, rtol : integrator, sample interval (s), RK4 steps per sample,
        relative tolerance (see :func:`fsms.simulate.simulate`)
    warn : receives the envelope warnings (default :func:`warnings.warn`)
    """
    def _warn(message: str | None) -> None:
        if message:
            (warn or (lambda m: warnings.warn(m, stacklevel=3)))(message)

    if tip_impulse is not None and tip_deflection is not None:
        raise InputError("tip_impulse and tip_deflection exclude each other")
    if excite is not None and excite not in EXCITATIONS:
        raise InputError(f"excite: expected random or sweep (got {excite!r})")
    if sum(v is not None for v in (excite, torque, motion)) > 1:
        raise InputError("give only one of excite, torque and motion")
    if base_slew is not None and spin_up is not None:
        raise InputError("base_slew and spin_up exclude each other")
    lo, hi = (float(v) for v in band_hz)
    m = build_model(model) if isinstance(model, Params) else model
    name = m.params.name
    joint = joint or default_joint(excite, torque, motion)
    q = list(q0) if q0 is not None else None

    if joint == "servo":
        if torque is not None or motion is not None or base_slew is not None \
                or spin_up is not None or radial is not None:
            raise InputError("joint 'servo' is driven by V_a: use excite (not torque, motion, "
                             "base_slew, spin_up or radial)")
        va = None
        if excite is not None:
            amp = amplitude if amplitude is not None else DEFAULTS["amplitude_va"]
            va = (sweep(amp, lo, hi, duration) if excite == "sweep" else
                  random_signal(amp, (lo, hi), duration, 1.0 / dt, seed=seed,
                                    interp="zoh"))
        x0 = scenarios.tip_deflection(m, tip_deflection, q0=q) if tip_deflection is not None \
            else None
        return simulate_servo(m, duration, va, dt=dt, x0=x0, q0=q,
                              tip_impulse=tip_impulse or 0.0, label=label or name)

    kw: dict[str, Any] = {"joints": joint}
    if tip_impulse is not None:
        kw["x0"] = scenarios.tip_impulse(m, tip_impulse, q0=q, joints=joint)
    elif tip_deflection is not None:
        kw["x0"] = scenarios.tip_deflection(m, tip_deflection, q0=q)
    else:
        kw["q0"] = q
    prescribed = joint == "prescribed"
    if excite is not None:
        if joint not in ("torque", "prescribed"):
            raise InputError(f"excite drives a torque or a prescribed joint; joint is {joint}")
        if prescribed:
            amp = amplitude if amplitude is not None else DEFAULTS["amplitude_angle"]
            ramp = min(_PRESCRIBED_RAMP_FRACTION * duration, _PRESCRIBED_RAMP_MAX_S)
            fs = max(1.0 / dt, _PRESCRIBED_OVERSAMPLING * hi)
        else:
            amp = amplitude if amplitude is not None else DEFAULTS["amplitude_torque"]
            ramp, fs = 0.0, 1.0 / dt
        if excite == "sweep":
            sig = sweep(amp, lo, hi, duration, ramp=ramp)
        else:
            sig = random_signal(amp, (lo, hi), duration, fs, seed=seed, ramp=ramp,
                                    interp="cubic" if prescribed else "zoh")
        sigs = [sig] + [None] * (m.n_links - 1)
        kw["prescribed" if prescribed else "torque"] = sigs if m.n_links > 1 else sig
    if torque is not None:
        kw["torque"] = torque
    if motion is not None:
        _, sigs = read_signal_csv(motion, interp="cubic")
        if len(sigs) != m.n_links:
            raise InputError(f"motion: {motion} has {len(sigs)} motion columns, the rig "
                             f"has {m.n_links} joints")
        kw["prescribed"] = sigs if m.n_links > 1 else sigs[0]
    base = _base_motion(base_slew, slew_time, spin_up, spin_time, radial, radial_time,
                        duration)
    if base is not None:
        kw["base"] = base
        _warn(base_motion_warning(m, base, duration, q))
    if damping is not None:
        kw["damping"] = damping
    res = simulate(m, duration, method=method, dt=dt, substeps=substeps, rtol=rtol,
                       progress=progress, label=label or f"simulating {name}", **kw)
    if base is not None and "tip_slope" in res.outputs:
        _warn(deflection_warning(m, res.outputs["tip_slope"], res.q[:, :m.n_links]))
    return res

