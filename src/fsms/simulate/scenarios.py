"""Initial conditions and excitations of the paper's experiments and of identification runs.

- :func:`tip_impulse`: the beam tip is struck (hammer test, Fig. 8): initial velocities
  from ``M qd0 = J dw(L_f)/dq`` on the coordinates that are free to move.
- :func:`tip_deflection`: the tip is pulled aside and released: the static deflection
  under a tip force, ``K_ff q_f = F dw(L_f)/dq_f``, scaled to the requested displacement.
- :class:`BaseMotion`: slew and radial motion of the cylindrical macro manipulator.
- :func:`modal_damping`: a damping matrix giving chosen ratios to the beam's modes (arm
  locked, as ``beam.damping_ratio``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..linear import _check_q0 as _q0  # one place validates a configuration
from ..model.compile import NumericModel
from ..model.damping import modal_damping  # re-exported: fsms.simulate.modal_damping
from .signals import Signal

__all__ = ["BaseMotion", "modal_damping", "tip_deflection", "tip_impulse"]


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
                raise ValueError(f"BaseMotion.{name} must be a Signal (got {type(v).__name__})")

    @property
    def moving(self) -> bool:
        return self.slew is not None or self.radial is not None

    def describe(self) -> dict[str, str]:
        return {k: getattr(self, k).describe() for k in ("slew", "radial")
                if getattr(self, k) is not None}


def tip_gradient(model: NumericModel, q0=None) -> np.ndarray:
    """d w(L_f) / dq: how each coordinate moves the beam tip sideways (m per unit), from the
    symbolic output Jacobian."""
    return np.array(model.output_jacobians(_q0(model, q0))["tip_displacement"][0])


def _free_set(model: NumericModel, joints) -> list[int]:
    from .engine import normalize_joints

    modes = normalize_joints(model, joints)
    return [i for i in range(model.n)
            if i >= model.n_links or modes[i] in ("free", "torque")]


def tip_impulse(model: NumericModel, impulse: float, *, q0=None,
                joints: str | Sequence[str] = "locked") -> np.ndarray:
    """Initial state just after an impulse ``impulse`` (N s) strikes the beam tip sideways.

    The generalized impulse ``impulse * dw(L_f)/dq`` sets ``M qd0`` on the coordinates free
    to move; locked and prescribed joints keep zero rate (their actuators absorb the
    reaction).  Returns ``x0 = [q0, qd0]``.
    """
    J = float(impulse)
    if not math.isfinite(J):
        raise ValueError(f"impulse must be finite (got {impulse!r})")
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
        raise ValueError(f"deflection must be finite (got {deflection!r})")
    q = _q0(model, q0)
    nl = model.n_links
    g = tip_gradient(model, q)[nl:]
    Kff = np.asarray(model.K)[nl:, nl:]
    shape = np.linalg.solve(Kff, g)  # deflection per unit tip force
    q[nl:] = d / float(g @ shape) * shape
    return np.concatenate([q, np.zeros(model.n)])
