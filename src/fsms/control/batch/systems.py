"""The systems of a batch: per-draw arrays of plant and design model, the joint limits, and
perturbed copies of a rig (the Monte-Carlo draws of :mod:`fsms.control.tune`)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...errors import InputError
from ...lti.linearization import linearize
from ...model.compile import NumericModel
from ...params import Params
from ...simulate.scenarios import tip_impulse as impulse_state
from ..laws import coupling_scale, locked_modes

__all__ = ["LIMITS", "BatchSystems", "batch_limits", "batch_systems", "perturbed"]

#: the joint limits every engine applies to the law's acceleration, in this order (the
#: actuator's torque limit has the last word, so a rate or acceleration the torque cannot
#: give is not reached): joint rate (rad/s), acceleration (rad/s^2), torque (N m);
#: infinite by default (no saturation, as ``closed_loop`` runs the law)
LIMITS = ("rate", "accel", "torque")


@dataclass
class BatchSystems:
    """Packed per-draw arrays (index ``d``) of a batch; systems pick a draw and a gain."""

    model: NumericModel  # the design model (structure shared by every draw)
    p_plant: np.ndarray  # (ND, NP)
    p_design: np.ndarray  # (ND, NP)
    K: np.ndarray  # (ND, N*N)
    D: np.ndarray  # (ND, N*N)
    B: np.ndarray  # (ND,)
    phi_design: np.ndarray  # (ND, NM) damped locked mode of the design model
    lam: np.ndarray  # (ND,)
    phi_plant: np.ndarray  # (ND, NM) first locked mode of the plant
    omega1: np.ndarray  # (ND,) rad/s
    x0: np.ndarray  # (ND, 2N)
    q_home: np.ndarray  # (ND,)
    k_home: float = 0.3
    # mass matrices at home (fsms.linear.linearize), for the linear engine
    M_plant: np.ndarray | None = None  # (ND, N*N)
    M_design: np.ndarray | None = None  # (ND, N*N)

    @property
    def n_draws(self) -> int:
        return self.p_plant.shape[0]


def batch_systems(design: NumericModel, plants: list[Params] | None = None, *,
                  tip_impulse: float = 0.005, q_home: float = 0.0, k_home: float = 0.3,
                  singular_fraction: float = 0.1) -> BatchSystems:
    """Pack the plant draws ``plants`` (default: the design rig itself) for the kernels."""
    if design.n_links != 1:
        raise InputError(f"the batch simulator handles 1-link rigs (got {design.n_links} links)")
    n = design.n
    qh = np.array([float(q_home)])
    _, phi_c, _ = locked_modes(design, qh)
    M_c = np.asarray(linearize(design, qh).M)
    lam = singular_fraction * coupling_scale(design, phi_c[:, :1], qh)
    plants = [design.params] if plants is None else list(plants)
    rows = []
    for pr in plants:
        m = design if pr is design.params else design.with_params(pr)
        if m.n != n:
            raise InputError("every plant draw must have the design model's structure")
        if np.any(np.asarray(m.B)[1:, 0] != 0.0):
            # the kernels drive the beam through the joint's acceleration only
            raise InputError(f"the batch simulator needs a model whose joint torque does not "
                             f"act on the beam coordinates directly (rig '{pr.name}', "
                             f"formulation '{pr.model.formulation}' has B_f != 0; use the "
                             "'full' formulation)")
        w, phi_p, _ = locked_modes(m, qh)
        x0 = impulse_state(m, tip_impulse, q0=[float(q_home)], joints="locked")
        lin = linearize(m, qh)
        rows.append((m.p, lin.K.ravel(), lin.D.ravel(), float(lin.B[0, 0]), phi_p[:, 0], w[0],
                     x0, lin.M.ravel()))
    nd = len(rows)
    st = lambda i: np.ascontiguousarray(np.array([r[i] for r in rows], float))  # noqa: E731
    return BatchSystems(design, st(0), np.repeat(design.p[None, :], nd, 0), st(1), st(2),
                        st(3), np.repeat(phi_c[None, :, 0], nd, 0), np.full(nd, lam),
                        st(4), st(5), st(6), np.full(nd, float(q_home)), float(k_home),
                        st(7), np.repeat(M_c.ravel()[None, :], nd, 0))


def batch_limits(limits=None) -> np.ndarray:
    """``{'rate': .., 'accel': .., 'torque': ..}`` (any subset; missing = no limit) ->
    the kernels' (rate, accel, torque) array."""
    limits = dict(limits or {})
    bad = sorted(set(limits) - set(LIMITS))
    if bad:
        raise InputError(f"unknown limit(s) {', '.join(bad)}; expected {', '.join(LIMITS)}")
    out = np.array([float(limits.get(k, np.inf)) for k in LIMITS])
    if np.any(np.isnan(out)) or np.any(out <= 0):
        raise InputError("joint limits must be > 0 (rate rad/s, accel rad/s^2, torque N m)")
    return out



def perturbed(params: Params, path: str, factor: float) -> Params:
    """Copy of ``params`` with the number at ``path`` ('beam.E', 'links.0.mass',
    'lumped.K_ff') multiplied by ``factor``."""
    parts = path.split(".")
    if parts[0] == "links" and len(parts) == 3:
        try:
            j = int(parts[1])
            link = params.links[j]
            v = getattr(link, parts[2])
        except (ValueError, IndexError, AttributeError):
            raise InputError(f"unknown parameter {path!r}") from None
        links = list(params.links)
        links[j] = replace(link, **{parts[2]: float(v) * factor})
        return replace(params, links=tuple(links))
    if len(parts) == 2 and parts[0] in ("beam", "lumped", "macro", "servo", "sensors"):
        sec = getattr(params, parts[0], None)
        if sec is None or not hasattr(sec, parts[1]) or \
                not isinstance(getattr(sec, parts[1]), (int, float)):
            raise InputError(f"unknown parameter {path!r}")
        return replace(params, **{parts[0]: replace(sec, **{parts[1]: float(
            getattr(sec, parts[1])) * factor})})
    raise InputError(f"unknown parameter {path!r} (use e.g. beam.E or links.0.mass)")
