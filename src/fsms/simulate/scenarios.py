"""Initial conditions and excitations of the paper's experiments and of identification runs.

- :func:`tip_impulse`: the beam tip is struck (hammer test, Fig. 8): initial velocities
  from ``M qd0 = J dw(L_f)/dq`` on the coordinates that are free to move.
- :func:`tip_deflection`: the tip is pulled aside and released: the static deflection
  under a tip force, ``K_ff q_f = F dw(L_f)/dq_f``, scaled to the requested displacement.
- :class:`BaseMotion`: slew and radial motion of the cylindrical macro manipulator;
  :func:`spin_up` is a slew that accelerates to a constant rate and holds it.
- :func:`modal_damping`: a damping matrix giving chosen ratios to the beam's modes (arm
  locked, as ``beam.damping_ratio``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..lti.linearization import check_q0 as _q0  # one place validates a configuration
from ..lti.linearization import modes, steady_state
from ..model.compile import NumericModel
from ..model.damping import modal_damping  # re-exported: fsms.simulate.modal_damping
from . import _signals as ks
from .joints import normalize_joints
from .signals import Signal

__all__ = ["BaseMotion", "base_motion_warning", "check_move_envelope", "deflection_warning",
           "modal_damping", "move_envelope_message", "spin_up", "spin_warning",
           "tip_deflection", "tip_impulse"]

# Validity envelope of base motion (docs/model.md), measured against the geometrically exact
# reference on table1 (docs/bench-stiffening.md): tip histories and turning-frame
# frequencies within 1 % inside it.  Rates are relative to the first locked frequency.
ENVELOPE_RATE = 1.25  # peak slew rate / omega_1, with stiffening (the range measured)
ENVELOPE_RATE_NO_STIFFENING = 0.05  # the same without
# without stiffening: the axial inertia load of a radial move, (m_links + m_beam) |rddot|,
# relative to the beam's buckling load pi^2 EI / (4 L_f^2)
ENVELOPE_RADIAL_LOAD_NO_STIFFENING = 0.01
ENVELOPE_SLOPE_ALIGNED = 0.2  # rad, peak |w'(L_f)| with every link along the beam
ENVELOPE_SLOPE_ACROSS = 0.02  # rad, with a link across it (histories)
ENVELOPE_SLOPE_ACROSS_STEADY = 0.05  # rad, the same for frequencies about a steady spin
_ALIGNED = 0.2  # |sin| of a link's angle to the beam below which it counts as along it


@dataclass(frozen=True)
class BaseMotion:
    """Prescribed motion of the macro manipulator carrying the beam clamp.

    ``slew``: slew angle theta(t) - theta(0) in rad; ``radial``: radial position r(t) - r0
    in m (r0 = ``macro.radius``).  Their first two derivatives enter the equations through
    ``f_base`` (the full formulation only); see :func:`fsms.simulate.rest_to_rest` for
    smooth moves.
    """

    slew: Signal | None = None
    radial: Signal | None = None

    def __post_init__(self) -> None:
        for name in ("slew", "radial"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, Signal):
                raise InputError(f"BaseMotion.{name} must be a Signal (got {type(v).__name__})")

    @property
    def moving(self) -> bool:
        return self.slew is not None or self.radial is not None

    def describe(self) -> dict[str, str]:
        return {k: getattr(self, k).describe() for k in ("slew", "radial")
                if getattr(self, k) is not None}


def spin_up(rate: float, ramp_time: float, until: float) -> Signal:
    """Slew angle (rad) of a spin-up: constant angular acceleration from rest to ``rate``
    (rad/s) over [0, ``ramp_time``] s, then the constant rate until ``until`` s (give the
    simulation's duration; after ``until`` the angle is held).

    The acceleration steps at 0 and ``ramp_time`` (both are integration breakpoints).
    """
    w, T, t_end = (float(v) for v in (rate, ramp_time, until))
    if not all(math.isfinite(v) for v in (w, T, t_end)):
        raise InputError("spin_up: rate, ramp_time and until must be finite")
    if T <= 0:
        raise InputError(f"spin_up: ramp_time must be > 0 s (got {T:g})")
    # one cubic piece each (c3, c2, c1, c0 in powers of t - start); outside its interval a
    # piece holds its end value with zero rate, so the sum is the whole profile
    terms = [(ks.PPOLY, (1.0, 0.0, T, 0.0, 0.5 * w / T, 0.0, 0.0))]
    if t_end > T:
        terms.append((ks.PPOLY, (1.0, T, t_end, 0.0, 0.0, w, 0.0)))
    return Signal(tuple(terms))


def _first_locked_frequency(model: NumericModel, q0) -> float:
    return float(modes(model, q0, "locked").omega[0])


def _rate_message(model: NumericModel, rate: float, q0) -> str | None:
    w1 = _first_locked_frequency(model, q0)
    stiff = model.params.model.stiffening
    limit = (ENVELOPE_RATE if stiff else ENVELOPE_RATE_NO_STIFFENING) * w1
    if abs(rate) <= limit:
        return None
    text = (f"slew rate {abs(rate):.3g} rad/s is above {limit:.3g} rad/s "
            f"({ENVELOPE_RATE if stiff else ENVELOPE_RATE_NO_STIFFENING:g} x the first "
            "frequency), outside the validity envelope of docs/model.md")
    return text + ("; model.stiffening is off" if not stiff else "")


def _peak(signal: Signal, duration: float, derivative: int) -> float:
    bp = signal.breakpoints()
    t = np.union1d(np.linspace(0.0, float(duration), 4001), bp[(bp >= 0) & (bp <= duration)])
    return float(np.max(np.abs(signal.derivatives(t)[derivative])))


def base_motion_warning(model: NumericModel, base: BaseMotion | None, duration: float,
                        q0=None) -> str | None:
    """One line if the slew rate of ``base`` over [0, ``duration``] (or, without
    stiffening, its radial acceleration) leaves the validity envelope of docs/model.md,
    else None (deflections: :func:`deflection_warning`)."""
    if base is None or not base.moving or not model.has_base_motion:
        return None
    if base.slew is not None:
        msg = _rate_message(model, _peak(base.slew, duration, 1), q0)
        if msg is not None:
            return msg
    p = model.params
    if base.radial is not None and not p.model.stiffening:
        mass = sum(lk.mass for lk in p.links) + p.beam.mass
        ratio = mass * _peak(base.radial, duration, 2) / (math.pi**2 * p.beam.EI
                                                           / (4 * p.beam.length**2))
        if ratio > ENVELOPE_RADIAL_LOAD_NO_STIFFENING:
            return (f"the radial acceleration loads the beam axially to {ratio:.2g} of its "
                    f"buckling load (above {ENVELOPE_RADIAL_LOAD_NO_STIFFENING:g}), outside the "
                    "validity envelope of docs/model.md; model.stiffening is off")
    return None


def _slope_limit(joint_angles: np.ndarray, across_limit: float) -> float:
    """The tip-slope bound for these relative joint angles (rows: samples)."""
    absolute = np.cumsum(np.atleast_2d(joint_angles), axis=1)
    across = np.max(np.abs(np.sin(absolute))) > _ALIGNED
    return across_limit if across else ENVELOPE_SLOPE_ALIGNED


def deflection_warning(model: NumericModel, tip_slope, joint_angles, *,
                       steady: bool = False) -> str | None:
    """One line if the beam's tip slope (rad, any array) left the small-deflection
    envelope of docs/model.md for the links' angles to the beam ``joint_angles`` (rad:
    q_r1.. per sample, or one configuration), else None.  ``steady``: the bound for
    frequencies about a steady spin instead of time histories."""
    peak = float(np.max(np.abs(np.asarray(tip_slope, float)), initial=0.0))
    limit = _slope_limit(np.asarray(joint_angles, float),
                         ENVELOPE_SLOPE_ACROSS_STEADY if steady else ENVELOPE_SLOPE_ACROSS)
    if peak <= limit:
        return None
    return (f"the beam's tip slope reached {peak:.3g} rad, above {limit:g} rad for these "
            "joint angles: outside the small-deflection envelope of docs/model.md")


def spin_warning(model: NumericModel, q0, spin: float) -> str | None:
    """One line if the steady state at the constant slew rate ``spin`` (rad/s) leaves the
    validity envelope (rate or static deflection), else None."""
    msg = _rate_message(model, spin, q0)
    if msg is not None:
        return msg
    q, _ = steady_state(model, q0, spin)
    slope = model.outputs(q, np.zeros(model.n))["tip_slope"]
    return deflection_warning(model, slope, q[:model.n_links], steady=True)


def move_envelope_message(model: NumericModel, base: BaseMotion | None, duration: float,
                          q0, result) -> str | None:
    """Why a simulated base motion left the envelope where fsms is within 1 % of the
    geometrically exact reference (docs/bench-stiffening.md), or None: its slew rate
    (:func:`base_motion_warning`) or the beam's tip slope in ``result`` (a
    :class:`~fsms.simulate.SimulationResult` of it) for the links' angles
    (:func:`deflection_warning`) at the move's configuration ``q0``.  The deflection is
    judged on the simulation because no bound on the command alone separates the moves: 90
    deg in 0.3 s is inside it on a stiff rig and far outside on ``table1``, whose slew rate
    stays below the rate bound.  The envelope was measured with the joints locked at a
    configuration, so a strategy that moves the joints (damping, compensation) is judged at
    the configuration it starts from."""
    msg = base_motion_warning(model, base, duration, q0)
    if msg is not None or base is None or not base.moving:
        return msg
    return deflection_warning(model, result["tip_slope"], _q0(model, q0)[:model.n_links])


def check_move_envelope(model: NumericModel, base: BaseMotion | None, duration: float,
                        q0, result) -> None:
    """Raise :class:`~fsms.errors.InputError` (one line naming the limit) for a move outside
    the envelope of :func:`move_envelope_message`: ``fsms move`` refuses such slews rather
    than report the small-deflection model's settling time for them."""
    msg = move_envelope_message(model, base, duration, q0, result)
    if msg is not None:
        raise InputError(f"this move is outside what fsms models within 1 %: {msg}; slew "
                         "more slowly or by less")


def tip_gradient(model: NumericModel, q0=None) -> np.ndarray:
    """d w(L_f) / dq: how each coordinate moves the beam tip sideways (m per unit), from the
    symbolic output Jacobian."""
    return np.array(model.output_jacobians(_q0(model, q0))["tip_displacement"][0])


def _free_set(model: NumericModel, joints) -> list[int]:
    per_joint = normalize_joints(model, joints)
    return [i for i in range(model.n)
            if i >= model.n_links or per_joint[i] in ("free", "torque")]


def tip_impulse(model: NumericModel, impulse: float, *, q0=None,
                joints: str | Sequence[str] = "locked") -> np.ndarray:
    """Initial state just after an impulse ``impulse`` (N s) strikes the beam tip sideways.

    The generalized impulse ``impulse * dw(L_f)/dq`` sets ``M qd0`` on the coordinates free
    to move; locked and prescribed joints keep zero rate (their actuators absorb the
    reaction).  Returns ``x0 = [q0, qd0]``.
    """
    J = float(impulse)
    if not math.isfinite(J):
        raise InputError(f"impulse must be finite (got {impulse!r})")
    q = _q0(model, q0)
    g = tip_gradient(model, q)
    free = _free_set(model, joints)
    M = model.mass_matrix(q)
    qd = np.zeros(model.n)
    qd[free] = np.linalg.solve(M[np.ix_(free, free)], J * g[free])
    return np.concatenate([q, qd])


def tip_deflection(model: NumericModel, deflection: float, *, q0=None) -> np.ndarray:
    """Initial state at rest with the beam tip held aside by ``deflection`` (m).

    The shape is the static deflection under a force F at the tip,
    ``K_ff q_f = F dw(L_f)/dq_f``, with F chosen so that w(L_f) = ``deflection``.  The
    joints carry no stiffness, so they stay at their angles in ``q0`` whether locked or free.
    Returns ``x0 = [q0, 0]``.
    """
    d = float(deflection)
    if not math.isfinite(d):
        raise InputError(f"deflection must be finite (got {deflection!r})")
    q = _q0(model, q0)
    nl = model.n_links
    g = tip_gradient(model, q)[nl:]
    Kff = np.asarray(model.K)[nl:, nl:]
    shape = np.linalg.solve(Kff, g)  # deflection per unit tip force
    q[nl:] = d / float(g @ shape) * shape
    return np.concatenate([q, np.zeros(model.n)])
