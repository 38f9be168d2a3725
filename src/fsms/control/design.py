"""Linear designs on the servo + mechanism model: pole placement (paper §3) and LQR.

Both are done in discrete time at the controller's sample period (zero-order hold on the
command), so the closed-loop eigenvalues asked for are the ones the sampled loop has.  The
design state is the mechanism and servo state [q, qd, servo states]; the accelerometer
chain's states only observe and get zero gain.  The controller applies the gain to a Kalman
estimate of that state (:class:`fsms.control.estimate.KalmanObserver`).

The designs return a ready :class:`~fsms.control.laws.StateFeedback` controller, not
python-control's ``(K, S, E)``, so they are called :func:`place_feedback` and
:func:`lqr_feedback`; ``place`` and ``lqr`` are their deprecated names (they shared
python-control's names with other signatures and results).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import solve_discrete_are

from .._deprecation import deprecated_alias
from ..errors import InputError
from ..lti.linearization import linearize
from ..lti.statespace import PLANT_INPUTS, plant_arrays
from ..model.compile import NumericModel
from .estimate import discretize
from .laws import StateFeedback

__all__ = ["check_poles", "design_model", "lqr", "lqr_feedback", "place", "place_feedback"]


def design_model(model: NumericModel, dt: float, q0=None, command: str = "Va"):
    """(Ad, Bd, n_design, n_total) of the sampled plant for input ``command``."""
    sys = plant_arrays(model, q0)
    n_filter = sum(1 for s in sys.states if s.startswith("acc_filter"))
    A, B = np.asarray(sys.A), np.asarray(sys.B)[:, [PLANT_INPUTS.index(command)]]
    nd = A.shape[0] - n_filter
    Ad, Bd = discretize(A[:nd, :nd], B[:nd], dt)
    return Ad, Bd, nd, A.shape[0]


def check_poles(poles: Sequence[complex]) -> np.ndarray:
    """Validate requested continuous-time poles (rad/s): conjugate pairs, stable."""
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.size == 0:
        raise InputError("give at least one pole")
    if np.any(~np.isfinite(p)):
        raise InputError("poles must be finite")
    if np.any(p.real >= 0):
        bad = p[p.real >= 0][0]
        raise InputError(f"requested pole {bad:.4g} is not stable (real part must be < 0)")
    cplx = p[np.abs(p.imag) > 1e-12]
    for z in cplx:
        if not np.any(np.isclose(cplx, np.conj(z), rtol=1e-9, atol=1e-12)):
            raise InputError(f"poles must come in conjugate pairs: {z:.4g} has no partner")
    return p


def place_feedback(model: NumericModel, dt: float, poles: Sequence[complex], *, q0=None,
          command: str = "Va", joint_pole: float = -2.0, estimator: str = "kalman"
          ) -> StateFeedback:
    """State feedback placing the requested poles (rad/s) of the sampled closed loop.

    The requested poles replace the open-loop poles nearest to them (one per pole, by
    distance in the s-plane); the joint's rigid-body pole (the servo integrates the joint
    angle) moves to ``joint_pole``; every other pole keeps its open-loop value.
    """
    p = check_poles(poles)
    Ad, Bd, nd, ntot = design_model(model, dt, q0, command)
    with np.errstate(divide="ignore"):
        ol = np.log(np.linalg.eigvals(Ad).astype(complex)) / dt
    target = ol.copy()
    free = list(range(len(ol)))
    for z in p:
        k = min(free, key=lambda i: abs(ol[i] - z))
        target[k] = z
        free.remove(k)
    for i in free:  # rigid-body (integrating) poles of the joint: make them slow and stable
        if abs(ol[i]) < 1e-6:
            target[i] = joint_pole
    zt = np.exp(target * dt)
    # nudge exact repeats apart (place_poles needs distinct poles for one input)
    for i in range(len(zt)):
        for j in range(i):
            if abs(zt[i] - zt[j]) < 1e-9:
                zt[i] *= 1 + 1e-7
    from scipy.signal import place_poles  # scipy.signal is slow to import; only placement uses it

    res = place_poles(Ad, Bd, zt, method="YT")
    K = np.zeros((1, ntot))
    K[0, :nd] = res.gain_matrix[0]
    cl = np.log(np.linalg.eigvals(Ad - Bd @ res.gain_matrix).astype(complex)) / dt
    if np.any(cl.real >= 0):
        raise InputError("the requested design is not stable in closed loop")
    return StateFeedback(model, dt, K, command=command, q_home=q0, estimator=estimator,
                         design={"design": "place", "poles": [[z.real, z.imag] for z in p],
                                 "closed_loop_poles": [[z.real, z.imag] for z in cl]})


def lqr_feedback(model: NumericModel, dt: float, q: float = 1.0, r: float = 1.0, *, q0=None,
        command: str = "Va", joint_weight: float = 1e-3, estimator: str = "kalman"
        ) -> StateFeedback:
    """Discrete LQR minimising sum q E_beam + joint_weight q_r^2 + r u^2 per sample, where
    E_beam = 0.5 q_f^T K_ff q_f + 0.5 qd^T M qd is the vibration energy (J)."""
    if not (q > 0 and r > 0 and joint_weight >= 0):
        raise InputError(f"LQR weights must be q > 0, r > 0, joint_weight >= 0 (got q={q}, "
                         f"r={r}, joint_weight={joint_weight})")

    Ad, Bd, nd, ntot = design_model(model, dt, q0, command)
    lin = linearize(model, q0, "free")
    n, nl = model.n, model.n_links
    Q = np.zeros((nd, nd))
    Q[nl:n, nl:n] = 0.5 * q * np.asarray(lin.K)[nl:, nl:]
    Q[n:2 * n, n:2 * n] = 0.5 * q * np.asarray(lin.M)
    Q[:nl, :nl] += joint_weight * np.eye(nl)
    Q += 1e-12 * np.eye(nd) * max(1.0, float(np.max(np.abs(Q))))
    P = solve_discrete_are(Ad, Bd, Q, np.array([[r]]))
    Kd = np.linalg.solve(r + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    K = np.zeros((1, ntot))
    K[0, :nd] = Kd[0]
    cl = np.log(np.linalg.eigvals(Ad - Bd @ Kd).astype(complex)) / dt
    return StateFeedback(model, dt, K, command=command, q_home=q0, estimator=estimator,
                         design={"design": "lqr", "q": q, "r": r,
                                 "closed_loop_poles": [[z.real, z.imag] for z in cl]})


place = deprecated_alias(place_feedback, "place")
lqr = deprecated_alias(lqr_feedback, "lqr")
