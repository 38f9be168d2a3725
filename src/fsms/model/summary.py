"""Numbers a user reads off a model: matrices at a configuration and the eq. 9 coefficients."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InputError
from ..params import Params
from .compile import NumericModel, build_model

__all__ = ["coefficients", "model_summary"]


def coefficients(m: NumericModel, q_r: float = 0.0) -> dict[str, float]:
    """The paper's eq. 9 coefficients of a 1-link, 1-mode model.

    ``M_rf`` is the amplitude of the cos(q_r) part of the coupling (eq. 9c) and
    ``M_rf_offset`` its constant part (zero for the paper's model; in the full kinematics the
    tip slope adds (m c^2 + J) psi'(L_f)).  ``M_ff`` is evaluated at ``q_r`` (it depends on
    q_r in the full kinematics), ``b`` is the input coefficient psi'(L_f) of eq. 9f.
    """
    if m.n_links != 1 or m.n_modes != 1:
        raise InputError("eq. 9 coefficients are defined for 1 link and 1 mode")
    M0 = m.mass_matrix([0.0, 0.0])
    Mpi = m.mass_matrix([math.pi, 0.0])
    Mq = m.mass_matrix([q_r, 0.0])
    if m.spec.formulation == "lumped":
        b = float(m.params.lumped.b)
        psi = float(m.params.lumped.psi_tip)
    else:
        names = m.param_names
        b = float(m.p[names.index("dpsiL_1")])
        psi = float(m.p[names.index("psiL_1")])
    return {
        "M_rr": float(Mq[0, 0]),
        "M_rf": float(0.5 * (M0[0, 1] - Mpi[0, 1])),
        "M_rf_offset": float(0.5 * (M0[0, 1] + Mpi[0, 1])),
        "M_ff": float(Mq[1, 1]),
        "K_ff": float(m.K[1, 1]),
        "b": b,
        "psi_tip": psi,
    }


def model_summary(rig: Params, q0: list[float] | None = None) -> dict[str, Any]:
    """Everything ``fsms model`` prints, as plain data."""
    m = build_model(rig)
    q_r = np.zeros(m.n_links) if q0 is None else np.asarray(q0, float)
    if q_r.size != m.n_links:
        raise InputError(f"--q0 needs {m.n_links} joint angle(s) for this rig (got {q_r.size})")
    q = np.concatenate([q_r, np.zeros(m.n_modes)])
    out: dict[str, Any] = {
        "params": rig.name,
        "formulation": m.spec.formulation,
        "basis": m.spec.basis,
        "modes": m.n_modes,
        "links": m.n_links,
        "dofs": list(m.dofs),
        "q0": q_r.tolist(),
        "M": m.mass_matrix(q).tolist(),
        "K": np.asarray(m.K).tolist(),
        "D": np.asarray(m.D).tolist(),
        "B": np.asarray(m.B).tolist(),
    }
    if m.n_links == 1 and m.n_modes == 1:
        out["coefficients"] = coefficients(m, float(q_r[0]))
    out["latex"] = m.latex()
    return out
