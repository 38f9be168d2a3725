"""Controllers for ``fsms rt run``: built-in placeholder laws and controller config files.

The built-in laws are placeholders until the vibration-control laws of
:mod:`fsms.control` land (coupling-momentum damping, pole placement, LQR); every law is an
ordinary :class:`fsms.control.Controller`, so those plug in unchanged.

``off``
    Va = 0 (:class:`~fsms.control.ZeroController`).
``strain``
    Va = G * gauge (G in V/V).  On a velocity-servoed joint the joint *rate* follows the
    strain, so the joint *acceleration* — the reaction the arm puts on the beam — follows
    the strain rate: a rate (viscous) damper of the beam modes that the joint couples to.
    On ``unitau`` G = 0.3 takes the 2 Hz mode from zeta 0.018 to about 0.037 (the paper's
    Fig. 9 reports 0.038).
``strain-rate``
    Va = -G * d(gauge)/dt (G in V s/V; derivative through a first-order low-pass at
    ``cutoff_hz``).  The strain-rate damper for a torque (current-mode) actuator; on a
    velocity servo it adds damping to the higher (26 Hz) mode only and mostly shifts the
    2 Hz mode in frequency — kept because it is the textbook form.
``coupling``
    The coupling-momentum damping law of :class:`fsms.control.laws.CouplingDamping`
    (paper eq. 20 re-derived; Kalman estimate from pot and gauge), G = the modal damping
    gain g in 1/s (zeta ~ g / (2 omega)); in a file ``zeta`` may be given instead.

A controller file is TOML with a ``[controller]`` table::

    [controller]
    law = "strain"          # off | strain | strain-rate
    gain = 0.3
    # cutoff_hz = 100.0     # strain-rate only

or any :class:`~fsms.control.Controller` subclass, built with ``dt`` = the loop period::

    [controller]
    class = "mypackage.mymodule:MyController"
    [controller.options]    # keyword arguments of its constructor
    gain = 2.0
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._toml import read_toml
from ..control.base import Controller, ZeroController
from ..control.laws import CouplingDamping
from ..errors import InputError

__all__ = ["LAWS", "StrainFeedback", "StrainRateFeedback", "builtin_controller",
           "check_controller", "controller_from_config", "load_controller_file"]

LAWS = ("off", "strain", "strain-rate", "coupling")
_COUPLING_OPTIONS = ("zeta", "form", "n_modes", "modes", "q_home", "k_home", "rate_limit",
                     "singular_fraction", "estimator")


class StrainFeedback(Controller):
    """Va = gain * gauge (placeholder law ``strain``; see module docstring)."""

    def __init__(self, dt: float, gain: float):
        super().__init__(dt)
        self.gain = float(gain)

    def update(self, t, y):
        g = y.get("gauge", 0.0)
        return {"Va": self.gain * g if math.isfinite(g) else 0.0}

    def config(self):
        return {**super().config(), "law": "strain", "gain": self.gain,
                "equation": "Va = gain * gauge"}


class StrainRateFeedback(Controller):
    """Va = -gain * d(gauge)/dt through a low-pass at ``cutoff_hz`` (law ``strain-rate``).

    Discretized with the bilinear transform of ``s / (s/wc + 1)``.
    """

    def __init__(self, dt: float, gain: float, cutoff_hz: float = 100.0):
        super().__init__(dt)
        if not (cutoff_hz > 0):
            raise InputError(f"cutoff_hz must be > 0 (got {cutoff_hz})")
        self.gain = float(gain)
        self.cutoff_hz = float(cutoff_hz)
        wc = 2 * math.pi * cutoff_hz
        k = 2.0 / dt
        # H(z) = (b0 + b1 z^-1) / (1 + a1 z^-1) for s wc / (s + wc), s = k (1 - z^-1)/(1 + z^-1)
        self._b0 = k * wc / (k + wc)
        self._b1 = -self._b0
        self._a1 = (wc - k) / (k + wc)
        self.reset()

    def reset(self):
        super().reset()
        self._x1 = None
        self._d1 = 0.0

    def update(self, t, y):
        g = y.get("gauge", 0.0)
        if not math.isfinite(g):
            return {"Va": 0.0}
        if self._x1 is None:
            self._x1 = g
        d = self._b0 * g + self._b1 * self._x1 - self._a1 * self._d1
        self._x1, self._d1 = g, d
        return {"Va": -self.gain * d}

    def config(self):
        return {**super().config(), "law": "strain-rate", "gain": self.gain,
                "cutoff_hz": self.cutoff_hz,
                "equation": "Va = -gain * d(gauge)/dt (filtered)"}


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# the type each option of a built-in law must have (a file can hold any TOML value):
# "num" a finite number, "nums" a number or an array of numbers, "int" a whole number,
# "str" a string
_OPTION_TYPES = {"zeta": "nums", "q_home": "nums", "k_home": "num", "rate_limit": "num",
                 "singular_fraction": "num", "cutoff_hz": "num", "n_modes": "int",
                 "modes": "int", "form": "str", "estimator": "str"}
_TYPE_TEXT = {"num": "a finite number", "nums": "a finite number or an array of them",
              "int": "a whole number (how many modes)", "str": "a string"}


def _check_option_types(law: str, options: Mapping[str, Any]) -> None:
    """One line naming every option of the wrong type, before a constructor sees it."""
    bad = []
    for k, v in options.items():
        kind = _OPTION_TYPES.get(k)
        ok = (kind is None
              or (kind == "num" and _is_num(v))
              or (kind == "nums" and (_is_num(v) or (isinstance(v, (list, tuple)) and v
                                                     and all(_is_num(x) for x in v))))
              or (kind == "int" and isinstance(v, int) and not isinstance(v, bool))
              or (kind == "str" and isinstance(v, str)))
        if not ok:
            bad.append(f"{k} must be {_TYPE_TEXT[kind]} (got {v!r})")
    if bad:
        raise InputError(f"law {law!r}: " + "; ".join(bad))


def builtin_controller(law: str, gain: float | None, dt: float, *, model=None,
                       **options: Any) -> Controller:
    """One of the laws ``off``, ``strain``, ``strain-rate``, ``coupling`` at period dt
    (``coupling`` needs the rig's ``model``)."""
    if law not in LAWS:
        raise InputError(f"--law: unknown law {law!r}; expected one of {', '.join(LAWS)} "
                         "(or give --controller FILE.toml)")
    if law == "off":
        return ZeroController(dt)
    _check_option_types(law, options)
    if law == "coupling":
        bad = [k for k in options if k not in _COUPLING_OPTIONS]
        if bad:
            raise InputError(f"law 'coupling': unknown option(s) {', '.join(bad)}")
        if model is None:
            raise InputError("law 'coupling' needs the rig's model")
        if (gain is None) == ("zeta" not in options):
            raise InputError("--gain: law 'coupling' needs a gain g (1/s) or, in a file, zeta")
        if gain is not None and not (math.isfinite(gain) and gain >= 0):
            raise InputError(f"--gain must be finite and >= 0 (got {gain})")
        try:
            return CouplingDamping(model, dt, gain=gain, **options)
        except InputError:
            raise
        except (TypeError, ValueError) as exc:  # e.g. a zeta array of the wrong length
            raise InputError(f"law 'coupling': {' '.join(str(exc).split())}") from None
    if gain is None:
        raise InputError(f"--gain: law '{law}' needs a gain")
    if not math.isfinite(gain):
        raise InputError(f"--gain must be finite (got {gain})")
    if law == "strain":
        if options:
            raise InputError(f"law 'strain' takes no options (got {', '.join(options)})")
        return StrainFeedback(dt, gain)
    bad = [k for k in options if k != "cutoff_hz"]
    if bad:
        raise InputError(f"law 'strain-rate': unknown option(s) {', '.join(bad)}")
    return StrainRateFeedback(dt, gain, **options)


def controller_from_config(data: Mapping[str, Any], dt: float, where: str = "controller",
                           model=None) -> Controller:
    """A controller from a ``[controller]`` table (all problems reported at once).

    ``model`` (a callable returning the rig's NumericModel, or the model) is passed to
    the ``coupling`` law and to classes whose constructor takes ``model``."""
    if not isinstance(data, Mapping):
        raise InputError(f"{where}: [controller] must be a table")
    problems: list[str] = []
    has_law, has_class = "law" in data, "class" in data
    if has_law == has_class:
        problems.append(f"missing key '{where}.law' (off | strain | strain-rate) or "
                        f"'{where}.class' (module:Class)" if not has_law else
                        f"give either '{where}.law' or '{where}.class', not both")
    if problems:
        raise InputError("; ".join(problems))
    if has_law:
        known = {"law", "gain", "cutoff_hz", *_COUPLING_OPTIONS}
        problems += [f"unknown key '{where}.{k}'" for k in data if k not in known]
        law = data["law"]
        if law not in LAWS:
            problems.append(f"{where}.law must be one of {', '.join(LAWS)} (got {law!r})")
        elif law == "coupling" and "gain" not in data and "zeta" not in data:
            problems.append(f"missing key '{where}.gain' or '{where}.zeta' (law 'coupling')")
        elif law not in ("off", "coupling") and "gain" not in data:
            problems.append(f"missing key '{where}.gain' (law '{law}')")
        gain = data.get("gain")
        if gain is not None and (not isinstance(gain, (int, float)) or isinstance(gain, bool)):
            problems.append(f"{where}.gain must be a number (got {gain!r})")
        if problems:
            raise InputError("; ".join(problems))
        opts = {k: v for k, v in data.items() if k not in ("law", "gain")}
        if law == "coupling":
            return builtin_controller(law, None if gain is None else float(gain), dt,
                                      model=_model(model), **opts)
        return builtin_controller(law, None if gain is None else float(gain), dt, **opts)
    known = {"class", "options"}
    problems += [f"unknown key '{where}.{k}'" for k in data if k not in known]
    spec = data["class"]
    if not isinstance(spec, str) or ":" not in spec:
        problems.append(f"{where}.class must be 'module:ClassName' (got {spec!r})")
    options = data.get("options", {})
    if not isinstance(options, Mapping):
        problems.append(f"{where}.options must be a table")
    if problems:
        raise InputError("; ".join(problems))
    mod_name, cls_name = spec.split(":", 1)
    try:
        cls = getattr(importlib.import_module(mod_name), cls_name)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"{where}.class: cannot import {spec!r} ({exc})") from None
    kwargs = dict(options)
    try:
        import inspect

        if "model" in inspect.signature(cls).parameters and "model" not in kwargs:
            kwargs["model"] = _model(model)
    except (TypeError, ValueError):
        pass
    try:
        ctrl = cls(dt=dt, **kwargs)
    except TypeError as exc:
        raise InputError(f"{where}.class: cannot build {spec}: {exc}") from None
    if not isinstance(ctrl, Controller):
        raise InputError(f"{where}.class: {spec} is not an fsms.control.Controller")
    return ctrl


def _model(model):
    return model() if callable(model) else model


def load_controller_file(path: str | Path, dt: float, model=None
                         ) -> tuple[Controller, dict[str, Any]]:
    """Read a controller TOML file: (controller, the file's other tables)."""
    p = Path(path)
    data = read_toml(p, "--controller")
    if "controller" not in data:
        raise InputError(f"--controller: {p.name}: missing [controller] table")
    try:
        ctrl = controller_from_config(data["controller"], dt, model=model)
    except ValueError as exc:
        raise InputError(f"--controller: {p.name}: {exc}") from None
    rest = {k: v for k, v in data.items() if k != "controller"}
    return ctrl, rest


def check_controller(ctrl: Controller, rate_hz: float) -> None:
    """The controller must run at the loop period and command ``Va``."""
    T = 1.0 / rate_hz
    if abs(ctrl.dt - T) > 1e-9 * T:
        raise InputError(f"controller sample period {ctrl.dt:g} s does not match the loop "
                         f"period {T:g} s (--rate {rate_hz:g})")
    if "Va" not in tuple(getattr(ctrl, "outputs", ("Va",))):
        raise InputError(f"controller {type(ctrl).__name__} does not command 'Va' "
                         f"(outputs {tuple(ctrl.outputs)}); the real-time loop drives Va")
