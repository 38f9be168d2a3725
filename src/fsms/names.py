"""The one registry of signal names: what each signal is called, its unit and its kind.

Every signal fsms writes or reads by name -- simulation results (CSV columns and HDF5
datasets), real-time run logs, controller inputs and commands, plant and sensor outputs --
uses a name listed here, so the same quantity has the same name everywhere:

* generalized coordinates ``q_r1..`` (joint angles, rad) and ``q_f1..`` (beam modal
  coordinates, m: the deflection is w(x) = sum psi_i(x / L_f) q_fi with psi dimensionless);
  their rates ``qd_<dof>`` and accelerations ``qdd_<dof>`` (one spelling: ``qd``, never
  ``dq``);
* physical outputs: ``tip_displacement`` (m), ``strain`` (-), ``tip_acceleration``
  (m/s^2), ``end_effector_x/_y`` (m).  A tip displacement is never called ``q_f``: that
  name is a modal coordinate;
* sensor voltages ``pot``, ``acc``, ``gauge`` (V) and the encoder ``enc`` (counts);
* commands ``Va`` (servo reference, V), ``torque`` / ``torque_<j>`` (N m);
* the real-time loop's bookkeeping (``t_read``, ``period``, ``compute`` ...).

Indexed families (``q_r<j>``, ``coupling_momentum_<i>`` ...) are patterns.  Names that
were spelled differently before are kept as deprecated aliases: :func:`canonical` maps
them (with a :class:`DeprecationWarning`) and :class:`Signals` is a dict of measurements
that answers the old key too.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass

from .errors import InputError

__all__ = ["DEPRECATED", "KINDS", "Signal", "Signals", "canonical", "describe", "is_known",
           "lookup", "rate_name", "accel_name", "unit"]


@dataclass(frozen=True)
class Signal:
    """One registered signal: its name, SI unit ('-' dimensionless), kind and meaning."""

    name: str
    unit: str
    kind: str
    description: str

    def to_dict(self) -> dict[str, str]:
        return {"name": self.name, "unit": self.unit, "kind": self.kind,
                "description": self.description}


#: the kinds of quantity (what a signal measures), for grouping and checks
KINDS = ("time", "joint angle", "angle", "joint rate", "joint acceleration", "modal coordinate",
         "modal rate", "modal acceleration", "displacement", "strain", "acceleration",
         "voltage", "counts", "torque", "base motion", "energy", "momentum", "impulse",
         "duration", "flag", "state")

_FIXED = (
    Signal("t", "s", "time", "sample time"),
    # physical outputs of the model
    Signal("tip_displacement", "m", "displacement",
           "transverse elastic displacement of the beam tip w(L_f)"),
    Signal("tip_slope", "rad", "angle", "slope of the beam at the tip w'(L_f)"),
    Signal("strain", "-", "strain", "bending strain at the gauge position"),
    Signal("tip_acceleration", "m/s^2", "acceleration",
           "transverse acceleration of the beam tip"),
    Signal("end_effector_x", "m", "displacement", "end-effector position, x"),
    Signal("end_effector_y", "m", "displacement", "end-effector position, y"),
    # sensors
    Signal("pot", "V", "voltage", "potentiometer on joint 1"),
    Signal("acc", "V", "voltage", "accelerometer chain (charge amplifier) output"),
    Signal("gauge", "V", "voltage", "strain-gauge bridge output"),
    Signal("enc", "counts", "counts", "joint encoder"),
    # commands and actuator signals
    Signal("Va", "V", "voltage", "servo reference voltage (the command to the servo)"),
    Signal("servo_voltage", "V", "voltage", "servo amplifier output voltage"),
    Signal("servo_current", "A", "state", "servo armature current"),
    Signal("servo_integral", "V s", "state", "servo integrator state"),
    Signal("torque", "N m", "torque", "joint torque (one joint)"),
    Signal("u_ctrl", "V", "voltage", "the controller's command (before gating, clamping, "
           "ramp)"),
    Signal("excitation", "V", "voltage", "experiment excitation added to the command"),
    Signal("controller_on", "-", "flag", "1 when the controller's command was applied"),
    Signal("tap", "N s", "impulse", "impulse requested on the beam tip this cycle"),
    # plant inputs
    Signal("base_radial", "m/s^2", "base motion", "radial acceleration of the base"),
    Signal("base_slew", "rad/s^2", "base motion", "slew acceleration of the base"),
    # macro (base) motion in results
    Signal("base_r", "m", "base motion", "radial base position r"),
    Signal("base_rdot", "m/s", "base motion", "radial base rate dr/dt"),
    Signal("base_rddot", "m/s^2", "base motion", "radial base acceleration"),
    Signal("base_theta", "rad", "base motion", "slew angle of the base from its start"),
    Signal("base_thetadot", "rad/s", "base motion", "slew rate of the base"),
    Signal("base_thetaddot", "rad/s^2", "base motion", "slew acceleration of the base"),
    Signal("energy", "J", "energy", "0.5 qd^T M qd + 0.5 q^T K q"),
    # real-time loop bookkeeping
    Signal("t_read", "s", "time", "measured start of the cycle (inputs read), since the "
           "run start"),
    Signal("period", "s", "duration", "start-to-start time of this cycle and the previous "
           "one"),
    Signal("lateness", "s", "duration", "start of the cycle minus its deadline"),
    Signal("compute", "s", "duration", "read + estimate + control + write time of the "
           "cycle"),
    Signal("compute_cpu", "s", "duration", "CPU time the loop process used in the cycle "
           "(compute minus this: time the CPU was taken from the loop)"),
    Signal("overrun", "-", "flag", "1 when the cycle ended after the next deadline"),
    Signal("missed", "-", "counts", "deadlines skipped just before this cycle (after a "
           "stall longer than max_catchup periods, default 1)"),
    Signal("state", "-", "state", "0 running, 1 ramping the outputs to zero, 2 stopped "
           "(outputs 0)"),
    Signal("stale", "-", "flag", "1 when the virtual rig served an extrapolated sample "
           "(its plant process was late)"),
)

_FIXED_BY_NAME = {s.name: s for s in _FIXED}

# indexed families: (pattern, unit, kind, description with {i})
_FAMILIES = (
    (r"q_r(\d+)", "rad", "joint angle", "angle of joint {i}"),
    (r"qd_r(\d+)", "rad/s", "joint rate", "rate of joint {i}"),
    (r"qdd_r(\d+)", "rad/s^2", "joint acceleration", "acceleration of joint {i}"),
    (r"q_f(\d+)", "m", "modal coordinate",
     "beam modal coordinate {i} (assumed mode; not a tip displacement)"),
    (r"qd_f(\d+)", "m/s", "modal rate", "rate of beam modal coordinate {i}"),
    (r"qdd_f(\d+)", "m/s^2", "modal acceleration", "acceleration of modal coordinate {i}"),
    (r"torque_(\d+)", "N m", "torque", "torque of joint {i}"),
    (r"joint_angle_(\d+)", "rad", "joint angle", "angle of joint {i} (model output)"),
    (r"link_angle_(\d+)", "rad", "angle", "absolute angle of link {i} (model output)"),
    (r"coupling_momentum_(\d+)", "kg m/s", "momentum",
     "eq. 10's coupling momentum M_fr qd_r on mode {i}"),
    (r"acc_filter(\d+)", "-", "state", "accelerometer-chain filter state {i}"),
)
_FAMILY_RE = tuple((re.compile(p + r"\Z"), u, k, d) for p, u, k, d in _FAMILIES)

#: old spellings -> the registered name (exact names; see also the ``dq_`` pattern)
DEPRECATED = {
    "q_f": "tip_displacement",  # real-time logs before 0.2.0: a tip displacement, not q_f1
    "tip": "tip_displacement",  # linear plant output
}
_DEPRECATED_RE = ((re.compile(r"dq_([rf]\d+)\Z"), r"qd_\1"),     # joint/modal rate
                  (re.compile(r"ddq_([rf]\d+)\Z"), r"qdd_\1"),
                  (re.compile(r"torque(\d+)\Z"), r"torque_\1"))  # controller commands


def lookup(name: str) -> Signal:
    """The registered :class:`Signal` called ``name`` (``InputError`` if there is none)."""
    s = _FIXED_BY_NAME.get(name)
    if s is not None:
        return s
    for rx, u, kind, desc in _FAMILY_RE:
        m = rx.match(name)
        if m:
            return Signal(name, u, kind, desc.format(i=m.group(1)))
    old = _old_to_new(name)
    hint = f" (renamed {old!r})" if old else ""
    raise InputError(f"unknown signal name {name!r}{hint}")


def is_known(name: str) -> bool:
    """True when ``name`` is a registered signal name (not a deprecated alias)."""
    try:
        lookup(name)
    except InputError:
        return False
    return True


def unit(name: str) -> str:
    """SI unit of a registered signal ('-' for dimensionless)."""
    return lookup(name).unit


def describe(name: str) -> str:
    """One-line description of a registered signal."""
    return lookup(name).description


def rate_name(dof: str) -> str:
    """Name of the rate of a coordinate: ``q_r1`` -> ``qd_r1``."""
    return "qd_" + _dof_suffix(dof)


def accel_name(dof: str) -> str:
    """Name of the acceleration of a coordinate: ``q_f2`` -> ``qdd_f2``."""
    return "qdd_" + _dof_suffix(dof)


def _dof_suffix(dof: str) -> str:
    if not dof.startswith("q_"):
        raise InputError(f"not a coordinate name: {dof!r} (q_r1.., q_f1..)")
    return dof[2:]


def _old_to_new(name: str) -> str | None:
    if name in DEPRECATED:
        return DEPRECATED[name]
    for rx, repl in _DEPRECATED_RE:
        if rx.match(name):
            return rx.sub(repl, name)
    return None


def canonical(name: str, *, warn: bool = True) -> str:
    """The registered spelling of ``name``: itself, or the new name of a deprecated alias
    (with a :class:`DeprecationWarning` when ``warn``).  Unknown names pass unchanged."""
    if name in _FIXED_BY_NAME:
        return name
    new = _old_to_new(name)
    if new is None:
        return name
    if warn:
        warnings.warn(f"signal name {name!r} is deprecated; use {new!r}",
                      DeprecationWarning, stacklevel=3)
    return new


class Signals(dict):
    """A dict of signal values keyed by registered names that still answers a deprecated
    key (``y['dq_r1']`` -> ``y['qd_r1']``, with a DeprecationWarning), so a controller
    written against the old names keeps working for one deprecation period."""

    def __missing__(self, key):
        new = _old_to_new(key) if isinstance(key, str) else None
        if new is None or not dict.__contains__(self, new):
            raise KeyError(key)
        warnings.warn(f"signal name {key!r} is deprecated; use {new!r}",
                      DeprecationWarning, stacklevel=2)
        return dict.__getitem__(self, new)

    def get(self, key, default=None):
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key) -> bool:
        if dict.__contains__(self, key):
            return True
        new = _old_to_new(key) if isinstance(key, str) else None
        return new is not None and dict.__contains__(self, new)
